"""The pinhole camera's geometry: intrinsics, distortion, mount and lever arm, projection and its Jacobian.

The same description serves the camera model on the truth side (which renders frames) and the onboard vision stage
and filter (which invert them). Conventions (docs/frames.md): camera x right, y down, z along the optical axis;
OpenCV pixels, the centre of pixel (row j, column i) at (u, v) = (i, j), the image spanning
[−0.5, W − 0.5] × [−0.5, H − 0.5]. ``CameraModel.from_fov`` puts the principal point at the exact image centre
((W − 1)/2, (H − 1)/2) and sets fx = (W/2)/tan(HFOV/2) (1024 px, 90° ⇒ 512 px), square pixels.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from landsim.core.frames import R_BC_DOWN
from landsim.core.rotations import SKEW_MAP


@dataclass(frozen=True, eq=False)
class CameraModel:
    """Pinhole camera with optional radial-tangential (OpenCV / Brown) distortion and its mount on the vehicle.

    Attributes:
        width, height: image size (px).
        fx, fy: focal lengths (px).
        cx, cy: principal point (px, OpenCV convention: pixel centres at integers).
        dist: distortion coefficients (k1, k2, p1, p2, k3), shape (5,); zeros = ideal pinhole.
        R_bc: camera → body rotation (3×3), default the LED paper's downward mount ``R_BC_DOWN``.
        lever_b: camera optical centre in the body frame (m), shape (3,).
        rate_hz: frame rate (Hz).
        exposure_s: exposure time (s).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    R_bc: np.ndarray = field(default_factory=lambda: R_BC_DOWN.copy())
    lever_b: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rate_hz: float = 10.0
    exposure_s: float = 0.01

    @classmethod
    def from_fov(cls, width: int = 1024, height: int = 768, hfov_deg: float = 90.0, **kw) -> "CameraModel":
        """Intrinsics from resolution and horizontal field of view (deg): fx = fy = (W/2)/tan(HFOV/2).

        Extra keyword arguments (dist, R_bc, lever_b, rate_hz, exposure_s) go to the constructor.
        """
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0, **kw)

    @cached_property
    def K(self) -> np.ndarray:
        """Intrinsic matrix (3×3), LED paper Eq. 10; built once (the model is frozen) and read-only."""
        K = np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])
        K.flags.writeable = False
        return K

    @cached_property
    def K_inv(self) -> np.ndarray:
        """K⁻¹ (3×3), read-only: pixel → ray, which the vision stage needs on every frame."""
        Ki = np.linalg.inv(self.K)
        Ki.flags.writeable = False
        return Ki

    @cached_property
    def has_distortion(self) -> bool:
        """True when any distortion coefficient is non-zero (evaluated once: the model is frozen, and the vision
        stage and the camera ask on every frame and projection)."""
        return bool(np.any(self.dist != 0))

    def frame_time(self, index: int) -> float:
        """Mid-exposure time (s) of frame ``index``: index / rate_hz."""
        return index / self.rate_hz

    def camera_pose(self, R_wb: np.ndarray, p_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Camera pose in the world of a body at attitude ``R_wb`` (3×3) and position ``p_w`` (m, NED):
        ``R_w_c = R_wb R_bc`` and ``p_w_c = p_w + R_wb lever_b`` (LED paper Eq. 1)."""
        return R_wb @ self.R_bc, np.asarray(p_w, float) + R_wb @ self.lever_b

    @staticmethod
    def world_to_camera(R_w_c: np.ndarray, p_w_c: np.ndarray, p_w: np.ndarray) -> np.ndarray:
        """World points (N, 3) → camera frame (N, 3): ``p_c = R_w_cᵀ (p_w − p_w_c)``."""
        return (np.asarray(p_w, float) - p_w_c) @ R_w_c

    def project(self, p_c: np.ndarray) -> np.ndarray:
        """Project camera-frame points (N, 3) (m) to pixels (N, 2), distortion included (paper Eq. 8).

        Points with z ≤ 0 (behind the camera) give NaN.
        """
        p_c = np.atleast_2d(np.asarray(p_c, float))
        z = p_c[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where(z > 0, p_c[:, 0] / z, np.nan)
            y = np.where(z > 0, p_c[:, 1] / z, np.nan)
        if self.has_distortion:
            x, y = self._distort(x, y)
        return np.column_stack([self.fx * x + self.cx, self.fy * y + self.cy])

    def _distort(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k1, k2, p1, p2, k3 = self.dist
        r2 = x * x + y * y
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        return xd, yd

    def undistort_px(self, px: np.ndarray) -> np.ndarray:
        """Distorted pixels (N, 2) → ideal pinhole pixels (N, 2) with the same K (identity without distortion).

        Detection and pose solvers work on these, because distortion bends the lines the invariants rely on.
        """
        px = np.atleast_2d(np.asarray(px, float))
        if not self.has_distortion or len(px) == 0:
            return px.copy()
        import cv2

        out = cv2.undistortPoints(px.reshape(-1, 1, 2), self.K, self.dist, P=self.K)
        return out.reshape(-1, 2)

    @property
    def tan_half_fov(self) -> float:
        """tan of half the smaller field of view: min(W/(2 fx), H/(2 fy)) (0.75 for 1024×768 at 90° horizontal)."""
        return tan_half_fov(self.width, self.height, self.fx, self.fy)

    def fit_height_m(self, half_extent_m: float) -> float:
        """`fit_height_m` of a square of half-side ``half_extent_m`` (m) seen by this camera."""
        return fit_height_m(half_extent_m, self.width, self.height, self.fx, self.fy)

    def disc_radius_px(self, diameter_m: np.ndarray, z_c: np.ndarray) -> np.ndarray:
        """Image radius (px) of a light of ``diameter_m`` at depth ``z_c`` (m): fx·(d/2)/z."""
        return self.fx * 0.5 * np.asarray(diameter_m, float) / np.asarray(z_c, float)

    def disc_inside(self, px: np.ndarray, r_px: np.ndarray) -> np.ndarray:
        """True where the whole image disc of radius ``r_px`` around ``px`` (N, 2) lies inside the frame."""
        u, v = px[:, 0], px[:, 1]
        with np.errstate(invalid="ignore"):
            return ((u - r_px >= -0.5) & (u + r_px <= self.width - 0.5)
                    & (v - r_px >= -0.5) & (v + r_px <= self.height - 0.5))




def tan_half_fov(width: int, height: int, fx: float, fy: float) -> float:
    """tan of half the smaller field of view of a W×H image with focal lengths fx, fy (px): min(W/(2 fx), H/(2 fy))."""
    return min(0.5 * width / fx, 0.5 * height / fy)


def fit_height_m(half_extent_m: float, width: int, height: int, fx: float, fy: float) -> float:
    """The fit height h_fit (m): the lowest height from which a camera looking straight down over the centre of a
    square of half-side ``half_extent_m`` (m) sees all of it, h_fit = e / tan(φ/2) with φ the smaller field of view.

    Below it a pad overflows the frame, so every height that depends on a pad's size is a multiple of it: 4 m for
    the default 6 m pad (e = 3 m) and the 1024×768, 90° camera (tan(φ/2) = 384/512 = 0.75).
    """
    return half_extent_m / tan_half_fov(width, height, fx, fy)


def project(R_pad_cam: np.ndarray, p_pad_cam: np.ndarray, pts_l: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Pixel projections (N, 2) of pad points ``pts_l`` (N, 3) for a camera pose (paper Eq. 7–8, 10)."""
    xc = (pts_l - p_pad_cam) @ R_pad_cam  # rows: r_s^c = R_cl (r_s^l − r_oc^l)
    uvw = xc @ K.T
    return uvw[:, :2] / uvw[:, 2:3]


def projection_jacobian(
    R_pad_cam: np.ndarray, p_pad_cam: np.ndarray, pts_l: np.ndarray, K: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Projections (N, 2) and their Jacobian (2N, 6) with respect to ``[δθ, δp]`` (module convention).

    With ``R = exp([δθ]×) R₀`` and ``p = p₀ + δp``: ``x_c = R₀ᵀ(X − p₀) + R₀ᵀ[X − p₀]× δθ − R₀ᵀ δp``.
    Rows are ordered ``u₀, v₀, u₁, v₁, …``. Written as a dozen whole-array operations: this runs in every
    Levenberg–Marquardt iteration, and numpy's per-call overhead, not the arithmetic, is the cost for 10 points.
    """
    d = pts_l - p_pad_cam  # (N,3) pad-frame vectors camera → marker
    xc = d @ R_pad_cam  # (N,3) camera frame
    (fx, s, cx), (_, fy, cy), _ = K.tolist()
    iz = 1.0 / xc[:, 2:3]  # (N,1)
    nrm = xc[:, :2] * iz  # (N,2) normalised image coordinates (x/z, y/z)
    # w = (fx x/z + s y/z, fy y/z): the pixel offsets from the principal point, (N,2)
    w = nrm @ np.array([[fx, 0.0], [s, fy]])
    uv = w + (cx, cy)
    # ∂(u,v)/∂x_c (paper Eq. 8 differentiated) = (1/z) [[fx, s, −w_u], [0, fy, −w_v]]; times R₀ᵀ it is
    # (1/z) (C − w ⊗ R₀[:, 2]) with C = [[fx, s, 0], [0, fy, 0]] R₀ᵀ (pad-frame row vectors, (N,2,3))
    Rt = R_pad_cam.T
    C = np.array([[fx, s, 0.0], [0.0, fy, 0.0]]) @ Rt
    JpR = (C - w[:, :, None] * Rt[2]) * iz[:, :, None]
    # ∂x_c/∂δθ = R₀ᵀ [d]×, ∂x_c/∂δp = −R₀ᵀ; a row vector a times [d]× is (a × d)ᵀ: one batched product with [d]×
    J = np.concatenate([JpR @ (d @ SKEW_MAP).reshape(-1, 3, 3), -JpR], axis=2)  # (N,2,6)
    return uv, J.reshape(-1, 6)
