"""Validity flags of the pad-relative navigation solution (LED paper Eq. 41, plus a covariance flag).

Two flags, both to be logged every guidance step:

- ``height_ok`` — the LED paper's Eq. (41): isValid(h_avl) = 1 if h_avl ≤ h_th else 0. The paper found the vision
  pose too coarse far from the pad (errors of metres at 30 m) and centimetre-level close to it. h_avl is the height
  above the pad taken from the navigation estimate (the paper allows a short-period average of the optical height
  when there is no radar altimeter; the filter's height is that average), never from simulator truth.
- ``covariance_ok`` — the filter's own position uncertainty, √λ_max(P_pos), is at most ``sigma_max_m``: the flag the
  paper's conclusion asks for (uncertainty quantification), which also drops during a vision dropout or before the
  hand-over, when the height flag alone would still hold.

``valid = height_ok and covariance_ok``; guidance descends only while it holds.
"""
from __future__ import annotations

from dataclasses import dataclass

from landsim.core.messages import NavEstimate
from landsim.guidance.config import GuidanceConfig


@dataclass(frozen=True, slots=True)
class ValidityFlags:
    """Result of :func:`validity`, with the values that decided it (for the log).

    Attributes:
        height_ok: Eq. (41), h_above_pad_m ≤ h_th_m.
        covariance_ok: sigma_pos_m ≤ sigma_max_m.
        valid: both flags hold.
        h_above_pad_m: estimated height above the pad (m).
        sigma_pos_m: estimated 1-σ position uncertainty along the worst direction (m).
    """

    height_ok: bool
    covariance_ok: bool
    valid: bool
    h_above_pad_m: float
    sigma_pos_m: float


def validity(est: NavEstimate, cfg: GuidanceConfig) -> ValidityFlags:
    """Both validity flags of one navigation estimate (pure: no state, estimate only), with the thresholds
    ``cfg.h_th_m`` and ``cfg.sigma_max_m``."""
    h = est.height_m
    sigma = est.sigma_pos_m
    height_ok = bool(h <= cfg.h_th_m)  # Eq. (41): isValid = 1 if h_avl ≤ h_th
    covariance_ok = bool(sigma <= cfg.sigma_max_m)  # NaN compares False, so a broken covariance is never valid
    return ValidityFlags(height_ok, covariance_ok, height_ok and covariance_ok, h, sigma)
