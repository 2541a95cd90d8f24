"""Tests of landsim.vision.pnp: OpenCV's solvers as baselines (homography decomposition, IPPE, SQPnP)."""
from __future__ import annotations

import numpy as np
import pytest
from pose_fixtures import NAMES, PTS, SIGMA, K, cam_pose

from landsim.core.camera import project
from landsim.vision.pnp import homography_cv, pnp_ippe, pnp_sqpnp
from landsim.vision.pose import PoseInputError, pose_error


@pytest.mark.parametrize(("solver", "pitch"), [(homography_cv, 2.0), (pnp_ippe, 0.0), (pnp_sqpnp, 0.0)])
def test_a_near_nadir_view_is_solved_exactly(solver, pitch: float) -> None:
    # Looking down at the pad: the plane normal is (nearly) the camera axis, where OpenCV's analytic homography
    # decomposition takes square roots of near-zeros (the reason for _Q_HOMOG). homography_cv at exactly 0° pitch
    # right over the pad centre returns no solution (a known limit of the baseline, not of the closed-loop solvers).
    R, p = cam_pose(20.0, 0.5, -0.3, 0, pitch, 0)
    sol = solver(project(R, p, PTS, K), PTS, K, SIGMA, names=NAMES)
    assert sol is not None and np.all(np.isfinite(sol.cov))
    assert np.max(np.abs(pose_error(R, p, sol.R_pad_cam, sol.p_pad_cam))) < 1e-6


def test_the_baselines_refuse_too_few_points() -> None:
    R, p = cam_pose(20.0)
    uv = project(R, p, PTS, K)
    for solver in (homography_cv, pnp_ippe, pnp_sqpnp):
        with pytest.raises(PoseInputError):
            solver(uv[:3], PTS[:3], K, SIGMA)
