"""Landing pad detection with the finder markers (LED paper §4.1, the five steps), and with some of them missing.

1. *Detect markers* — done before this module (``vision.blobs`` on raster frames, or the geometric camera).
2. *Find two sets of four collinear points.* Instead of the paper's brute-force traversal of all C(N, 4) sets
   (27 405 for 30 blobs), every pair of points is taken as the two ends of a set and one vectorised pass measures
   the distance to that segment's line of every point between them (N(N−1)/2 × N distances). A segment holding
   ≥ 4 points within the noise tolerance yields its 4-point subsets as candidates; each is confirmed by a
   total-least-squares line fit.
3. *Identify the sets by the rotation direction:* the vector D→A turns clockwise into D→E when the camera is above
   the pad. In pixel coordinates (y down) a clockwise turn on screen has a positive cross product (docs/pad_format.md).
4. *Identify each finder marker* by its order along its line: projective maps keep the order of points on a line
   (up to reversal) for points in front of the camera, and the shared marker D's place in the order fixes the
   reversal.
5. *Self-check with the cross ratio* of each set against the pad's derived value.

Tolerances come from the pixel noise σ: a point at parameter t along the line through points i (t = 0) and
j (t = 1) is off that line by a Gaussian of σ·sqrt(1 + (1 − t)² + t²) (its own noise plus the endpoints'), so a
point counts as collinear within ``k_sigma`` of those σ. The cross-ratio tolerance is ``k_sigma`` times its σ by
first-order propagation of σ through the cross ratio of the four positions along the line.

Robustness beyond the paper (``strict=False``, the default):

- More than two collinear 4-sets (spurious blobs, two pads in view) do not fail the frame; every pair of 4-sets
  sharing one point is tried and only pairs passing steps 3–5 survive.
- *A missed finder marker* (a blob detector misses markers every few frames; the frame edge cuts the pad): one
  complete set that passes its cross ratio, plus two more points on a line through its D, name six finders,
  checked by the homography fitted to them (its residual χ² at the false-rejection rate of the ``k_sigma`` gates,
  and the rotation of step 3). Those 4 degrees of freedom are the invariants that built the hypothesis, and the
  layout has exact look-alikes with a finder missing, so such a candidate also needs
  :data:`MIN_PARTIAL_SUPPORT` active markers where its homography puts them.
- *A tracked pad* (:func:`detect_near`): a track's homography predicts every marker; the blobs nearest the
  predictions name up to :data:`MAX_MISSING_FINDERS` fewer finders, and the refitted homography is checked the same
  way.

``strict=True`` applies the paper's rule: exactly two sets of exactly four collinear points, all seven finders.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.stats import chi2

from landsim.pads.pad import PadModel, cross2

#: Collinearity and cross-ratio tolerance in noise σ: a 4σ Gaussian gate rejects a true marker with probability
#: 6e-5 per test.
K_SIGMA = 4.0

#: Finder markers a detection may lack. Five of seven still over-determine the homography (2 degrees of freedom
#: left for its self-check) and are what a 20 % dropout leaves in 85 % of the frames.
MAX_MISSING_FINDERS = 2
#: Active markers a candidate from scratch with a finder missing must have where its homography predicts them. The
#: look-alikes of the default layout (see `_partial_candidates`) put at most one active marker on a blob (the pad
#: turned by 45° puts Y or X onto Z); two rule them out, whatever else is seen (tests/test_detection.py tries every
#: subset of the markers in three views).
MIN_PARTIAL_SUPPORT = 2
#: Most points a frame may hold for the search of candidates missing a finder. Each hypothesis predicts three
#: active markers, and a chance blob falls in one's kσ·√2 gate (25 px² at σ = 0.5 px) with probability
#: N · 25 / 786 432: at 40 points two of three are hit about once in 2·10⁵ hypotheses, at 150 points once in 10⁴,
#: and such a frame makes tens of thousands of hypotheses. A crowded frame waits for the complete pattern (the
#: paper's rule); a tracked pad is kept by its prediction (`detect_near`).
MAX_PARTIAL_POINTS = 40


@dataclass(frozen=True, eq=False)
class Detected:
    """A detected pad candidate: its finder markers found and named, and the homography that maps the pad onto them.

    Attributes:
        pad: the pad model whose finder layout was matched.
        finder_idx: for each marker of the pad, the index into ``points_px`` (−1 for active markers and for finder
            markers not found), shape (N_m,).
        px_by_marker: pixel per marker (N_m, 2); NaN for active markers and finder markers not found.
        points_px: all points given to the detector (P, 2).
        others: indices into ``points_px`` of the points not used as finder markers (active-marker candidates).
        sigma_px: pixel noise σ used for the tolerances (px).
        cross_ratios: measured cross ratios of the two finder sets (2,); NaN for a set missing a marker.
        cross_ratio_tol: the tolerance each was tested against (2,); NaN where not tested.
        score: sum of squared normalised residuals (cross ratios and line fits, or the homography fit); lower is
            better.
        H: homography (3×3) from pad-plane coordinates (north, east) in m to pixels, fitted to the found finders.
        pred_px: every marker's pixel as ``H`` predicts it (N_m, 2): where a missing finder or an active marker
            should be.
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
    H: np.ndarray
    pred_px: np.ndarray

    def __repr__(self) -> str:
        return (f"Detected(pad={self.pad.name!r}, D={self.center_px.round(2).tolist()}, "
                f"missing={self.missing}, others={len(self.others)})")

    def px(self, name: str) -> np.ndarray:
        """Pixel (2,) of the finder marker called ``name``; NaN when it was not found."""
        return self.px_by_marker[self.pad.index(name)]

    @property
    def found(self) -> np.ndarray:
        """Per marker, whether it is a finder marker found in this frame, shape (N_m,) bool."""
        return self.finder_idx >= 0

    @property
    def missing(self) -> tuple[str, ...]:
        """Names of the finder markers not found."""
        return tuple(self.pad.names[i] for i in self.pad.finders if self.finder_idx[i] < 0)

    @property
    def finder_px(self) -> dict[str, np.ndarray]:
        """Finder marker name → pixel (2,), the found ones."""
        return {self.pad.names[i]: self.px_by_marker[i] for i in self.pad.finders if self.finder_idx[i] >= 0}

    @property
    def marker_px(self) -> np.ndarray:
        """Pixel per marker (N_m, 2): the found finder's blob, else the homography's prediction."""
        return np.where(self.found[:, None], self.px_by_marker, self.pred_px)

    @property
    def center_px(self) -> np.ndarray:
        """Pixel of the shared marker D (2,): found, or predicted when missing."""
        return self.marker_px[self.pad.center]


