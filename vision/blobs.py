"""Blob detection on raster frames (LED paper §4.1 step 1) with OpenCV.

Threshold the frame, find the 8-connected components as external contours (``cv2.findContours``), and take
each component's intensity-weighted centroid over its pixels, weights ``w = I − background``. The centroid's
uncertainty follows from propagating the pixel noise through the weighted mean:

    x̄ = Σ wᵢ xᵢ / W,   var(x̄) = Σ (xᵢ − x̄)² var(wᵢ) / W²,   var(wᵢ) = σ_read² + wᵢ / g

with σ_read the read noise (estimated from the frame) and g the sensor gain (electrons per DN, shot noise).
The weights are not clipped at zero: in the window's rim, where the light has faded into the background, a clip
would rectify the noise (biasing the centroid towards the window's centre) and leave a third of the read-noise
variance this σ counts. Saturated pixels are kept with their clipped value, which for the symmetric spots rendered
here leaves the centroid unbiased; their value no longer fluctuates (the clip holds it), so they add no variance: a
saturated disc's centroid is as good as its unsaturated rim. Nothing is added to the propagated σ. Measured against
the renderer's truth this σ is consistent: the mean of the squared normalised errors per axis is 0.90–1.10 over
600 centroids at each of 3, 5, 8, 12, 20 and 30 m with motion blur (0.76–0.94 with the clip and the 0.003 px floor
that were used before); tests/test_blobs.py holds it to a two-sided χ² band.

A blob whose window reaches the image border has lost part of its light, and its centroid is pulled inward by up to
the spot's radius: it is flagged ``clipped`` (its σ says nothing about that bias), and the pose leaves it out.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

#: A blob is ``clipped`` when its thresholded component comes within this many pixels (beyond ``grow_px``) of the
#: image border: the spot's PSF tail below the threshold reaches about that far, and the border cuts it off.
CLIP_MARGIN_PX = 2


@dataclass(frozen=True, eq=False)
class Blobs:
    """Detected blobs.

    Attributes:
        centroids: intensity-weighted centroids (N, 2) in pixels (OpenCV convention: pixel centres at integers).
        sigma_px: 1-σ centroid uncertainty per axis (N,) (px).
        intensity: summed background-subtracted intensity (N,) (DN).
        area: component area (N,) (px).
        peak: maximum pixel value (N,) (DN); 255 means saturated.
        clipped: the blob's window reaches the image border (N,) bool: part of its light is lost and its centroid
            is biased inward.
        background_dn: background level used (DN).
        noise_dn: background noise σ used (DN).
    """

    centroids: np.ndarray
    sigma_px: np.ndarray
    intensity: np.ndarray
    area: np.ndarray
    peak: np.ndarray
    clipped: np.ndarray
    background_dn: float
    noise_dn: float

    def __len__(self) -> int:
        return len(self.centroids)


def estimate_background(image: np.ndarray, step: int = 16) -> tuple[float, float]:
    """Background level and noise σ (DN) from a sub-sampled median and MAD (robust to the few bright spots)."""
    sub = image[::step, ::step].astype(np.float32).ravel()
    med = float(np.median(sub))
    mad = float(np.median(np.abs(sub - med)))
    # MAD of a Gaussian is 0.6745 σ; integer DN values make the MAD 0 for a very quiet sensor, so floor σ at 0.5 DN.
    return med, max(mad / 0.6745, 0.5)


def detect_blobs(image: np.ndarray, threshold_dn: float | None = None, k_sigma: float = 6.0, min_area: int = 2,
                 max_area: int | None = None, gain_e_per_dn: float = 4.0,
                 background: tuple[float, float] | None = None, grow_px: int = 1) -> Blobs:
    """Find light blobs in a greyscale frame.

    Args:
        image: (H, W) uint8 or uint16 frame.
        threshold_dn: absolute threshold (DN); default ``background + k_sigma · noise``.
        k_sigma: threshold in background-noise σ when ``threshold_dn`` is None.
        min_area: smallest component kept (px); rejects single hot pixels.
        max_area: largest component kept (px), None = no limit.
        gain_e_per_dn: sensor gain (electrons per DN) for the shot-noise term of the uncertainty.
        background: (level, σ) in DN if known; else estimated from the frame.
        grow_px: the centroid window extends this many pixels beyond the thresholded component.
    Returns:
        :class:`Blobs`, sorted by decreasing intensity.
    """
    if image.ndim != 2:
        raise ValueError(f"detect_blobs needs a greyscale (H, W) image, got shape {image.shape}")
    bg, noise = background if background is not None else estimate_background(image)
    thr = bg + k_sigma * noise if threshold_dn is None else float(threshold_dn)
    _, mask = cv2.threshold(image, thr, 255, cv2.THRESH_BINARY)
    if mask.dtype != np.uint8:
        mask = mask.astype(np.uint8)
    # External contours are ~20× faster than full connected-component labelling on a sparse 1024×768 frame;
    # each contour is filled into a patch mask to recover its component's pixels.
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cents, sig, inten, area, peak, clip = [], [], [], [], [], []
    sat = np.iinfo(image.dtype).max if image.dtype.kind in "ui" else np.inf
    H, Wimg = image.shape
    kernel = np.ones((2 * grow_px + 1, 2 * grow_px + 1), np.uint8) if grow_px > 0 else None
    for cnt in contours:
        bx, by, bw, bh = cv2.boundingRect(cnt)
        # Grow the window by grow_px so the spot's faint rim below the threshold is weighted too: truncating it at
        # the threshold biases small spots towards the nearest pixel centre ("pixel locking").
        x0, y0 = max(bx - grow_px, 0), max(by - grow_px, 0)
        x1, y1 = min(bx + bw + grow_px, Wimg), min(by + bh + grow_px, H)
        w, h = x1 - x0, y1 - y0
        lab8 = np.zeros((h, w), np.uint8)
        cv2.drawContours(lab8, [cnt], -1, 1, thickness=cv2.FILLED, offset=(-x0, -y0))
        core = (lab8 > 0) & (mask[y0:y1, x0:x1] > 0)
        a = int(np.count_nonzero(core))
        if a < min_area or (max_area is not None and a > max_area):
            continue
        lab8 = cv2.dilate(core.view(np.uint8), kernel) if kernel is not None else core.view(np.uint8)
        patch = image[y0:y1, x0:x1]
        # w = I − background, negative where the noise is: clipped at 0, the rim's noise would be rectified, which
        # biases the centroid towards the window's centre and leaves a third of the read-noise variance the σ
        # below counts.
        wgt = patch.astype(np.float32) - np.float32(bg)
        wgt *= lab8
        # Raw moments in C: of the weights (centroid) and, over the unsaturated pixels only, of the weights
        # (shot-noise term) and of the window mask (read-noise term).
        mw = cv2.moments(wgt)
        W = mw["m00"]
        if W <= 0:
            continue
        mx, my = mw["m10"] / W, mw["m01"] / W  # x̄ = Σ wᵢ xᵢ / W, in patch coordinates
        pk = patch[core].max()
        live = lab8 * (patch < sat).view(np.uint8) if pk >= sat else lab8  # a saturated pixel is held by the clip
        mv = cv2.moments(np.maximum(wgt, 0.0) * live)  # the shot noise of the light, wᵢ/g (none below the background)
        ml = cv2.moments(live, binaryImage=True)
        # var(x̄) = Σ (xᵢ − x̄)² var(wᵢ) / W² with var(wᵢ) = σ_read² + wᵢ/g over the window's unsaturated pixels:
        # Σ (xᵢ − x̄)² wᵢ = m20 − 2x̄·m10 + x̄²·m00 of the weights, Σ (xᵢ − x̄)² the same of the mask.
        sx_l = ml["m20"] - 2 * mx * ml["m10"] + mx * mx * ml["m00"]
        sy_l = ml["m02"] - 2 * my * ml["m01"] + my * my * ml["m00"]
        sx_w = mv["m20"] - 2 * mx * mv["m10"] + mx * mx * mv["m00"]
        sy_w = mv["m02"] - 2 * my * mv["m01"] + my * my * mv["m00"]
        vx = (noise**2 * sx_l + sx_w / gain_e_per_dn) / W**2
        vy = (noise**2 * sy_l + sy_w / gain_e_per_dn) / W**2
        m = grow_px + CLIP_MARGIN_PX
        clip.append(bx < m or by < m or bx + bw > Wimg - m or by + bh > H - m)
        cents.append((x0 + mx, y0 + my))
        sig.append(float(np.sqrt(0.5 * (vx + vy))))
        inten.append(W)
        area.append(a)
        peak.append(float(pk))
    order = np.argsort(-np.asarray(inten)) if inten else np.zeros(0, int)
    c = np.asarray(cents, float).reshape(-1, 2)[order]
    return Blobs(c, np.asarray(sig, float)[order], np.asarray(inten, float)[order], np.asarray(area, int)[order],
                 np.asarray(peak, float)[order], np.asarray(clip, bool)[order], bg, noise)
