"""Pad tracking across frames: which candidate is the target pad.

`detect_pads` finds every pad candidate in a frame; pads with the same finder layout (a decoy) look alike, so only
their blink codes tell them apart. The tracker follows each candidate from frame to frame and runs one
`PadIdentifier` with the *target's* codes on each track, and reports the track whose codes match. A track whose
codes have been measured and do not match is rejected: a decoy never becomes the target.

A track is followed first by its own prediction: the last detection's homography, turned by the camera's rotation
since then (from the AHRS), puts every marker in the new frame, and `detect_near` names the blobs there — with up to
two finder markers missing (missed blobs, the frame edge). The points no prediction claims are searched from
scratch, and those candidates continue the unseen tracks nearest their centre marker D, or start new ones.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from landsim.core.camera import CameraModel
from landsim.pads.pad import PadModel
from landsim.vision.detection import Detected, Invalid, apply_homography, detect_near, detect_pads
from landsim.vision.identification import IdentificationStatus, PadIdentifier

#: Frames since a track's last detection over which its prediction is trusted. The prediction takes out the camera's
#: rotation but not its translation: 2 m/s of drift at 30 m moves the pad about 3 px per frame at 10 fps, against a
#: gate of half the markers' image spacing (12 px there).
PREDICT_MAX_GAP = 3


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
        detection: a candidate's detection this frame (a tracked one first), or the reason for none (`Invalid`).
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
        self.last_H = det.H
        self.last_ray: np.ndarray | None = None  # ray_to_level at the last detection
        self.last_index = index
        self.seen = 0
        self.identified = False  # sticky: once its codes matched, the track is the target while it lives

    def predict(self, ray_to_level: np.ndarray | None) -> np.ndarray:
        """The pad's homography in this frame (3×3): the last one, with the camera's rotation since then undone.
        A pixel u maps to the level-frame direction M u (M = R_w_c K⁻¹), which a pure rotation leaves unchanged, so
        u_now ≃ M_now⁻¹ M_last u_last."""
        if ray_to_level is None or self.last_ray is None:
            return self.last_H
        H = np.linalg.solve(ray_to_level, self.last_ray @ self.last_H)
        return H / H[2, 2]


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
        camera: the camera, whose frame bounds tell the identifiers which predicted markers are in view; None: all
            markers in front of the camera are.
    """

    def __init__(self, target: PadModel, frame_rate_hz: float, sigma_px: float, gate_px: float = 150.0,
                 max_missed: int = 30, gate_rad: float = 0.15, camera: CameraModel | None = None) -> None:
        self.target, self.fs, self.sigma = target, frame_rate_hz, sigma_px
        self.gate, self.max_missed, self.gate_rad = gate_px, max_missed, gate_rad
        self.camera = camera
        self._tracks: list[_Track] = []
        self._next_id = 0
        #: Active markers (indices into target.active) identification may leave out: declared dead onboard, with the
        #: remaining codes unique among the known pads (`landsim.vision.marker_health`). Empty: every code must match.
        self.excused: frozenset[int] = frozenset()

    def update(self, points_px: np.ndarray, index: int, ray_to_level: np.ndarray | None = None) -> TrackerOutput:
        """Feed one frame's undistorted blob centres (N, 2) px; ``ray_to_level`` (3×3, R_w_c K⁻¹ from the AHRS)
        turns a homogeneous pixel into a direction in the levelled world frame, for rotation-free association and
        prediction."""
        pts = np.asarray(points_px, float).reshape(-1, 2)
        taken = np.zeros(len(pts), bool)  # finders of the tracked pads found this frame
        tracked = np.zeros(len(pts), bool)  # points where a tracked pad is, found this frame or not
        assigned: dict[int, Detected] = {}
        for k, tr in enumerate(self._tracks):
            if index - tr.last_index > PREDICT_MAX_GAP or not len(pts):
                continue
            H = tr.predict(ray_to_level)
            det = detect_near(pts, self.sigma, self.target, H, taken)
            if isinstance(det, Detected):
                assigned[k] = det
                taken[det.finder_idx[det.found]] = True
            # A tracked pad's points are not searched from scratch: with three finders missing, its lit active
            # markers can stand in for them in a wrongly named pad, which would feed the track's identifier wrong
            # blink samples. Its points: those within a marker spacing of where it is predicted.
            pred = det.pred_px if isinstance(det, Detected) else apply_homography(H, self.target.pts_2d)[0]
            spacing = np.linalg.norm(pred[:, None, :] - pred[None, :, :], axis=2)
            d = np.linalg.norm(pts[:, None, :] - pred[None, :, :], axis=2)
            tracked |= d.min(axis=1) <= np.min(spacing[np.triu_indices(len(pred), 1)])
        found = detect_pads(pts, self.sigma, self.target, taken=taken | tracked)
        dets = [] if isinstance(found, Invalid) else list(found)

        def level_dir(d: Detected) -> np.ndarray | None:
            if ray_to_level is None:
                return None
            r = ray_to_level @ np.array([d.center_px[0], d.center_px[1], 1.0])
            return r / np.linalg.norm(r)

        dirs = [level_dir(d) for d in dets]
        free = list(range(len(dets)))

        def distance(tr: _Track, i: int) -> tuple[float, float]:
            """(distance, gate) of detection i from a track: angle in the level frame when both have one, else px."""
            if dirs[i] is not None and tr.last_dir is not None:
                return float(np.arccos(np.clip(dirs[i] @ tr.last_dir, -1.0, 1.0))), self.gate_rad
            return float(np.hypot(*(dets[i].center_px - tr.last_px))), self.gate

        # Candidates from scratch continue the tracks their prediction missed: greedy nearest-centre association,
        # closest pairs first (distances normalised by their gates).
        pairs = sorted(
            (dist / gate, k, i)
            for k, tr in enumerate(self._tracks) if k not in assigned
            for i in free
            for dist, gate in (distance(tr, i),)
        )
        for rel, k, i in pairs:
            if rel > 1.0 or k in assigned or i not in free:
                continue
            assigned[k] = dets[i]
            free.remove(i)
        for i in free:
            self._tracks.append(_Track(self._next_id, dets[i], PadIdentifier(self.target, self.fs, camera=self.camera),
                                       index))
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
                tr.last_px, tr.last_dir, tr.last_index = det.center_px.copy(), level_dir(det), index
                tr.last_H, tr.last_ray = det.H, ray_to_level
                tr.seen += 1
            # Identity is sticky along a track: a later partial period that measures badly does not un-identify it,
            # and a track rejected before it was ever identified stays a decoy until it is lost.
            exc = self.excused
            rest = [m.matched for a, m in enumerate(status.markers) if a not in exc]
            rejected = not tr.identified and any(m is False for m in rest)
            matched = status.identified or (bool(exc) and bool(rest) and all(m is True for m in rest))
            tr.identified = tr.identified or (matched and not rejected)
            states.append(TrackState(tr.id, det, status, tr.identified, rejected, tr.seen))
        self._tracks = keep
        target = next((s for s in states if s.identified and not s.rejected), None)
        seen = [s.det for s in states if s.det is not None]
        return TrackerOutput(
            index=index,
            detection=seen[0] if seen else found,  # type: ignore[arg-type]  (no candidate at all: found is Invalid)
            target=None if target is None else target.det,
            target_identified=target is not None,
            tracks=tuple(states),
            latency_frames=None if target is None else target.status.latency_frames,
        )
