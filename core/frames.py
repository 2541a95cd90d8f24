"""The frames and constants every layer shares (docs/frames.md).

- World: NED, origin at home on the ground (the surveyed home point), z down.
- Body: FRD (x forward, y right, z down), origin at the vehicle's reference point.
- Pad: x along the pad's heading, y to its right, z down, origin at the pad centre on its surface.
- Camera: x right, y down, z along the optical axis (OpenCV).
"""
from __future__ import annotations

import math

import numpy as np

#: Standard gravity (m/s²): a unit and a default, not the gravity of any place (see `normal_gravity`).
G0 = 9.80665

# WGS84 normal gravity (NIMA TR8350.2 §4): equatorial gravity (m/s²), Somigliana's constant and the first
# eccentricity squared; and the free-air gradient near the ground (1/s²).
_GAMMA_E, _SOMIGLIANA_K, _E2 = 9.7803253359, 0.00193185265241, 0.00669437999013
_FREE_AIR = 3.086e-6


def normal_gravity(lat_deg: float, h_m: float = 0.0) -> float:
    """Magnitude of WGS84 normal gravity (m/s²) at geodetic latitude ``lat_deg`` (deg) and height ``h_m`` (m) above
    the ellipsoid: Somigliana's closed formula, gravitation plus the centrifugal pull of the Earth's rotation, along
    the ellipsoid's normal, with the free-air gradient for the height.

    It is what a body at rest in the local NED frame feels, and so what a navigation filter adds to the specific
    force. Standard gravity `G0` is that of about 45.5° only: at 47.4° it is 1.7 mm/s² short, which a filter
    integrates into 31 mm of height in 6 s of dead reckoning.
    """
    s2 = math.sin(math.radians(lat_deg)) ** 2
    return _GAMMA_E * (1.0 + _SOMIGLIANA_K * s2) / math.sqrt(1.0 - _E2 * s2) - _FREE_AIR * h_m


#: Camera mount of the LED paper (its §6.1.2): camera x right, y down, z along the optical axis.
#: With the body level the camera looks straight down and image-up points forward.
R_BC_DOWN = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
