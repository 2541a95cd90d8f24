"""Onboard health of the camera stream and of the target pad's markers: stale frames and dead LEDs.

Two checks a landing needs once faults are possible, from the vision stage's own output only:

- *A frozen camera.* A real sensor's noise makes two frames' blob positions differ; a frame whose pixels repeat the
  previous frame's exactly is a stale image from a stuck driver. `FrameMonitor.fresh` refuses it, so the filter never
  fuses one old pose many times as if the vehicle stood still over the pad.
- *Dead finder markers.* The detection keeps a pad with up to two finder markers missing (missed blobs, the frame
  edge). A finder that is missing in every one of `DEAD_AFTER_FRAMES` consecutive frames in which the pad's
  homography puts it inside the image is declared dead: at a 20 % blob dropout a live marker does that once in
  0.2²⁰ ≈ 10⁻¹⁴. With two finders dead the pad is no longer a safe target: a set of four collinear finders with a
  marker dead cannot be checked by its cross ratio, and one more missed blob loses the detection and the pose.
  `MarkerHealth.unsafe_reason` then says why, and guidance aborts (docs/faults.md).
"""
from __future__ import annotations

import numpy as np

from landsim.core.camera import CameraModel
from landsim.core.messages import SensorFrame
from landsim.pads.pad import PadModel
from landsim.vision.identification import markers_in_view
from landsim.vision.tracker import TrackerOutput

#: Consecutive in-view frames without its blob after which a finder marker is dead (2 s at 10 fps).
DEAD_AFTER_FRAMES = 20
#: Dead finder markers at which the pad is no longer a safe target.
UNSAFE_DEAD_FINDERS = 2


class FrameMonitor:
    """Refuses a frame whose pixels repeat the previous frame's exactly (a frozen camera)."""

    def __init__(self) -> None:
        self._last: np.ndarray | None = None
        self.stale = 0

    def fresh(self, frame: SensorFrame) -> bool:
        """Whether ``frame`` is a new image; counts the stale ones in ``stale``."""
        data = frame.points_px if frame.image is None else frame.image
        if data is None:
            return True
        same = self._last is not None and self._last.shape == data.shape and len(data) > 0 and np.array_equal(self._last, data)
        self._last = data
        if same:
            self.stale += 1
        return not same


class MarkerHealth:
    """Which finder markers of the target pad have stopped showing.

    Args:
        pad: the target pad's model.
        camera: the onboard camera model (frame bounds for "in view").
    """

    def __init__(self, pad: PadModel, camera: CameraModel) -> None:
        self.pad, self.camera = pad, camera
        self._finders = list(pad.finders)
        self._missed = np.zeros(len(self._finders), int)
        self.dead: tuple[str, ...] = ()

    def update(self, tr: TrackerOutput) -> None:
        """Take one frame's tracking: the detection of the identified target, else of the candidate not rejected as
        a decoy (the same finder layout)."""
        det = tr.target
        if det is None:
            det = next((s.det for s in tr.tracks if s.det is not None and not s.rejected), None)
        if det is None:
            return
        fin = self._finders
        in_view = markers_in_view(det, self.camera)[fin]
        found = det.found[fin]
        self._missed = np.where(found, 0, np.where(in_view, self._missed + 1, self._missed))
        self.dead = tuple(self.pad.names[fin[k]] for k in np.flatnonzero(self._missed >= DEAD_AFTER_FRAMES))

    @property
    def unsafe_reason(self) -> str | None:
        """Why the pad is no longer a safe target, or None."""
        if len(self.dead) < UNSAFE_DEAD_FINDERS:
            return None
        return (f"finder markers {', '.join(self.dead)} dead (no blob in {DEAD_AFTER_FRAMES} frames in view): the pad "
                "can no longer be verified by its cross ratios")
