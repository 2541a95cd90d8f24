"""Rotations on the hot path, in scalar floats and small numpy arrays (docs/frames.md).

Conventions
-----------
- Quaternions are scalar-first ``[w, x, y, z]`` and unit norm.
- ``q_wb`` rotates body-frame vectors into the world (NED) frame: ``v_w = R(q_wb) @ v_b``.
- Euler angles are aerospace ZYX (yaw ψ, pitch θ, roll φ), in radians.
- A matrix named ``R_a_b`` turns b-frame vectors into a-frame vectors.

Batch work over many rotations (recording, studies) uses ``scipy.spatial.transform.Rotation`` instead; the functions
here serve the per-step paths, where one scipy call costs more than the arithmetic.
"""
from __future__ import annotations

import math

import numpy as np


def quat_to_dcm(q: np.ndarray) -> np.ndarray:
    """Rotation matrix R(q) (3×3) of a unit quaternion ``[w, x, y, z]``."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def dcm_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` with w ≥ 0 of a rotation matrix (Shepperd's method)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array([(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s])
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array([(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s])
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array([(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s])
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def euler_to_quat_tuple(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Quaternion ``q_wb`` of ZYX Euler angles (rad), as a tuple of floats."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def euler_to_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Quaternion ``q_wb`` of ZYX Euler angles (rad)."""
    return np.array(euler_to_quat_tuple(roll, pitch, yaw))


def quat_to_euler(q: np.ndarray) -> tuple[float, float, float]:
    """ZYX Euler angles (roll, pitch, yaw) in rad of ``q_wb``."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def euler_to_dcm(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R_wb (3×3) of ZYX Euler angles (rad)."""
    return quat_to_dcm(euler_to_quat(roll, pitch, yaw))


def quat_from_axes(xx: float, xy: float, xz: float, yx: float, yy: float, yz: float, zx: float, zy: float,
                   zz: float) -> list[float]:
    """Quaternion ``[w, x, y, z]`` of the rotation whose matrix has the columns x = (xx, xy, xz), y, z (an
    orthonormal right-handed triad), in scalars: Shepperd's trace branch when it is safe (rotations below 90°),
    else `dcm_to_quat`."""
    tr = xx + yy + zz
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        return [0.25 * s, (yz - zy) / s, (zx - xz) / s, (xy - yx) / s]
    return dcm_to_quat(np.array([[xx, yx, zx], [xy, yy, zy], [xz, yz, zz]])).tolist()


def rot_z(yaw: float) -> np.ndarray:
    """Rotation about +z (down) by ``yaw`` rad: R_w_l of a pad with that yaw."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def quat_mul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product p ⊗ q (R(p⊗q) = R(p) R(q)); with (4, N) inputs, N products at once (shape (4, N))."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return np.array(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ]
    )


#: (3, 9) map from a vector m to the entries of [m]×, row-major: [m]×[j, l] = Σ_q SKEW_MAP[q, 3j + l] m_q, so that
#: ``(m @ SKEW_MAP).reshape(-1, 3, 3)`` is the stack of [m_i]× of the rows of m (N, 3).
SKEW_MAP = np.array(
    [[0, 0, 0, 0, 0, -1, 0, 1, 0], [0, 0, 1, 0, 0, 0, -1, 0, 0], [0, -1, 0, 1, 0, 0, 0, 0, 0]], dtype=float
)


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix [v]× with [v]× u = v × u."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def so3_exp_rows(tx: float, ty: float, tz: float) -> tuple[float, ...]:
    """`so3_exp` of the rotation vector (tx, ty, tz) (rad) as its nine entries, row-major, in Python floats (for the
    per-step paths that go on in scalars)."""
    th2 = tx * tx + ty * ty + tz * tz
    if th2 < 1e-12:
        a, b = 1.0, 0.5
    else:
        th = math.sqrt(th2)
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th2
    return (1.0 - b * (ty * ty + tz * tz), -a * tz + b * tx * ty, a * ty + b * tx * tz,
            a * tz + b * tx * ty, 1.0 - b * (tx * tx + tz * tz), -a * tx + b * ty * tz,
            -a * ty + b * tx * tz, a * tx + b * ty * tz, 1.0 - b * (tx * tx + ty * ty))


def so3_exp(phi: np.ndarray) -> np.ndarray:
    """Rotation matrix exp([φ]×) (3×3) of a rotation vector φ (rad), by Rodrigues' formula in scalars:
    exp([φ]×) = I + a [φ]× + b [φ]×² with a = sin θ/θ, b = (1 − cos θ)/θ², θ = |φ|."""
    r = so3_exp_rows(float(phi[0]), float(phi[1]), float(phi[2]))
    return np.array([r[0:3], r[3:6], r[6:9]])


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector φ (rad) with exp([φ]×) = R."""
    c = max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0))
    th = math.acos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-7:
        return 0.5 * w
    if math.pi - th < 1e-6:
        # Near π the antisymmetric part vanishes; take the axis from the symmetric part.
        B = (R + np.eye(3)) / 2.0
        axis = np.sqrt(np.clip(np.diag(B), 0.0, None))
        k = int(np.argmax(axis))
        axis = B[k] / axis[k]
        return th * axis / np.linalg.norm(axis)
    return th / (2.0 * math.sin(th)) * w


def attitude_error(R_true: np.ndarray, R_est: np.ndarray) -> tuple[float, np.ndarray]:
    """docs/frames.md attitude error: angle (rad) of R_trueᵀ R_est and its small-angle vector (φx, φy, φz)."""
    phi = so3_log(R_true.T @ R_est)
    return float(np.linalg.norm(phi)), phi


def wrap_pi(a: float) -> float:
    """Angle (rad) wrapped to [−π, π): π itself maps to −π."""
    return (a + math.pi) % (2 * math.pi) - math.pi
