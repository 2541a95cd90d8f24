"""Kinematic vehicle: flies a prescribed trajectory behind the same interface as the JSBSim vehicle.

It serves open-loop vision studies (LED paper §6): the camera follows an exact path and attitude, so that every
error comes from the vision stage alone. Rotor commands are accepted and ignored.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from landsim.core.frames import G0
from landsim.core.rotations import euler_to_quat, quat_to_dcm, quat_to_euler
from landsim.vehicle.state import VehicleState


@dataclass(frozen=True, slots=True)
class Waypoint:
    """A timed waypoint: time (s), NED position (m), and ZYX Euler attitude (rad) held from here on."""

    t: float
    p_w: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


class KinematicVehicle:
    """Piecewise-linear position through timed waypoints; attitude piecewise constant per segment.

    Args:
        waypoints: at least one waypoint, times strictly increasing.
        dt: step (s).
        gravity: the gravity of its world (m/s²), which its specific force balances.
    """

    def __init__(self, waypoints: list[Waypoint], dt: float, gravity: float = G0) -> None:
        if not waypoints:
            raise ValueError("a kinematic trajectory needs at least one waypoint")
        ts = np.array([w.t for w in waypoints], dtype=float)
        if np.any(np.diff(ts) <= 0):
            raise ValueError("waypoint times must be strictly increasing")
        self.dt = float(dt)
        self.gravity = float(gravity)
        self._ts = ts
        self._ps = np.array([w.p_w for w in waypoints], dtype=float)
        self._qs = np.array([euler_to_quat(*w.rpy) for w in waypoints])
        self._t0 = float(ts[0])
        self._t = self._t0
        self._k = 0  # steps taken: the clock is t0 + k·dt, as the loop's, so it never drifts off a waypoint time

    @property
    def t(self) -> float:
        """Current time (s)."""
        return self._t

    @property
    def t_end(self) -> float:
        """Time of the last waypoint (s)."""
        return float(self._ts[-1])

    def set_rotor_commands(self, u: list[float] | np.ndarray) -> None:
        """Accepted and ignored: the trajectory is prescribed."""

    def step(self) -> None:
        """Advance one step."""
        self._k += 1
        self._t = self._t0 + self._k * self.dt

    def advance(self, n: int) -> tuple[tuple[float, float, float], tuple[float, float, float], bool]:
        """Advance ``n`` steps; returns the mean specific force over them (m/s², body), the body rates at the end
        (rad/s) and `near_ground()`, as the JSBSim vehicle does."""
        sx = sy = sz = 0.0
        for _ in range(n):
            self.step()
            ax, ay, az = self.specific_force()
            sx, sy, sz = sx + ax, sy + ay, sz + az
        return (sx / n, sy / n, sz / n), self.body_rates(), self.near_ground()

    def specific_force(self) -> tuple[float, float, float]:
        """Specific force (m/s², body)."""
        return tuple(self.state().f_b.tolist())

    def body_rates(self) -> tuple[float, float, float]:
        """Body rates (rad/s)."""
        return tuple(self.state().omega_b.tolist())

    def true_yaw(self) -> float:
        """True heading (rad)."""
        return quat_to_euler(self.state().q_wb)[2]

    def near_ground(self) -> bool:
        """Whether the reference point is within 2 m of the ground."""
        return self.state().p_w[2] >= -2.0

    def v_down(self) -> float:
        """Vertical speed, down positive (m/s)."""
        return float(self.state().v_w[2])

    def on_ground(self) -> bool:
        """Whether the reference point is at or below the ground plane."""
        return self.state().on_ground

    def wind_w(self) -> np.ndarray:
        """No air in a kinematic study."""
        return np.zeros(3)

    def wind_row(self) -> list[float]:
        """No air in a kinematic study."""
        return [0.0, 0.0, 0.0]

    def truth_row(self) -> list[float]:
        """Position, velocity and attitude quaternion as 10 floats."""
        s = self.state()
        return [*s.p_w.tolist(), *s.v_w.tolist(), *s.q_wb.tolist()]

    def state_at(self, t: float) -> VehicleState:
        """Exact state at time ``t`` (s)."""
        ts, ps = self._ts, self._ps
        k = int(np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 1))
        if k >= len(ts) - 1:
            p, v = ps[-1].copy(), np.zeros(3)
        else:
            v = (ps[k + 1] - ps[k]) / (ts[k + 1] - ts[k])
            p = ps[k] + v * (max(t, ts[0]) - ts[k])
        q = self._qs[k]
        # Velocity is piecewise constant, so the acceleration is zero between waypoints.
        f_b = quat_to_dcm(q).T @ np.array([0.0, 0.0, -self.gravity])
        return VehicleState(t, p, v, q, np.zeros(3), f_b, bool(p[2] >= 0.0))

    def state(self) -> VehicleState:
        """State at the current time."""
        return self.state_at(self._t)
