"""Typed vehicle state at the truth boundary.

`VehicleState` is the simulator's truth. Sensors, scoring and logging read it; the estimator, guidance and
control never do (they see `sensors.*Sample` and estimates only).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from landsim.core.rotations import quat_to_dcm


@dataclass(frozen=True, slots=True)
class VehicleState:
    """True vehicle state in SI units.

    Attributes:
        t: simulation time (s).
        p_w: position of the body reference point in world NED (m), shape (3,).
        v_w: velocity in world NED (m/s), shape (3,).
        q_wb: attitude quaternion body→world, scalar first, shape (4,).
        omega_b: body rates p, q, r (rad/s), shape (3,).
        f_b: specific force in body FRD (m/s²), shape (3,): what an ideal accelerometer reads.
        on_ground: any contact point has weight on wheels.
    """

    t: float
    p_w: np.ndarray
    v_w: np.ndarray
    q_wb: np.ndarray
    omega_b: np.ndarray
    f_b: np.ndarray
    on_ground: bool

    @property
    def R_wb(self) -> np.ndarray:
        """Rotation matrix body→world (3×3)."""
        return quat_to_dcm(self.q_wb)

    @property
    def height_m(self) -> float:
        """Height above the ground plane (m, up positive)."""
        return -float(self.p_w[2])
