"""Tests of the validity flags (LED paper Eq. 41 height flag and the covariance flag)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from relnav_synthetic import SynthConfig, generate, run_filter

from landsim.core.config import build
from landsim.core.errors import ConfigError
from landsim.core.messages import NavEstimate
from landsim.guidance.config import GuidanceConfig
from landsim.guidance.validity import ValidityFlags, validity


def _est(h: float, P_pos: np.ndarray) -> NavEstimate:
    """A navigation estimate at height h (m) above the pad with position covariance P_pos (m²)."""
    z3 = np.zeros(3)
    return NavEstimate(
        t=1.0, p_l=np.array([0.5, -0.3, -h]), v_l=z3, P_pos=P_pos, P_vel=np.eye(3), yaw_rel=0.0, yaw_sigma=0.01,
        R_l_b=np.eye(3), mode="vision", b_acc=z3, gps_drift_w=z3, nis_last=1.0, accepted_last=True,
        handover_t=0.5, t_last_vision=0.9, resets=0, p_w_pad=z3, pad_yaw=0.0,
    )


CFG = GuidanceConfig(h_th_m=10.0, sigma_max_m=0.25)
SMALL = np.diag([0.01, 0.01, 0.02]) ** 2


def test_height_flag_is_eq41_with_height_from_the_estimate() -> None:
    # Eq. (41): valid iff h_avl ≤ h_th, h_avl = −p_l,z (pad frame z is down).
    assert validity(_est(10.0, SMALL), CFG).height_ok
    assert not validity(_est(10.001, SMALL), CFG).height_ok
    assert validity(_est(0.2, SMALL), CFG).height_ok
    f = validity(_est(7.5, SMALL), CFG)
    assert f.h_above_pad_m == pytest.approx(7.5)


def test_covariance_flag_uses_the_worst_direction() -> None:
    # Per-axis σ 0.2 m (< 0.25) but correlation 0.75 between x and y: the worst direction has variance
    # 0.04 + 0.03 = 0.07 m², σ = 0.265 m > 0.25 m, so the flag must drop.
    P = np.array([[0.04, 0.03, 0.0], [0.03, 0.04, 0.0], [0.0, 0.0, 0.01]])
    f = validity(_est(5.0, P), CFG)
    assert f.sigma_pos_m == pytest.approx(math.sqrt(0.07))
    assert not f.covariance_ok and not f.valid
    f = validity(_est(5.0, np.diag([0.2, 0.1, 0.1]) ** 2), CFG)
    assert f.covariance_ok and f.sigma_pos_m == pytest.approx(0.2)
    assert not validity(_est(5.0, np.full((3, 3), np.nan)), CFG).covariance_ok


@pytest.mark.parametrize(
    ("h", "sigma", "expected"),
    [(5.0, 0.1, (True, True, True)), (15.0, 0.1, (False, True, False)), (5.0, 0.5, (True, False, False)),
     (15.0, 0.5, (False, False, False))],
)
def test_valid_needs_both_flags(h: float, sigma: float, expected: tuple[bool, bool, bool]) -> None:
    f = validity(_est(h, np.eye(3) * sigma**2), CFG)
    assert isinstance(f, ValidityFlags)
    assert (f.height_ok, f.covariance_ok, f.valid) == expected


def test_flags_along_a_filtered_run() -> None:
    # Synthetic run (tests/relnav_synthetic.py): GPS-only until the hand-over at 3.05 s, where the position σ is
    # ≈ √(0.6² + 0.15²) = 0.62 m horizontally (the GPS drift), then vision at ~2 cm. With σ_max = 0.25 m the
    # covariance flag must be off before the hand-over and on from 1 s after it; height 15 → 9 m ≤ h_th = 20 m.
    syn = SynthConfig(duration_s=6.0)
    r = run_filter(generate(syn, 3), syn, every=10)
    cfg = GuidanceConfig(h_th_m=20.0, sigma_max_m=0.25)
    flags = [(e.t, validity(e, cfg)) for e in r.est]
    assert all(not f.covariance_ok and not f.valid for t, f in flags if t < 3.0)
    assert all(f.valid for t, f in flags if t >= 4.05)
    assert all(f.height_ok for _, f in flags)


@pytest.mark.parametrize(("kwargs", "field"), [({"h_th_m": 0.0, "sigma_max_m": 0.3}, "h_th_m"),
                                               ({"h_th_m": 10.0, "sigma_max_m": -1.0}, "sigma_max_m")])
def test_bad_thresholds_are_refused(kwargs: dict, field: str) -> None:
    # The thresholds are [guidance] keys: the schema's ranges refuse them, naming the key.
    with pytest.raises(ConfigError, match=f"guidance.{field}"):
        build(GuidanceConfig, kwargs, "<test>", "guidance")
