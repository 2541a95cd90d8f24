"""`landsim tune --plots`: a Bode and a step-response PNG per loop, from python-control's responses."""
from __future__ import annotations

from landsim.controller.config import ControlConfig
from landsim.controller.tuning import design_for, with_step_metrics
from landsim.sim.tune_plots import slug, write_tune_plots


def test_a_bode_and_a_step_png_per_loop(tmp_path):
    d = with_step_metrics(design_for(ControlConfig(), "quad_x", 200.0))
    paths = write_tune_plots(tmp_path / "p", d, "quad_x")
    assert len(paths) == 2 * len(d.loops) == 16
    for lp in d.loops:
        for kind in ("bode", "step"):
            png = (tmp_path / "p" / f"{kind}_{slug(lp.name)}.png").read_bytes()
            assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert slug("roll/pitch rate") == "roll_pitch_rate"
