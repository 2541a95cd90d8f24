"""The typed messages (core/messages.py): the derived quantities of `NavEstimate` against hand computations, and
that the messages crossing the truth boundary cannot be changed after they are made."""
import dataclasses
import math

import numpy as np
import pytest

from landsim.core.messages import GpsSample, HeadingSample, ImuSample, NavEstimate, Setpoint, VisionFix, sym3_max_eig


def _nav(p_l=(1.0, 2.0, -3.0), v_l=(0.5, -1.0, 0.2), P_pos=None, p_w_pad=(10.0, 20.0, 0.0), pad_yaw=math.pi / 2):
    P_pos = np.diag([4.0, 1.0, 9.0]) if P_pos is None else np.asarray(P_pos, float)
    return NavEstimate(
        t=12.0, p_l=np.array(p_l, float), v_l=np.array(v_l, float), P_pos=P_pos,
        P_vel=np.eye(3) * 0.01, yaw_rel=0.1, yaw_sigma=0.02, R_l_b=np.eye(3), mode="vision", b_acc=np.zeros(3),
        gps_drift_w=np.zeros(3), nis_last=1.2, accepted_last=True, handover_t=3.0, t_last_vision=11.9, resets=0,
        p_w_pad=np.array(p_w_pad, float), pad_yaw=pad_yaw,
    )


def test_world_position_and_velocity_from_the_pad_frame():
    # Pad yawed 90°: its x axis points east, its y axis south. A pad vector (a, b, c) is the world
    # vector (−b, a, c); the pad centre is at (10, 20, 0).
    e = _nav()
    np.testing.assert_allclose(e.p_w, [10.0 - 2.0, 20.0 + 1.0, -3.0], atol=1e-12)
    np.testing.assert_allclose(e.v_w, [1.0, 0.5, 0.2], atol=1e-12)
    # Pad yawed −30° at the origin: world = [[c, −s, 0], [s, c, 0], [0, 0, 1]] · pad with ψ = −30°.
    c, s = math.cos(math.radians(-30.0)), math.sin(math.radians(-30.0))
    e = _nav(p_l=(2.0, 0.0, -1.0), v_l=(0.0, 1.0, 0.0), p_w_pad=(0.0, 0.0, 0.0), pad_yaw=math.radians(-30.0))
    np.testing.assert_allclose(e.p_w, [2 * c, 2 * s, -1.0], atol=1e-12)
    np.testing.assert_allclose(e.v_w, [-s, c, 0.0], atol=1e-12)
    # An unrotated pad only shifts the position, and never the velocity.
    e = _nav(pad_yaw=0.0)
    np.testing.assert_allclose(e.p_w, [11.0, 22.0, -3.0], atol=1e-12)
    np.testing.assert_allclose(e.v_w, [0.5, -1.0, 0.2], atol=1e-12)


def test_height_is_above_the_pad_surface():
    assert _nav(p_l=(1.0, 2.0, -3.0)).height_m == 3.0  # z down in the pad frame: 3 m above the pad
    assert _nav(p_l=(0.0, 0.0, 0.25)).height_m == -0.25
    # The pad's own world position does not enter: the height is relative to the pad surface.
    assert _nav(p_l=(0.0, 0.0, -7.0), p_w_pad=(5.0, 5.0, -2.0)).height_m == 7.0


def test_sigma_pos_is_the_worst_direction():
    assert _nav(P_pos=np.diag([4.0, 1.0, 9.0])).sigma_pos_m == pytest.approx(3.0, rel=1e-12)
    # Correlated horizontal block [[2, 1], [1, 2]]: eigenvalues 3 and 1, so √3 along the diagonal (1, 1)/√2.
    P = np.array([[2.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 0.5]])
    assert _nav(P_pos=P).sigma_pos_m == pytest.approx(math.sqrt(3.0), rel=1e-12)
    # Larger than every per-axis σ (√2 here): the worst direction is not an axis.
    assert _nav(P_pos=P).sigma_pos_m > math.sqrt(P.diagonal().max())
    # A round-off-negative eigenvalue does not make it nan, and a non-finite covariance does.
    assert _nav(P_pos=np.diag([-1e-18, -1e-18, -1e-18])).sigma_pos_m == 0.0
    assert math.isnan(_nav(P_pos=np.diag([1.0, np.inf, 1.0])).sigma_pos_m)
    assert math.isnan(_nav(P_pos=np.diag([1.0, 1.0, np.nan])).sigma_pos_m)


def test_messages_are_immutable():
    fix = GpsSample(1.0, np.zeros(3), np.zeros(3), 0.6, 0.05)
    nav = _nav()
    vf = VisionFix(1.0, np.eye(3), np.zeros(3), np.eye(6))
    for msg, name in [(fix, "p_w"), (nav, "p_l"), (vf, "cov"), (Setpoint("land"), "mode")]:
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(msg, name, None)
    imu = ImuSample(0.0, (0.0, 0.0, -9.81), (0.0, 0.0, 0.0))
    with pytest.raises(AttributeError):
        imu.f_b = (0.0, 0.0, 0.0)  # type: ignore[misc]
    with pytest.raises(AttributeError):
        HeadingSample(0.0, 1.0).yaw = 0.0  # type: ignore[misc]
    # Defaults of the guidance setpoint: a hold at the origin, heading north, no speed cap.
    assert Setpoint("position") == Setpoint("position", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, None)
    assert nav.bearing_updates == 0


def test_closed_form_largest_eigenvalue_matches_lapack():
    # The trigonometric solution of the characteristic cubic against LAPACK's eigvalsh, on covariances (SPD, with
    # ratios up to 10⁸), indefinite symmetric matrices, repeated eigenvalues and a multiple of the identity.
    rng = np.random.default_rng(4)
    cases = [np.eye(3) * 2.5, np.diag([1.0, 1.0, 3.0]), np.diag([3.0, 1.0, 1.0]), np.zeros((3, 3))]
    for _ in range(200):
        Q = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        cases.append(Q @ np.diag(10.0 ** rng.uniform(-8, 0, 3)) @ Q.T)
        B = rng.normal(size=(3, 3))
        cases.append(B + B.T)
    for A in cases:
        lam = np.linalg.eigvalsh(A)
        assert abs(sym3_max_eig(A) - lam[-1]) <= 1e-12 * max(np.abs(lam).max(), 1e-300) + 1e-300
    assert math.isnan(sym3_max_eig(np.full((3, 3), np.nan)))
    assert math.isnan(sym3_max_eig(np.diag([1.0, np.inf, 1.0])))
