"""Onboard attitude estimator (AHRS) running on the simulated IMU."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class AttitudeEstimate:
    """AHRS output.

    Attributes:
        t: time (s).
        q_wb: estimated attitude body→world, scalar first, shape (4,).
        omega_b: bias-corrected body rates (rad/s), shape (3,).
        tilt_sigma: 1-σ roll/pitch uncertainty (rad).
        yaw_sigma: 1-σ heading uncertainty (rad).
    """

    t: float
    q_wb: np.ndarray
    omega_b: np.ndarray
    tilt_sigma: float
    yaw_sigma: float