@dataclass(frozen=True)
class Invalid:
    """No pad detected ("invalid detection").

    Attributes:
        reason: human-readable cause.
        code: machine-readable cause: ``too_few_points``, ``no_collinear_sets``, ``not_two_sets`` (strict mode),
            ``no_shared_marker``, ``order``, ``rotation``, ``cross_ratio``, ``ambiguous``; from
            :func:`detect_near`: ``behind``, ``too_few_finders``, ``homography``.
    """

    reason: str
    code: str


@lru_cache(maxsize=128)
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Every pair i < j of n items, (i (n(n−1)/2,), j (n(n−1)/2,)) in row-major order; read-only (shared)."""
    i, j = np.triu_indices(n, 1)
    i.flags.writeable = False
    j.flags.writeable = False
    return i, j


#: The checks of `detect_pads` on pairs of collinear sets, in the order they are made, and what each failing means
#: (the furthest one reached is reported).
_STAGES = ("no_shared_marker", "order", "rotation", "cross_ratio")
_REASONS = {"no_shared_marker": "no two collinear sets share exactly one point",
            "order": "the shared point is not inside both collinear sets",
            "rotation": "the rotation D→A→E is undecidable (sets nearly parallel)",
            "cross_ratio": "cross-ratio self-check failed"}


def _line_fit(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched total-least-squares line fit of point sets (S, k, 2).

    Returns (positions along the line (S, k) px, perpendicular residuals (S, k) px). The direction is the principal
    eigenvector of each 2×2 scatter matrix, in closed form.
    """
    px, py = p[..., 0], p[..., 1]
    k = p.shape[1]
    qx = px - px.sum(axis=1, keepdims=True) / k  # the mean (what .mean computes, without its Python wrapper)
    qy = py - py.sum(axis=1, keepdims=True) / k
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
    sets, most, _, _ = _collinear_sets_fitted(pts, sigma_px, k_sigma, max_line_points)
    return sets, most


