"""Landing pad detection with the finder markers (LED paper §4.1, the five steps).

1. *Detect markers* — done before this module (``vision.blobs`` on raster frames, or the geometric camera).
2. *Find two sets of four collinear points.* Instead of the paper's brute-force traversal of all C(N, 4) sets
   (27 405 for 30 blobs), every pair of points is taken as the two ends of a set and one vectorised pass measures
   the distance to that segment's line of every point between them (N(N−1)/2 × N distances). A segment holding
   ≥ 4 points within the noise tolerance yields its 4-point subsets as candidates; each is confirmed by a
   total-least-squares line fit.
3. *Identify the sets by the rotation direction:* the vector D→A turns clockwise into D→E when the camera is above
   the pad. In pixel coordinates (y down) a clockwise turn on screen has a positive cross product (SPEC §2).
4. *Identify each finder marker* by its order along its line: projective maps keep the order of points on a line
   (up to reversal) for points in front of the camera, and the shared marker D's place in the order fixes the
   reversal.
5. *Self-check with the cross ratio* of each set against the pad's derived value.

Tolerances come from the pixel noise σ: a point at parameter t along the line through points i (t = 0) and
j (t = 1) is off that line by a Gaussian of σ·sqrt(1 + (1 − t)² + t²) (its own noise plus the endpoints'), so a
point counts as collinear within ``k_sigma`` of those σ. The cross-ratio tolerance is ``k_sigma`` times its σ by
first-order propagation of σ through the cross ratio of the four positions along the line.

Robustness beyond the paper (``strict=False``, the default): more than two collinear 4-sets (spurious blobs, two
pads in view) do not fail the frame; every pair of 4-sets sharing one point is tried and only pairs passing steps
3–5 survive. ``strict=True`` applies the paper's rule: exactly two sets of exactly four collinear points.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from vision.pad import PadModel, cross2

#: Collinearity and cross-ratio tolerance in noise σ: a 4σ Gaussian gate rejects a true marker with probability
#: 6e-5 per test.
K_SIGMA = 4.0


@dataclass(frozen=True, eq=False)
class Detected:
    """A detected pad candidate: every finder marker found and named.

    Attributes:
        pad: the pad model whose finder layout was matched.
        finder_idx: for each marker of the pad, the index into ``points_px`` (−1 for active markers), shape (N_m,).
        px_by_marker: pixel per marker (N_m, 2); NaN for active markers.
        points_px: all points given to the detector (P, 2).
        others: indices into ``points_px`` of the points not used as finder markers (active-marker candidates).
        sigma_px: pixel noise σ used for the tolerances (px).
        cross_ratios: measured cross ratios of the two finder sets (2,).
        cross_ratio_tol: the tolerance each was tested against (2,).
        score: sum of squared normalised residuals (cross ratios and line fits); lower is better.
    """

    pad: PadModel
    finder_idx: np.ndarray
    px_by_marker: np.ndarray
    points_px: np.ndarray
    others: np.ndarray
    sigma_px: float
    cross_ratios: np.ndarray
    cross_ratio_tol: np.ndarray
    score: float

    def __repr__(self) -> str:
        return (f"Detected(pad={self.pad.name!r}, D={self.center_px.round(2).tolist()}, "
                f"cross_ratios={self.cross_ratios.round(4).tolist()}, others={len(self.others)})")

    def px(self, name: str) -> np.ndarray:
        """Pixel (2,) of the finder marker called ``name``."""
        return self.px_by_marker[self.pad.index(name)]

    @property
    def finder_px(self) -> dict[str, np.ndarray]:
        """Finder marker name → pixel (2,)."""
        return {self.pad.names[i]: self.px_by_marker[i] for i in self.pad.finders}

    @property
    def center_px(self) -> np.ndarray:
        """Pixel of the shared marker D (2,)."""
        return self.px_by_marker[self.pad.center]


@dataclass(frozen=True)
class Invalid:
    """No pad detected ("invalid detection").

    Attributes:
        reason: human-readable cause.
        code: machine-readable cause: ``too_few_points``, ``no_collinear_sets``, ``not_two_sets`` (strict mode),
            ``no_shared_marker``, ``order``, ``rotation``, ``cross_ratio``, ``ambiguous``.
    """

    reason: str
    code: str


@lru_cache(maxsize=128)
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    i, j = np.triu_indices(n, 1)
    return i, j


def _line_fit(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched total-least-squares line fit of point sets (S, k, 2).

    Returns (positions along the line (S, k) px, perpendicular residuals (S, k) px). The direction is the principal
    eigenvector of each 2×2 scatter matrix, in closed form.
    """
    px, py = p[..., 0], p[..., 1]
    qx = px - px.mean(axis=1, keepdims=True)
    qy = py - py.mean(axis=1, keepdims=True)
    sxx, syy, sxy = (qx * qx).sum(axis=1), (qy * qy).sum(axis=1), (qx * qy).sum(axis=1)
    ang = 0.5 * np.arctan2(2 * sxy, sxx - syy)
    ux, uy = np.cos(ang)[:, None], np.sin(ang)[:, None]
    pos = px * ux + py * uy
    res = qy * ux - qx * uy
    return pos, res


