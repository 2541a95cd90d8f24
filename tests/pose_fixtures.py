"""Shared set-up of the pose tests: the default pad (a = 1.5 m), the LED paper's camera (fx = fy = 512 px, principal
point at the centre), poses and a Monte Carlo helper."""
from __future__ import annotations

import math

import numpy as np

from landsim.core.camera import project
from landsim.core.frames import R_BC_DOWN
from landsim.core.rotations import euler_to_dcm, so3_exp
from landsim.vision.pose import TiltPrior, nees, pose_error

A_M = 1.5
LAYOUT = {"D": (0, 0), "A": (2, -2), "E": (2, 2), "C": (-2, 2), "G": (-2, -2), "B": (-1, 1), "F": (-1, -1),
          "X": (0, -2), "Y": (0, 2), "Z": (-1, 0)}
NAMES = list(LAYOUT)
PTS = np.array([[A_M * x, A_M * y, 0.0] for x, y in LAYOUT.values()])
K = np.array([[512.0, 0.0, 511.5], [0.0, 512.0, 383.5], [0.0, 0.0, 1.0]])
SIGMA = 0.5


def cam_pose(h: float, x: float = 0.0, y: float = 0.0, roll: float = 0.0, pitch: float = 2.0, yaw: float = 0.0):
    """(R_pad_cam, p_pad_cam) of a vehicle at height h (m) with ZYX attitude in degrees, LED paper camera mount."""
    R_wb = euler_to_dcm(math.radians(roll), math.radians(pitch), math.radians(yaw))
    return R_wb @ R_BC_DOWN, np.array([x, y, -h])


def true_tilt(R: np.ndarray, sigma_rad: float) -> TiltPrior:
    return TiltPrior(R.T @ np.array([0.0, 0.0, 1.0]), sigma_rad**2 * np.eye(2))


POSES = [
    cam_pose(5.0, 0.5, -0.3, 0, 2, 0),
    cam_pose(10.0, 3.0, 1.0, 4, -6, 35),
    cam_pose(30.0, -20.0, 0.0, 0, 2, 0),
    cam_pose(50.0, 2.0, 5.0, -3, 8, -120),
]


def _trials(solver, R, p, n: int, seed: int, tilt_sigma: float | None = None):
    rng = np.random.default_rng(seed)
    uv = project(R, p, PTS, K)
    errs, ne, covs = [], [], []
    for _ in range(n):
        tilt = None
        if tilt_sigma is not None:
            eps = rng.normal(0, tilt_sigma, 2)
            # measured down = R_trueᵀ exp(−[ε]×) e_z (the TiltPrior convention)
            tilt = TiltPrior(R.T @ so3_exp(-np.array([eps[0], eps[1], 0.0])) @ np.array([0.0, 0.0, 1.0]),
                             tilt_sigma**2 * np.eye(2))
        sol = solver(uv + rng.normal(0, SIGMA, uv.shape), PTS, K, SIGMA, names=NAMES, tilt=tilt)
        errs.append(pose_error(R, p, sol.R_pad_cam, sol.p_pad_cam))
        ne.append(nees(sol, R, p))
        covs.append(sol.cov)
    return np.array(errs), np.array(ne), np.array(covs)
