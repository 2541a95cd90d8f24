"""[guidance]: the mission and every threshold of the landing state machine and its validity flags."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from landsim.core.config import param


#: The default final height in units of the pad's fit height (`landsim.core.camera.fit_height_m`): 4.5 m for the
#: default pad, where its outer markers start to leave the frame of a vehicle drifting off the centre.
FINAL_HEIGHT_FIT = 1.125


@dataclass(frozen=True)
class GuidanceConfig:
    """[guidance]: the mission and every threshold of the landing state machine."""

    mode: Literal["gps-landing", "vision-landing", "hold", "offboard", "aruco-static", "aruco-adaptive"] = param(
        "gps-landing", doc="GPS-only landing (ArUco paper baseline), vision-guided landing, hold position, offboard "
                           "(an external program flies it over MAVLink: docs/mavlink.md), or the ArUco paper's "
                           "Algorithm 1 (aruco-static) or Algorithm 2 (aruco-adaptive) on a fiducial pad "
                           "(docs/aruco_landing.md)")
    cruise_height_m: float = param(20.0, lo=1.0, hi=500.0, unit="m", doc="approach height above ground")
    cruise_speed_mps: float = param(4.0, lo=0.1, hi=15.0, unit="m/s", doc="approach speed")
    arrive_radius_m: float = param(0.5, lo=0.05, hi=20.0, unit="m", doc="horizontal distance that counts as over the pad")
    settle_s: float = param(2.0, lo=0.0, hi=60.0, unit="s", doc="hover over the pad before descending (GPS landing)")
    descent_rate_mps: float = param(1.0, lo=0.1, hi=3.0, unit="m/s", doc="GPS landing descent speed; also the final-phase speed")
    land_detect_s: float = param(1.0, lo=0.1, hi=10.0, unit="s", doc="time the land detector must hold before disarming")
    # Vision-guided landing (LED paper pad, ArUco paper Algorithm 2 strategy).
    search_hold_s: float = param(8.0, lo=0.5, hi=120.0, unit="s", doc="search: hold this long without a detection, then climb and retry")
    search_climb_m: float = param(2.0, lo=0.0, hi=50.0, unit="m", doc="search: climb per retry (ArUco Alg. 2 climbs 1 m)")
    max_retries: int = param(3, lo=0, hi=20, doc="search retries before the abort")
    align_timeout_s: float = param(30.0, lo=1.0, hi=600.0, unit="s", doc="align: longest hold outside the border or without the validity flag")
    identify_timeout_s: float = param(20.0, lo=1.0, hi=300.0, unit="s", doc="identify: longest hold for the blink codes")
    lost_timeout_s: float = param(3.0, lo=0.1, hi=60.0, unit="s", doc="target unseen this long during align/descend: back to search")
    alpha_high_deg: float = param(20.0, lo=1.0, hi=60.0, unit="deg", doc="virtual border half-angle above z2 (ArUco Table 1)")
    alpha_low_deg: float = param(10.0, lo=1.0, hi=60.0, unit="deg", doc="virtual border half-angle below z2")
    z2_m: float = param(13.0, lo=0.0, hi=500.0, unit="m", doc="height where the border narrows (ArUco Table 1)")
    full_stick_mps: float = param(8.0, lo=0.5, hi=15.0, unit="m/s", doc="vertical speed of 100 % stick (maps the ArUco percentages)")
    full_stick_h_mps: float = param(10.0, lo=0.5, hi=30.0, unit="m/s", doc="horizontal speed of 100 % stick")
    v1_pct: float = param(15.0, lo=0.1, hi=100.0, unit="%", doc="horizontal speed farther than 1 m from the pad (ArUco Table 2)")
    v2_pct: float = param(5.0, lo=0.1, hi=100.0, unit="%", doc="horizontal speed within 1 m of the pad (ArUco Table 2)")
    descent_max_pct: float = param(60.0, lo=1.0, hi=100.0, unit="%", doc="descent speed cap (ArUco Alg. 2: 60 %)")
    descent_pct_per_m: float = param(2.0, lo=0.1, hi=20.0, unit="%/m", doc="descent speed per metre of height (Alg. 2: 2 %)")
    slow_below_m: float = param(6.0, lo=0.5, hi=50.0, unit="m", doc="below this height descend at v3 (Alg. 2: 6 m)")
    v3_pct: float = param(10.0, lo=1.0, hi=100.0, unit="%", doc="slow descent speed (ArUco Table 2: v3 = 10 %)")
    final_height_m: float | None = param(
        None, lo=0.2, hi=50.0, unit="m",
        doc="below it the pad leaves the field of view: final phase. Unset (the default), it follows the pad's size: "
            "1.125 h_fit (4.5 m for the default 6 m pad and 1024×768, 90° camera), with h_fit = pad half-extent / "
            "tan(half the smaller field of view) the lowest height at which the whole pad fits the frame; a number "
            "sets the height whatever the pad")
    final_timeout_s: float = param(
        15.0, lo=1.0, hi=120.0, unit="s",
        doc="longest final phase on the filter's prediction; a final phase that starts high (a large pad) gets at "
            "least twice the time the descent schedule needs from the final height")
    abort_action: Literal["hold", "gps-land"] = param("hold", doc="on abort: climb and hold, or land on GPS")
    abort_climb_m: float = param(5.0, lo=0.0, hi=100.0, unit="m", doc="climb before holding on abort")
    h_th_m: float = param(35.0, lo=0.5, hi=500.0, unit="m", doc="LED paper Eq. 41 height threshold of the validity flag")
    wind_abort_s: float = param(5.0, lo=0.5, hi=120.0, unit="s", doc="abort a vision landing (climb and hold, never land) when the controller's wind-holding authority stays saturated this long")
    sigma_max_m: float = param(0.5, lo=0.001, hi=50.0, unit="m", doc="covariance flag: largest position σ that is valid")
    # Offboard control (mode = "offboard"): the failsafe when the external program's setpoints stop.
    offboard_timeout_s: float = param(1.0, lo=0.1, hi=30.0, unit="s", doc="offboard: setpoints older than this have stopped: the failsafe holds")
    offboard_hold_s: float = param(5.0, lo=0.0, hi=300.0, unit="s", doc="offboard failsafe: hold this long, then land where the vehicle is")
    offboard_start_s: float = param(30.0, lo=1.0, hi=3600.0, unit="s", doc="offboard: no program takes control this long after the start: land")

    # The ArUco paper's Algorithms 1 and 2 (guidance/aruco_landing.py, docs/aruco_landing.md).
    z1_m: float = param(0.30, lo=0.05, hi=10.0, unit="m", doc="ArUco Alg. 1/2: below this altitude the flight controller lands (Table 1)")
    marker_timeout_s: float = param(30.0, lo=1.0, hi=600.0, unit="s", doc="ArUco Alg. 1/2: abort after this long without a marker")
    recovery_climb_m: float = param(1.0, lo=0.0, hi=20.0, unit="m", doc="ArUco Alg. 2: climb this much when the marker is lost")
    static_move_pct: float = param(5.0, lo=0.1, hi=100.0, unit="%", doc="ArUco Alg. 1: roll and pitch stick while moving (§5: 5 %)")
    static_descent_pct: float = param(10.0, lo=0.1, hi=100.0, unit="%", doc="ArUco Alg. 1: throttle lowered by this while descending (§5: 10 %)")
    land_speed_mps: float = param(0.5, lo=0.1, hi=3.0, unit="m/s", doc="ArUco: the flight controller's land descent below z1 (ArduCopter LAND_SPEED)")

    def final_height(self, fit_height_m: float | None) -> float:
        """The final-phase height (m) for a pad of fit height ``fit_height_m`` (m): ``final_height_m`` when set, else
        `FINAL_HEIGHT_FIT` · h_fit."""
        if self.final_height_m is not None:
            return self.final_height_m
        if fit_height_m is None:
            raise ValueError("final_height_m is unset: give the pad's fit height (landsim.core.camera.fit_height_m)")
        return FINAL_HEIGHT_FIT * fit_height_m