def _cross_ratio_1d(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cross ratios of ordered positions s (S, 4) on lines and ‖∇ ln CR‖ (S,) (1/px), for σ propagation."""
    s1, s2, s3, s4 = s.T
    cr = (s3 - s1) * (s4 - s2) / ((s3 - s2) * (s4 - s1))
    g = np.stack([
        -1 / (s3 - s1) + 1 / (s4 - s1),
        -1 / (s4 - s2) + 1 / (s3 - s2),
        1 / (s3 - s1) - 1 / (s3 - s2),
        1 / (s4 - s2) - 1 / (s4 - s1),
    ])
    return cr, np.sqrt((g * g).sum(axis=0))


def collinear_sets(pts: np.ndarray, sigma_px: float, k_sigma: float = K_SIGMA,
                   max_line_points: int = 8) -> tuple[np.ndarray, int]:
    """All sets of four collinear points (paper §4.1 step 2), vectorised over point pairs.

    Args:
        pts: points (N, 2) px, any N.
        sigma_px: pixel noise σ (px).
        k_sigma: tolerance in σ.
        max_line_points: lines holding more points than this are skipped (a row of street lamps).
    Returns:
        (index array (S, 4), each row sorted ascending; the largest number of points found on one line).
    """
    n = len(pts)
    i_all, j_all = _pairs(n)
    x, y = pts[:, 0], pts[:, 1]
    lines, most = [], 0
    # The pass holds (pairs × N) arrays; chunks of pairs keep that near a million entries, whatever N (a night frame
    # with street lights can hold hundreds of blobs).
    step = max(1, (1 << 20) // max(n, 1))
    for c0 in range(0, len(i_all), step):
        i, j = i_all[c0:c0 + step], j_all[c0:c0 + step]
        ux, uy = x[j] - x[i], y[j] - y[i]  # (P,) line directions
        L2 = ux * ux + uy * uy
        ok = L2 > (2 * sigma_px) ** 2  # two points closer than the noise define no line
        i, ux, uy, L2 = i[ok], ux[ok, None], uy[ok, None], L2[ok, None]
        dx, dy = x[None, :] - x[i][:, None], y[None, :] - y[i][:, None]  # (P, N)
        t = (dx * ux + dy * uy) / L2
        cr = ux * dy - uy * dx
        # Every collinear set is found from its two end points, so only points between them count (t ∈ [0, 1],
        # with a noise margin). Extrapolating beyond the pair would widen the gate without need and gather random
        # points. Squared distance of every point to the line against k²σ²(1 + (1 − t)² + t²), without a
        # division.
        margin = k_sigma * sigma_px / np.sqrt(L2)
        on = ((cr * cr <= (k_sigma * sigma_px) ** 2 * (1.0 + (1.0 - t) ** 2 + t * t) * L2)
              & (t >= -margin) & (t <= 1.0 + margin))
        cnt = on.sum(axis=1)
        most = max(most, int(cnt.max(initial=0)))
        lines.append(on[cnt >= 4])
    members_of = {row.tobytes(): np.flatnonzero(row) for row in np.concatenate(lines)}  # per distinct line
    quads = set()
    for members in members_of.values():
        if len(members) <= max_line_points:
            quads.update(itertools.combinations(members.tolist(), 4))
    if not quads:
        return np.zeros((0, 4), int), most
    q = np.array(sorted(quads), int)
    _, res = _line_fit(pts[q])
    # TLS residuals of 4 points have σ ≤ σ_px (leverage only shrinks them).
    good = np.max(np.abs(res), axis=1) <= k_sigma * sigma_px
    return q[good], most


def homography_dlt(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Homography (3×3, H[2,2] = 1) mapping src (k, 2) to dst (k, 2), k ≥ 4, by the normalised DLT."""

    def norm(p):
        c = p.mean(axis=0)
        s = math.sqrt(2.0) / max(float(np.mean(np.linalg.norm(p - c, axis=1))), 1e-12)
        return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1.0]])

    Ts, Td = norm(src), norm(dst)
    a = (src - src.mean(axis=0)) * Ts[0, 0]
    b = (dst - dst.mean(axis=0)) * Td[0, 0]
    k = len(a)
    A = np.zeros((2 * k, 9))
    # Each correspondence b ≃ H a gives two rows of A h = 0.
    A[0::2, 0:2], A[0::2, 2] = a, 1.0
    A[0::2, 6:8], A[0::2, 8] = -b[:, :1] * a, -b[:, 0]
    A[1::2, 3:5], A[1::2, 5] = a, 1.0
    A[1::2, 6:8], A[1::2, 8] = -b[:, 1:] * a, -b[:, 1]
    H = np.linalg.svd(A)[2][-1].reshape(3, 3)
    H = np.linalg.inv(Td) @ H @ Ts
    return H / H[2, 2]


