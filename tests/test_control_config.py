"""Tests of landsim.controller.config: [control] and the limits derived from it and the airframe."""
from __future__ import annotations

import math

import pytest

from landsim.airframes.airframe import load_airframe
from landsim.controller.config import ControlConfig, airframe_tilt_cap, limits_for
from landsim.core.config import build
from landsim.core.errors import ConfigError

G = 9.81


def test_the_tilt_is_capped_where_the_usable_thrust_still_holds_the_weight() -> None:
    af = load_airframe("quad_x")  # 1.5 kg, 4 × 9.025 N (kT ω_max²)
    t_max = 4 * 1.0e-5 * 950.0**2
    # acos(m g / (margin · T_max)): 0.7 → 54.4°, 0.45 → 25.9°
    assert math.degrees(airframe_tilt_cap(af, G, 0.7)) == pytest.approx(math.degrees(math.acos(1.5 * G / (0.7 * t_max))))
    lim = limits_for(ControlConfig(tilt_max_deg=35.0, thrust_margin=0.45), af, G)
    assert math.degrees(lim.tilt) == pytest.approx(math.degrees(math.acos(1.5 * G / (0.45 * t_max))))
    assert math.degrees(lim.tilt) < 35.0
    assert limits_for(ControlConfig(), af, G).tilt == pytest.approx(math.radians(45.0))  # the config binds


def test_the_wind_authority_is_the_tilt_share_not_kept_for_gusts() -> None:
    for name in ("quad_x", "hexa_x"):
        lim = limits_for(ControlConfig(gust_reserve=0.4), load_airframe(name), G)
        assert lim.integ_a == pytest.approx(0.6 * G * math.tan(lim.tilt))
        # 10 m/s of wind on the quad's drag area (CD·S 0.06 m², 1.5 kg) needs 2.45 m/s²: within the default authority
        assert lim.integ_a > 0.5 * 1.225 * 0.06 * 10.0**2 / 1.5
    lim = limits_for(ControlConfig(accel_xy_mps2=2.0, speed_xy_mps=7.0, speed_up_mps=2.0, speed_down_mps=1.5),
                     load_airframe("quad_x"), G)
    assert (lim.a_xy, lim.v_xy, lim.v_up, lim.v_down) == (2.0, 7.0, 2.0, 1.5)


@pytest.mark.parametrize(("table", "field"), [({"tilt_max_deg": 80.0}, "tilt_max_deg"), ({"gust_reserve": -0.1}, "gust_reserve"),
                                              ({"speed_up_mps": 0.5, "speed_down_mps": 2.0}, "speed_down_mps"),
                                              ({"tilt": 30.0}, "tilt")])
def test_bad_control_settings_are_refused_with_the_key_named(table: dict, field: str) -> None:
    with pytest.raises(ConfigError, match=f"field 'control.{field}'"):
        build(ControlConfig, table, "<test>", "control")
