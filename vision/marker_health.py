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
- *Dead active markers.* An active marker that shows no blob in any of `dead_active_frames` consecutive frames in
  view (twice the longest code period, at least `DEAD_AFTER_FRAMES`: every code is lit in a good part of that) is
  dead, and its code can never be decoded. The pad may then be identified from the remaining codes only when they are
  unique among the pads the vehicle knows (no known pad with the same finder layout shows codes within the decoder's
  tolerance, one frame of period and of on-time, at every remaining marker): `excused` names the markers the tracker
  may then leave out. Otherwise `unsafe_reason` says why the pad cannot be identified, and guidance aborts.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from landsim.core.camera import CameraModel
from landsim.core.messages import SensorFrame
from landsim.pads.pad import PadModel
from landsim.vision.identification import INVISIBLE, VISIBLE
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


def _same_layout(a: PadModel, b: PadModel) -> bool:
    """Whether two pads have the same markers at the same places with the same roles (a decoy's look-alike)."""
    return a.names == b.names and a.roles == b.roles and np.allclose(a.pts_l, b.pts_l)


class MarkerHealth:
    """Which markers of the target pad have stopped showing, and what that leaves of its identification.

    Args:
        pad: the target pad's model.
        camera: the onboard camera model (frame bounds for "in view", the frame rate of the codes).
        known_pads: the other pad models the vehicle knows (its pad database without the target), against which the
            codes a dead active marker leaves must be unique.
    """

    def __init__(self, pad: PadModel, camera: CameraModel, known_pads: Sequence[PadModel] = ()) -> None:
        self.pad, self.camera = pad, camera
        self.known = [k for k in known_pads if _same_layout(k, pad)]
        self._finders = list(pad.finders)
        self._missed = np.zeros(len(self._finders), int)
        self._unseen = np.zeros(len(pad.active), int)
        fs = camera.rate_hz
        #: Frames of an active marker in view without its blob after which it is dead.
        self.dead_active_frames = max(DEAD_AFTER_FRAMES, 2 * math.ceil(max(fs / pad.blink[i].frequency_hz for i in pad.active)))
        self.dead: tuple[str, ...] = ()
        self.dead_active: tuple[int, ...] = ()  # indices into pad.active
        #: Active markers (indices into pad.active) the identification may leave out: dead, with the remaining codes
        #: unique among the known pads.
        self.excused: frozenset[int] = frozenset()
        self._not_unique: str | None = None

    def update(self, tr: TrackerOutput) -> None:
        """Take one frame's tracking: the identified target's track, else the candidate seen most often (a track
        rejected for a dead marker's code included: the finders and the other codes are still its)."""
        seen = [s for s in tr.tracks if s.det is not None]
        state = next((s for s in seen if s.identified and not s.rejected), None)
        if state is None and seen:
            state = max(seen, key=lambda s: s.frames_seen)
        if state is None:
            return
        det = state.det
        fin = self._finders
        in_view = state.status.in_view[fin]  # the identifier's prediction of this frame (`markers_in_view`)
        found = det.found[fin]
        self._missed = np.where(found, 0, np.where(in_view, self._missed + 1, self._missed))
        self.dead = tuple(self.pad.names[fin[k]] for k in np.flatnonzero(self._missed >= DEAD_AFTER_FRAMES))
        st = state.status.observation.status
        self._unseen = np.where(st == VISIBLE, 0, np.where(st == INVISIBLE, self._unseen + 1, self._unseen))
        dead_active = tuple(int(a) for a in np.flatnonzero(self._unseen >= self.dead_active_frames))
        if dead_active != self.dead_active:
            self.dead_active = dead_active
            self._decide(dead_active)

    def _decide(self, dead: tuple[int, ...]) -> None:
        """Whether the codes the dead active markers leave identify the pad among the known ones."""
        pad, fs = self.pad, self.camera.rate_hz
        names = ", ".join(pad.names[pad.active[a]] for a in dead)
        rest = [a for a in range(len(pad.active)) if a not in dead]
        if not rest:
            self.excused, self._not_unique = frozenset(), f"every active marker dead ({names}): the pad cannot be identified"
            return

        def frames(m: PadModel, a: int) -> tuple[float, float]:
            code = m.blink[m.active[a]]
            return fs / code.frequency_hz, code.duty * fs / code.frequency_hz

        for other in self.known:
            alike = all(abs(frames(other, a)[0] - frames(pad, a)[0]) <= 1.0 + 1e-9
                        and abs(frames(other, a)[1] - frames(pad, a)[1]) <= 1.0 + 1e-9 for a in rest)
            if alike:
                self.excused = frozenset()
                self._not_unique = (f"active marker {names} dead and the remaining codes are not unique among the known "
                                    f"pads (pad '{other.name}' shows them too): the pad cannot be identified")
                return
        self.excused, self._not_unique = frozenset(dead), None

    @property
    def unsafe_reason(self) -> str | None:
        """Why the pad is no longer a safe target, or None."""
        if len(self.dead) >= UNSAFE_DEAD_FINDERS:
            return (f"finder markers {', '.join(self.dead)} dead (no blob in {DEAD_AFTER_FRAMES} frames in view): the "
                    "pad can no longer be verified by its cross ratios")
        return self._not_unique