def _active_support(c: Detected, pad: PadModel, k_sigma: float) -> int:
    """Active markers whose position, mapped by the candidate's finder homography, falls on an unused point."""
    if not len(c.others) or not pad.active:
        return 0
    f = list(pad.finders)
    H = homography_dlt(pad.pts_2d[f], c.px_by_marker[f])
    q = np.column_stack([pad.pts_2d[list(pad.active)], np.ones(len(pad.active))]) @ H.T
    pred = q[:, :2] / q[:, 2:]
    d = np.linalg.norm(c.points_px[c.others][None, :, :] - pred[:, None, :], axis=2)
    # The prediction from 7 noisy points is off by about σ; with the point's own σ the gate is kσ·√2.
    return int(np.sum(d.min(axis=1) <= k_sigma * c.sigma_px * math.sqrt(2.0)))


def detect_pads(points_px: np.ndarray, sigma_px: float, pad: PadModel, k_sigma: float = K_SIGMA,
                strict: bool = False) -> list[Detected] | Invalid:
    """Every pad candidate in the frame (paper §4.1 steps 2–5), best first, non-overlapping.

    Args:
        points_px: blob centres (N, 2), undistorted pixels (``CameraModel.undistort_px``).
        sigma_px: pixel noise σ (px) of the centres.
        pad: pad model whose finder layout is searched.
        k_sigma: tolerance in σ for collinearity and cross ratios.
        strict: the paper's rule — exactly two sets of exactly four collinear points, else invalid.
    Returns:
        A non-empty list of :class:`Detected`, or :class:`Invalid` with the furthest step that failed.
    """
    pts = np.asarray(points_px, float).reshape(-1, 2)
    n = len(pts)
    if n < 7:
        return Invalid(f"only {n} points; the finder layout needs 7", "too_few_points")
    sigma = max(float(sigma_px), 1e-3)
    sets, most = collinear_sets(pts, sigma, k_sigma)
    if len(sets) < 2:
        return Invalid(f"found {len(sets)} set(s) of four collinear points, need two", "no_collinear_sets")
    if strict and (len(sets) != 2 or most > 4):
        return Invalid(f"found {len(sets)} sets of four collinear points (largest line: {most} points), need exactly "
                       "two sets of exactly four", "not_two_sets")
    cr_ref = pad.cross_ratios
    # Per set, once: order along its line, cross ratio (symmetric under reversal) and its σ by propagation.
    pos, res = _line_fit(pts[sets])
    order = np.argsort(pos, axis=1)
    seq = np.take_along_axis(sets, order, axis=1)  # (S, 4) indices in line order
    spos = np.take_along_axis(pos, order, axis=1)
    cr, g = _cross_ratio_1d(spos)
    sig_cr = cr * sigma * g  # σ_CR = CR · σ · ‖∇ ln CR‖
    tol_cr = k_sigma * sig_cr
    fit_chi2 = (res * res).sum(axis=1) / sigma**2
    # Prune before pairing: a set whose cross ratio matches neither finder set cannot be one (paper step 5).
    cr_ok = np.abs(cr[:, None] - cr_ref[None, :]) <= tol_cr[:, None]  # (S, 2)
    cands: list[Detected] = []
    stage = "no_shared_marker"
    reasons = {"no_shared_marker": "no two collinear sets share exactly one point",
               "order": "the shared point is not inside both collinear sets",
               "rotation": "the rotation D→A→E is undecidable (sets nearly parallel)",
               "cross_ratio": "cross-ratio self-check failed"}
    rank = ["no_shared_marker", "order", "rotation", "cross_ratio"]
    worst_cr = ""
    # Pairs of sets sharing exactly one point (two distinct lines meet once), among the sets that can be a finder
    # set: in the default mode a set whose cross ratio matches neither finder set is pruned first (paper step 5).
    keep = np.arange(len(sets)) if strict else np.flatnonzero(cr_ok.any(axis=1))
    member = np.zeros((len(keep), n), np.int32)  # set × point incidence
    member[np.arange(len(keep))[:, None], sets[keep]] = 1
    ia, ib = np.nonzero(np.triu(member @ member.T == 1, 1))
    shared_pt = np.argmax(member[ia] & member[ib], axis=1)
    for a, b, d in zip(keep[ia].tolist(), keep[ib].tolist(), shared_pt.tolist()):
        sa, sb = seq[a].tolist(), seq[b].tolist()
        ka, kb = sa.index(d), sb.index(d)
        if ka in (0, 3) or kb in (0, 3):
            stage = max(stage, "order", key=rank.index)
            continue
        oa = sa if ka == 1 else sa[::-1]  # (lone, D, near, far)
        ob = sb if kb == 1 else sb[::-1]
        va, vb = pts[oa[0]] - pts[d], pts[ob[0]] - pts[d]
        c = float(cross2(va, vb))
        # σ of the cross product from the noise on A, D, E (first order): σ·sqrt(|va|² + |vb|² + |va − vb|²),
        # bounded by σ·√2·(|va| + |vb|).
        if abs(c) <= k_sigma * sigma * math.sqrt(2.0) * (math.hypot(*va) + math.hypot(*vb)):
            stage = max(stage, "rotation", key=rank.index)
            continue
        # D→A turns clockwise (positive cross product on screen) into D→E.
        (s1, k1), (s2, k2) = ((oa, a), (ob, b)) if c > 0 else ((ob, b), (oa, a))
        crs = np.array([cr[k1], cr[k2]])
        tols = np.array([tol_cr[k1], tol_cr[k2]])
        if not (cr_ok[k1, 0] and cr_ok[k2, 1]):
            stage = max(stage, "cross_ratio", key=rank.index)
            worst_cr = (f" (measured {crs.round(4).tolist()}, expected {cr_ref.round(4).tolist()} "
                        f"± {tols.round(4).tolist()})")
            continue
        score = float(((crs - cr_ref) / (tols / k_sigma)) @ ((crs - cr_ref) / (tols / k_sigma))
                      + fit_chi2[k1] + fit_chi2[k2])
        finder_idx = np.full(pad.n_markers, -1)
        finder_idx[list(pad.finder_sets[0])] = s1
        finder_idx[list(pad.finder_sets[1])] = s2
        px = np.full((pad.n_markers, 2), np.nan)
        used = finder_idx >= 0
        px[used] = pts[finder_idx[used]]
        free = np.ones(n, bool)
        free[finder_idx[used]] = False
        others = np.flatnonzero(free)
        cands.append(Detected(pad, finder_idx, px, pts, others, sigma, crs, tols, score))
    if not cands and stage == "no_shared_marker" and len(keep) < len(sets):
        # Sets were pruned by their cross ratio before pairing: that is the furthest check some of them reached.
        stage = "cross_ratio"
        worst_cr = f" (set cross ratios {np.round(cr[:6], 4).tolist()}, expected {cr_ref.round(4).tolist()})"
    if not cands:
        return Invalid(reasons[stage] + (worst_cr if stage == "cross_ratio" else ""), stage)
    if len(cands) == 1:
        return cands
    # Several candidates. Two lines of four points through one point with the right cross ratios are always the
    # image of the finder layout under *some* homography, so a spurious blob that completes a collinear triple
    # (X, D, Y, or a 5th point on a diagonal) can mimic a finder set. Candidates sharing points are told apart by
    # their support: how many active markers their homography predicts onto an unused point. Equal support
    # between overlapping candidates is ambiguous and drops both (a wrong naming is worse than a lost frame).
    sup = [_active_support(c, pad, k_sigma) for c in cands]
    order = sorted(range(len(cands)), key=lambda k: (-sup[k], cands[k].score))
    members = [set(c.finder_idx[c.finder_idx >= 0].tolist()) for c in cands]
    out = []
    for pos, k in enumerate(order):
        rivals = [r for r in order[:pos] if members[r] & members[k]]
        if rivals:
            continue  # a better candidate already claimed some of these points
        later = [r for r in order[pos + 1:] if members[r] & members[k]]
        if any(sup[r] == sup[k] for r in later):
            continue
        out.append(cands[k])
    if not out:
        return Invalid(f"{len(cands)} overlapping pad candidates with equal support", "ambiguous")
    if strict and len(out) != 1:
        return Invalid(f"{len(out)} pad candidates", "ambiguous")
    return out


def detect_pad(points_px: np.ndarray, sigma_px: float, pad: PadModel, k_sigma: float = K_SIGMA,
               strict: bool = False, near_px: np.ndarray | None = None) -> Detected | Invalid:
    """Detect one pad (paper §4.1): :class:`Detected` with every finder marker's pixel, or :class:`Invalid`.

    Args:
        points_px: blob centres (N, 2), undistorted pixels.
        sigma_px: pixel noise σ (px).
        pad: pad model.
        k_sigma: tolerance in σ.
        strict: the paper's rule (exactly two sets of exactly four collinear points).
        near_px: when several pads with this finder layout are in view, pick the one whose D is nearest this
            pixel (e.g. last frame's D); without it, several candidates give ``Invalid(code="ambiguous")``.
    """
    res = detect_pads(points_px, sigma_px, pad, k_sigma, strict)
    if isinstance(res, Invalid):
        return res
    if len(res) == 1:
        return res[0]
    if near_px is not None:
        return min(res, key=lambda c: float(np.hypot(*(c.center_px - near_px))))
    return Invalid(f"{len(res)} pads with this finder layout in view; pass near_px to choose", "ambiguous")