def _collinear_sets_fitted(pts: np.ndarray, sigma_px: float, k_sigma: float,
                           max_line_points: int = 8) -> tuple[np.ndarray, int, np.ndarray, np.ndarray]:
    """`collinear_sets` with the total-least-squares line fit that confirmed each set: (sets (S, 4), largest line,
    positions along each set's line (S, 4) px, perpendicular residuals (S, 4) px), the fit `_line_fit` gives of
    ``pts[sets]``. Detection orders each set along its line and scores it with that fit; keeping it saves fitting
    the same sets twice."""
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
        return np.zeros((0, 4), int), most, np.zeros((0, 4)), np.zeros((0, 4))
    q = np.array(sorted(quads), int)
    pos, res = _line_fit(pts[q])  # row by row: the fit of a set does not depend on the other rows
    # TLS residuals of 4 points have σ ≤ σ_px (leverage only shrinks them).
    good = np.abs(res).max(axis=1) <= k_sigma * sigma_px
    return q[good], most, pos[good], res[good]


def homography_dlt(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Homography (3×3, H[2,2] = 1) mapping src (k, 2) to dst (k, 2), k ≥ 4, by the normalised DLT.

    Leading dimensions batch independent fits: src, dst (..., k, 2) give (..., 3, 3).
    """

    def norm(p):
        """Points centred on their mean c and scaled by s to a mean distance of √2 from it: (points, c, s)."""
        k = p.shape[-2]
        c = p.sum(axis=-2, keepdims=True) / k  # sums, not .mean and linalg.norm: this runs on every detection
        q = p - c
        s = math.sqrt(2.0) / np.maximum(np.sqrt((q * q).sum(axis=-1)).sum(axis=-1, keepdims=True) / k, 1e-12)
        return q * s[..., None], c[..., 0, :], s

    a, ca, sa = norm(np.asarray(src, float))
    b, cb, sb = norm(np.asarray(dst, float))
    k = a.shape[-2]
    A = np.zeros(a.shape[:-2] + (2 * k, 9))
    # Each correspondence b ≃ H a gives two rows of A h = 0.
    A[..., 0::2, 0:2], A[..., 0::2, 2] = a, 1.0
    A[..., 0::2, 6:8], A[..., 0::2, 8] = -b[..., :1] * a, -b[..., 0]
    A[..., 1::2, 3:5], A[..., 1::2, 5] = a, 1.0
    A[..., 1::2, 6:8], A[..., 1::2, 8] = -b[..., 1:] * a, -b[..., 1]
    # The right singular vector of the smallest singular value; the thin SVD (U of 9 columns, not 2k) gives the
    # same Vᵀ without the left vectors that are never used.
    h = np.linalg.svd(A, full_matrices=False)[2][..., -1, :].reshape(a.shape[:-2] + (3, 3))
    # Undo the normalisations, H = Tb⁻¹ h Ta with Ta = [[s, 0, −s cx], [0, s, −s cy], [0, 0, 1]] (same for Tb).
    h[..., :, 2] -= (h[..., :, :2] @ ca[..., :, None])[..., 0] * sa
    h[..., :, :2] *= sa[..., None]
    h[..., :2, :] = h[..., :2, :] / sb[..., None] + cb[..., :, None] * h[..., 2:3, :]
    return h / h[..., 2:3, 2:3]


def apply_homography(H: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Map pad-plane points p (k, 2) by H (3×3, or (h, 3, 3) for a batch): pixels (k, 2) (or (h, k, 2)) and the
    homogeneous scale w (k,) (or (h, k)). With H normalised to H[2, 2] = 1 (w = 1 at the pad origin, which is in
    front of the camera), w > 0 marks a point in front too."""
    q = np.column_stack([p, np.ones(len(p))]) @ np.swapaxes(H, -1, -2)
    with np.errstate(divide="ignore", invalid="ignore"):  # w = 0 (a point on the horizon) is flagged by w itself
        return q[..., :2] / q[..., 2:], q[..., 2]


@lru_cache(maxsize=64)
def _chi2_gate(dof: int, k_sigma: float) -> float:
    """χ² quantile with the false-rejection probability of a two-sided ``k_sigma`` Gaussian gate (6e-5 at 4σ)."""
    return float(chi2.isf(math.erfc(k_sigma / math.sqrt(2.0)), dof))


def _clockwise(pad: PadModel, px: np.ndarray, sigma: float, k_sigma: float) -> np.ndarray:
    """Paper step 3 on named pixels px (..., N_m, 2): D→A turns clockwise into D→E by more than the noise.

    σ of the cross product from the noise on A, D, E (first order): σ·sqrt(|va|² + |vb|² + |va − vb|²), bounded
    by σ·√2·(|va| + |vb|).
    """
    va = px[..., pad.finder_sets[0][0], :] - px[..., pad.center, :]
    vb = px[..., pad.finder_sets[1][0], :] - px[..., pad.center, :]
    gate = k_sigma * sigma * math.sqrt(2.0) * (np.linalg.norm(va, axis=-1) + np.linalg.norm(vb, axis=-1))
    return cross2(va, vb) > gate


def _detected(pts: np.ndarray, sigma: float, pad: PadModel, finder_idx: np.ndarray, H: np.ndarray,
              pred: np.ndarray, crs: np.ndarray, tols: np.ndarray, score: float) -> Detected:
    used = finder_idx >= 0
    px = np.full((pad.n_markers, 2), np.nan)
    px[used] = pts[finder_idx[used]]
    free = np.ones(len(pts), bool)
    free[finder_idx[used]] = False
    return Detected(pad, finder_idx, px, pts, np.flatnonzero(free), sigma, crs, tols, score, H, pred)


def _fit(pts: np.ndarray, sigma: float, pad: PadModel, idx: np.ndarray,
         k_sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Homographies fitted to named markers and their checks: every marker in front of the camera, the residual χ²
    (2·n − 8 degrees of freedom for n named markers) within the gate, and the rotation of step 3 on the fitted
    positions.

    Args:
        idx: per hypothesis and marker, the index into ``pts`` (−1: not named), shape (h, N_m); every hypothesis
            names the same number of markers, enough to fix a homography.
    Returns:
        (H (h, 3, 3), predicted pixels of every marker (h, N_m, 2), χ² (h,), passed (h,) bool).
    """
    f = np.nonzero(idx >= 0)[1].reshape(len(idx), -1)  # (h, n) named markers
    rows = np.arange(len(idx))[:, None]
    dst = pts[idx[rows, f]]  # (h, n, 2)
    H = homography_dlt(pad.pts_2d[f], dst)
    pred, w = apply_homography(H, pad.pts_2d)  # (h, N_m, 2), (h, N_m)
    r = dst - pred[rows, f]
    score = (r * r).sum(axis=(1, 2)) / sigma**2
    ok = ((w > 0).all(axis=1) & (score <= _chi2_gate(2 * f.shape[1] - 8, k_sigma))
          & _clockwise(pad, pred, sigma, k_sigma))
    return H, pred, score, ok


def _fixes_homography(p: np.ndarray) -> bool:
    """Whether pad-plane points p (n, 2) fix a homography: no line holds all of them but one (a line's points fix 5
    of its 8 degrees of freedom, one point off it 2 more)."""
    p = np.ascontiguousarray(p, float)
    # A tracked pad asks this of the same few subsets of its layout frame after frame: the answer, a function of the
    # points alone, is kept per point set.
    return _fixes_homography_of(p.tobytes(), len(p))


@lru_cache(maxsize=1024)
def _fixes_homography_of(key: bytes, n: int) -> bool:
    """`_fixes_homography` of the points (n, 2) whose float64 bytes are ``key``."""
    p = np.frombuffer(key).reshape(n, 2)
    i, j = _pairs(len(p))
    u = p[j] - p[i]  # (pairs, 2): every line through two of the points
    off = np.abs(cross2(u[:, None, :], p[None, :, :] - p[i][:, None, :])) > 1e-6 * float(np.ptp(p)) * np.hypot(
        u[:, 0], u[:, 1])[:, None]
    return bool((off.sum(axis=1) > 1).all())


def _near_free_point(pts: np.ndarray, idx: np.ndarray, pred: np.ndarray, markers: list[int], sigma: float,
                     k_sigma: float) -> np.ndarray:
    """Per hypothesis (h,), per marker of ``markers``: whether a point not named by the hypothesis lies within kσ·√2
    of where its homography predicts that marker (h, len(markers)) bool. The prediction from the noisy finders is
    off by about σ; with the point's own σ the gate is kσ·√2.

    Args:
        idx: named points per hypothesis and marker (h, N_m), −1 where none.
        pred: predicted pixels (h, N_m, 2).
    """
    if not markers or not len(pts):
        return np.zeros((len(idx), len(markers)), bool)
    d = np.linalg.norm(pred[:, markers, None, :] - pts[None, None, :, :], axis=3)  # (h, markers, N)
    named = np.zeros((len(idx), len(pts)), bool)
    rows, cols = np.nonzero(idx >= 0)
    named[rows, idx[rows, cols]] = True
    d = np.where(named[:, None, :], np.inf, d)  # a named point is no free point
    return d.min(axis=2) <= k_sigma * sigma * math.sqrt(2.0)


def _active_support(c: Detected, pad: PadModel, k_sigma: float) -> int:
    """Active markers whose position, mapped by the candidate's finder homography, falls on an unused point."""
    near = _near_free_point(c.points_px, c.finder_idx[None], c.pred_px[None], list(pad.active), c.sigma_px, k_sigma)
    return int(near.sum())


def _partial_candidates(pts: np.ndarray, sigma: float, pad: PadModel, k_sigma: float, sets: np.ndarray,
                        seq: np.ndarray, cr_ok: np.ndarray) -> list[Detected]:
    """Candidates with one finder marker missing from one set: a complete set passing its cross ratio (as either
    of the pad's sets, either way round: which inner point is D) and two more points on a line through its D.
    Which markers of the other set they are follows from their sides of D (near and far marker on one side, the
    lone marker on the other) and, across D, from the rotation of step 3; on one side, either can be the near one.

    Six finders leave the homography 4 degrees of freedom of self-check, and all of them are spent on what made
    the hypothesis (the complete set's collinearity and cross ratio, the other line's collinearity), so the fit
    does not tell the layout from its projective look-alikes: a point past D on the incomplete line fits as its
    near or its far marker, a pad turned by 90° fits when B or F is missing, and the lit X and Y stand in for
    finders (X, D, Y for A, D, C under a shear of the pad, or for a diagonal of a pad turned by 45°). A candidate
    from scratch must therefore also be supported by :data:`MIN_PARTIAL_SUPPORT` active markers where its
    homography predicts them, and the overlap rule of `detect_pads` keeps the best supported."""
    n = len(pts)
    if n <= len(pad.finders) - 1:
        # Every hypothesis names all the points: no free point is left for the active markers' support.
        return []
    hyp: set[tuple[int, ...]] = set()
    tol = k_sigma * sigma * math.sqrt(2.0)
    for s, k in zip(*np.nonzero(cr_ok)):
        other = pad.finder_sets[1 - k]  # (lone, D, near, far) of the set missing a marker
        rest = np.ones(n, bool)
        rest[sets[s]] = False
        rest = np.flatnonzero(rest)
        rest_named = rest.tolist()
        for o in (seq[s], seq[s][::-1]):  # (lone, D, near, far) either way round
            o_named = o.tolist()
            d = o[1]
            v = pts[rest] - pts[d]
            L = np.hypot(v[:, 0], v[:, 1])
            qi, ri = _pairs(len(rest))
            # q, r on one line through D: their cross product within the noise (same bound as step 3's).
            col = np.abs(cross2(v[qi], v[ri])) <= tol * (L[qi] + L[ri])
            va = pts[o[0]] - pts[d]
            for q, r in zip(qi[col].tolist(), ri[col].tolist()):
                if v[q] @ v[r] > 0:  # one side of D: the near and far markers; the lone one is missing
                    near, far = (q, r) if L[q] < L[r] else (r, q)
                    options = [((other[2], near), (other[3], far))]
                else:
                    # Across D: the lone marker is the one that makes D→A turn clockwise into D→E.
                    turn = cross2(va, v[q]) if k == 0 else cross2(v[q], va)
                    lone, x = (q, r) if turn > 0 else (r, q)
                    options = [((other[0], lone), (other[j], x)) for j in (2, 3)]
                for named in options:
                    idx = [-1] * pad.n_markers
                    for m, j in zip(pad.finder_sets[k], o_named):
                        idx[m] = j
                    for m, j in named:
                        idx[m] = rest_named[j]
                    hyp.add(tuple(idx))
    if not hyp:
        return []
    idx = np.array(sorted(hyp), int)  # distinct hypotheses in lexicographic order (what np.unique(axis=0) gives)
    H, pred, score, ok = _fit(pts, sigma, pad, idx, k_sigma)
    support = _near_free_point(pts, idx, pred, list(pad.active), sigma, k_sigma).sum(axis=1)
    # A free point where a finder the hypothesis lacks should be makes the pattern complete: whether it is the pad
    # is then for the complete detection to decide.
    fills = _near_free_point(pts, idx, pred, list(pad.finders), sigma, k_sigma) & (idx[:, list(pad.finders)] < 0)
    keep = np.flatnonzero(ok & (support >= MIN_PARTIAL_SUPPORT) & ~fills.any(axis=1))
    nan2 = np.full(2, np.nan)
    return [_detected(pts, sigma, pad, idx[h], H[h], pred[h], nan2, nan2, float(score[h])) for h in keep]


def detect_pads(points_px: np.ndarray, sigma_px: float, pad: PadModel, k_sigma: float = K_SIGMA,
                strict: bool = False, taken: np.ndarray | None = None) -> list[Detected] | Invalid:
    """Every pad candidate in the frame (paper §4.1 steps 2–5), best first, non-overlapping.

    Args:
        points_px: blob centres (N, 2), undistorted pixels.
        sigma_px: pixel noise σ (px) of the centres.
        pad: pad model whose finder layout is searched.
        k_sigma: tolerance in σ for collinearity and cross ratios.
        strict: the paper's rule — exactly two sets of exactly four collinear points, else invalid.
        taken: points (N,) already claimed (e.g. by tracked pads): searched no further, and not taken as finder
            markers. Indices in the result still refer to ``points_px``.
    Returns:
        A non-empty list of :class:`Detected`, or :class:`Invalid` with the furthest step that failed.
    """
    pts = np.asarray(points_px, float).reshape(-1, 2)
    if taken is not None and np.any(taken):
        sub = np.flatnonzero(~np.asarray(taken, bool))
        res = detect_pads(pts[sub], sigma_px, pad, k_sigma, strict)
        if isinstance(res, Invalid):
            return res
        return [_detected(pts, c.sigma_px, pad, np.where(c.found, sub[c.finder_idx], -1), c.H, c.pred_px,
                          c.cross_ratios, c.cross_ratio_tol, c.score) for c in res]
    n = len(pts)
    n_min = len(pad.finders) - (0 if strict else 1)
    if n < n_min:
        return Invalid(f"only {n} points; the finder layout needs {n_min}", "too_few_points")
    sigma = max(float(sigma_px), 1e-3)
    sets, most, pos, res = _collinear_sets_fitted(pts, sigma, k_sigma)
    if len(sets) < (2 if strict else 1):
        return Invalid(f"found {len(sets)} set(s) of four collinear points, need {2 if strict else 1}",
                       "no_collinear_sets")
    if strict and (len(sets) != 2 or most > 4):
        return Invalid(f"found {len(sets)} sets of four collinear points (largest line: {most} points), need exactly "
                       "two sets of exactly four", "not_two_sets")
    cr_ref = pad.cross_ratios
    # Per set, once: order along its line (from the fit that confirmed it), cross ratio (symmetric under reversal)
    # and its σ by propagation.
    order = np.argsort(pos, axis=1)
    rows = np.arange(len(sets))[:, None]
    seq = sets[rows, order]  # (S, 4) indices in line order
    spos = pos[rows, order]
    cr, g = _cross_ratio_1d(spos)
    sig_cr = cr * sigma * g  # σ_CR = CR · σ · ‖∇ ln CR‖
    tol_cr = k_sigma * sig_cr
    fit_chi2 = (res * res).sum(axis=1) / sigma**2
    # Prune before pairing: a set whose cross ratio matches neither finder set cannot be one (paper step 5).
    cr_ok = np.abs(cr[:, None] - cr_ref[None, :]) <= tol_cr[:, None]  # (S, 2)
    cands: list[Detected] = []
    stage = "no_shared_marker"
    reasons, rank = _REASONS, _STAGES
    worst_cr = ""
    # Pairs of sets sharing exactly one point (two distinct lines meet once), among the sets that can be a finder
    # set: in the default mode a set whose cross ratio matches neither finder set is pruned first (paper step 5).
    keep = np.arange(len(sets)) if strict else np.flatnonzero(cr_ok.any(axis=1))
    member = np.zeros((len(keep), n), bool)  # set × point incidence
    member[np.arange(len(keep))[:, None], sets[keep]] = True
    ia, ib = _pairs(len(keep))  # every pair of sets a < b, in row-major order
    both = member[ia] & member[ib]  # (pairs, N) their common points
    one = both.sum(axis=1) == 1
    ia, ib, shared_pt = ia[one], ib[one], np.argmax(both[one], axis=1)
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
        # The bound of `_clockwise`, here on either sign: which set is A's is what step 3 decides.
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
        f = list(pad.finders)
        H = homography_dlt(pad.pts_2d[f], pts[finder_idx[f]])
        cands.append(_detected(pts, sigma, pad, finder_idx, H, apply_homography(H, pad.pts_2d)[0], crs, tols, score))
    support = [_active_support(c, pad, k_sigma) for c in cands]
    # Candidates missing a finder are looked for when no complete one is supported (a complete candidate without
    # support may be a spurious blob completing a set that lacks its finder), in frames that are not crowded.
    if not strict and not any(support) and n <= MAX_PARTIAL_POINTS:
        partial = _partial_candidates(pts, sigma, pad, k_sigma, sets, seq, cr_ok)
        cands += partial
        support += [_active_support(c, pad, k_sigma) for c in partial]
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
    # (X, D, Y, or a 5th point on a diagonal) can mimic a finder set; with a finder missing, the lit X, D, Y even
    # stand in exactly for A, D, C (a shear of the pad maps one onto the other), and a spurious blob in the right
    # place completes a wrong set when a finder is missing. Candidates sharing points are told apart by the points
    # they explain: their finders plus their support, the active markers their homography predicts onto an unused
    # point. A tie between overlapping candidates is ambiguous and drops both (a wrong naming is worse than a lost
    # frame).
    rank_key = [-int(c.found.sum()) - sup for c, sup in zip(cands, support)]
    order = sorted(range(len(cands)), key=lambda k: (rank_key[k], cands[k].score))
    members = [set(c.finder_idx[c.found].tolist()) for c in cands]
    out = []
    for pos, k in enumerate(order):
        rivals = [r for r in order[:pos] if members[r] & members[k]]
        if rivals:
            continue  # a better candidate already claimed some of these points
        later = [r for r in order[pos + 1:] if members[r] & members[k]]
        if any(rank_key[r] == rank_key[k] for r in later):
            continue
        out.append(cands[k])
    if not out:
        return Invalid(f"{len(cands)} overlapping pad candidates with equal support", "ambiguous")
    if strict and len(out) != 1:
        return Invalid(f"{len(out)} pad candidates", "ambiguous")
    return out


def detect_near(points_px: np.ndarray, sigma_px: float, pad: PadModel, H_pred: np.ndarray,
                taken: np.ndarray | None = None, k_sigma: float = K_SIGMA,
                max_missing: int = MAX_MISSING_FINDERS) -> Detected | Invalid:
    """Detect a tracked pad where its predicted homography puts it, with up to :data:`MAX_MISSING_FINDERS` finder
    markers missing.

    Every marker, active ones included, is predicted by ``H_pred``. The prediction misses what moved the pad in
    the image since it was made (the camera's translation, the attitude estimate's error), which shifts all
    markers about alike: the median offset of the mutually nearest blobs takes that out first. Then a blob is
    taken for a marker when each is the other's nearest and it lies within half the smallest predicted distance
    between two markers, so a neighbour is taken for a marker only if the shifted prediction is off by half their
    spacing (a lit active marker next to a missing finder stays the active marker). The homography refitted to
    the named markers (the lit active markers too) passes the checks of a detection from scratch (`_fit`): with
    five finders alone, 2 degrees of freedom of residual, on top of the gating.

    Args:
        points_px: blob centres (N, 2), undistorted pixels.
        sigma_px: pixel noise σ (px).
        pad: pad model.
        H_pred: predicted homography (3×3) from pad-plane coordinates (m) to pixels, e.g. the last detection's with
            the camera's rotation since then taken out.
        taken: points (N,) already claimed by other detections this frame; None: none.
        k_sigma: tolerance in σ.
        max_missing: finder markers that may be missing; beyond `MAX_MISSING_FINDERS` the fit must still name five
            markers (lit active ones count), so that its residual keeps two degrees of freedom to check.
    """
    pts = np.asarray(points_px, float).reshape(-1, 2)
    sigma = max(float(sigma_px), 1e-3)
    pred, w = apply_homography(H_pred, pad.pts_2d)
    if (w <= 0).any():
        return Invalid("the prediction puts part of the pad behind the camera", "behind")
    spacing = np.linalg.norm(pred[:, None, :] - pred[None, :, :], axis=2)
    gate = 0.5 * float(spacing[_pairs(len(pred))].min())
    free = np.ones(len(pts), bool) if taken is None else ~np.asarray(taken, bool)

    def associate(at: np.ndarray, within: float) -> np.ndarray:
        """Per marker predicted at ``at`` (N_m, 2), the mutually nearest free point within ``within`` px, else −1."""
        idx = np.full(pad.n_markers, -1)
        if not free.any():
            return idx
        d = np.linalg.norm(at[:, None, :] - pts[None, :, :], axis=2)  # (markers, points)
        d[:, ~free] = np.inf
        near_pt, near_mk = np.argmin(d, axis=1), np.argmin(d, axis=0)
        mutual = (d[np.arange(len(at)), near_pt] <= within) & (near_mk[near_pt] == np.arange(len(at)))
        idx[mutual] = near_pt[mutual]
        return idx

    idx = associate(pred, 2.0 * gate)
    if (idx >= 0).any():
        off = np.sort(pts[idx[idx >= 0]] - pred[idx >= 0], axis=0)
        m = len(off)
        # The median offset per axis (as np.median: the middle one, or the mean of the two middle ones).
        idx = associate(pred + 0.5 * (off[(m - 1) // 2] + off[m // 2]), gate)
    fin = list(pad.finders)
    n_found = int((idx[fin] >= 0).sum())
    if n_found < len(fin) - max_missing or int((idx >= 0).sum()) < 5:
        return Invalid(f"{n_found} finder markers near the prediction, need {len(fin) - max_missing}",
                       "too_few_finders")
    # The lit active markers found join the fit: with both missing finders from one set, the five left are a line
    # and one point, which do not fix a homography without them.
    if not _fixes_homography(pad.pts_2d[idx >= 0]):
        return Invalid("the markers found lie on one line but one", "homography")
    H, pred, score, ok = _fit(pts, sigma, pad, idx[None], k_sigma)
    if not ok[0]:
        return Invalid("the finder markers near the prediction fail the homography's self-check", "homography")
    finder = np.zeros(pad.n_markers, bool)
    finder[list(pad.finders)] = True
    nan2 = np.full(2, np.nan)
    return _detected(pts, sigma, pad, np.where(finder, idx, -1), H[0], pred[0], nan2, nan2, float(score[0]))


def detect_pad(points_px: np.ndarray, sigma_px: float, pad: PadModel, k_sigma: float = K_SIGMA,
               strict: bool = False, near_px: np.ndarray | None = None) -> Detected | Invalid:
    """Detect one pad (paper §4.1): :class:`Detected` with its finder markers' pixels, or :class:`Invalid`.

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
