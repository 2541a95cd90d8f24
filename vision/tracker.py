"""Pad tracking across frames: which candidate is the target pad.

`detect_pads` finds every pad candidate in a frame; pads with the same finder layout (a decoy) look alike, so only
their blink codes tell them apart. The tracker associates candidates across consecutive frames by the image position
of their centre marker D, runs one `PadIdentifier` with the *target's* codes on each track, and reports the track
whose codes match. A track whose codes have been measured and do not match is rejected: a decoy never becomes the
target.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from landsim.pads.pad import PadModel
from landsim.vision.detection import Detected, Invalid, detect_pads
from landsim.vision.identification import IdentificationStatus, PadIdentifier


@dataclass(frozen=True)
class TrackState:
    """One tracked pad candidate after a frame.

    Attributes:
        track_id: stable id of the track.
        det: this frame's detection of it, or None when it was not seen.
        status: the identifier's status after this frame.
        identified: its blink codes matched the target's (sticky for the track's life).
        rejected: before any identification, at least one code was measured and does not match (a decoy).
        frames_seen: frames it was detected in.
    """

    track_id: int
    det: Detected | None
    status: IdentificationStatus
    identified: bool
    rejected: bool
    frames_seen: int


@dataclass(frozen=True)
class TrackerOutput:
    """The tracker's report for one frame.

    Attributes:
        index: frame index.
        detection: the first candidate's detection or the reason for none (`Invalid`).
        target: this frame's detection of the identified target pad, or None.
        target_identified: a track has been identified as the target (it may be unseen this frame).
        tracks: every live track.
        latency_frames: identification latency of the target track (frames, inclusive), or None.
    """

    index: int
    detection: Detected | Invalid
    target: Detected | None
    target_identified: bool
    tracks: tuple[TrackState, ...]
    latency_frames: int | None

    @property
    def any_detected(self) -> bool:
        """Some pad candidate was detected this frame."""
        return isinstance(self.detection, Detected)


class _Track:
    def __init__(self, tid: int, det: Detected, identifier: PadIdentifier, index: int) -> None:
        self.id, self.identifier = tid, identifier
        self.last_px = det.center_px.copy()
        self.last_dir: np.ndarray | None = None
        self.last_index = index
        self.seen = 0
        self.identified = False  # sticky: once its codes matched, the track is the target while it lives


class PadTracker:
    """Tracks pad candidates and identifies the target among them.

    Args:
        target: the target pad's model (its finder layout and blink codes).
        frame_rate_hz: camera frame rate (Hz).
        sigma_px: blob centre noise σ (px), for the detection tolerances.
        gate_px: largest frame-to-frame motion of a pad's centre (px) that still continues a track, without an
            attitude estimate.
        max_missed: frames a track survives unseen.
        gate_rad: with an attitude estimate, the largest change of the direction to a pad's centre in the levelled
            frame (rad): the vehicle's own rotation is taken out, so rolling in a gust does not break a track.
    """

    def __init__(self, target: PadModel, frame_rate_hz: float, sigma_px: float, gate_px: float = 150.0,
                 max_missed: int = 30, gate_rad: float = 0.15) -> None:
        self.target, self.fs, self.sigma = target, frame_rate_hz, sigma_px
        self.gate, self.max_missed, self.gate_rad = gate_px, max_missed, gate_rad
        self._tracks: list[_Track] = []
        self._next_id = 0

    def update(self, points_px: np.ndarray, index: int, ray_to_level: np.ndarray | None = None) -> TrackerOutput:
        """Feed one frame's undistorted blob centres (N, 2) px; ``ray_to_level`` (3×3, R_w_c K⁻¹ from the AHRS)
        turns a homogeneous pixel into a direction in the levelled world frame, for rotation-free association."""
        found = detect_pads(points_px, self.sigma, self.target)
        dets = [] if isinstance(found, Invalid) else list(found)
        dirs = [None] * len(dets)
        if ray_to_level is not None:
            for i, d in enumerate(dets):
                r = ray_to_level @ np.array([d.center_px[0], d.center_px[1], 1.0])
                dirs[i] = r / np.linalg.norm(r)
        assigned: dict[int, Detected] = {}
        free = list(range(len(dets)))

        def distance(tr: _Track, i: int) -> tuple[float, float]:
            """(distance, gate) of detection i from a track: angle in the level frame when both have one, else px."""
            if dirs[i] is not None and tr.last_dir is not None:
                return float(np.arccos(np.clip(dirs[i] @ tr.last_dir, -1.0, 1.0))), self.gate_rad
            return float(np.hypot(*(dets[i].center_px - tr.last_px))), self.gate

        # Greedy nearest-centre association, closest pairs first (distances normalised by their gates).
        pairs = sorted(
            (dist / gate, k, i)
            for k, tr in enumerate(self._tracks)
            for i in free
            for dist, gate in (distance(tr, i),)
        )
        used_tracks: set[int] = set()
        for rel, k, i in pairs:
            if rel > 1.0 or k in used_tracks or i not in free:
                continue
            assigned[k] = dets[i]
            used_tracks.add(k)
            free.remove(i)
        dir_of = {id(dets[i]): dirs[i] for i in range(len(dets))}
        for i in free:
            self._tracks.append(_Track(self._next_id, dets[i], PadIdentifier(self.target, self.fs), index))
            assigned[len(self._tracks) - 1] = dets[i]
            self._next_id += 1
        states = []
        keep = []
        for k, tr in enumerate(self._tracks):
            det = assigned.get(k)
            if det is None and index - tr.last_index > self.max_missed:
                continue  # lost
            keep.append(tr)
            status = tr.identifier.update(det if det is not None else Invalid("not seen", "not_seen"), index)
            if det is not None:
                tr.last_px, tr.last_dir, tr.last_index = det.center_px.copy(), dir_of[id(det)], index
                tr.seen += 1
            # Identity is sticky along a track: a later partial period that measures badly does not un-identify it,
            # and a track rejected before it was ever identified stays a decoy until it is lost.
            rejected = not tr.identified and any(m.matched is False for m in status.markers)
            tr.identified = tr.identified or (status.identified and not rejected)
            states.append(TrackState(tr.id, det, status, tr.identified, rejected, tr.seen))
        self._tracks = keep
        target = next((s for s in states if s.identified and not s.rejected), None)
        return TrackerOutput(
            index=index,
            detection=dets[0] if dets else found,  # type: ignore[arg-type]
            target=None if target is None else target.det,
            target_identified=target is not None,
            tracks=tuple(states),
            latency_frames=None if target is None else target.status.latency_frames,
        )
