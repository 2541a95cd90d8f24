"""The frames and constants every layer shares (docs/frames.md).

- World: NED, origin at home on the ground (the surveyed home point), z down.
- Body: FRD (x forward, y right, z down), origin at the vehicle's reference point.
- Pad: x along the pad's heading, y to its right, z down, origin at the pad centre on its surface.
- Camera: x right, y down, z along the optical axis (OpenCV).
"""
from __future__ import annotations

import numpy as np

#: Standard gravity (m/s²). JSBSim itself applies WGS84 gravity, so hover thrust is calibrated, not derived from this.
G0 = 9.80665

#: Camera mount of the LED paper (its §6.1.2): camera x right, y down, z along the optical axis.
#: With the body level the camera looks straight down and image-up points forward.
R_BC_DOWN = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
