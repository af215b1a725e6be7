"""ByteTrack-style multi-person tracking on boxes (Zhang et al., ECCV 2022).

``supervision`` dropped its ByteTrack in 0.26+, so this is a small reimplementation of the
algorithm: a constant-velocity Kalman filter per track on (centre x, centre y, aspect,
height); confident detections are matched first to every live or recently lost track by
IoU, then the weak detections to the still-unmatched live tracks (this is what keeps a
partly occluded person's id); a track unmatched for ``max_lost_frames`` frames is dropped,
so ids survive short occlusions.

Streaming contract: ``update(boxes, scores) -> ids`` once per frame, ``reset()`` between
recordings.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]

# Assignments tried one by one up to this many (5 people and 5 tracks: 120); larger
# problems, and ties that matter, go to scipy (see _matched).
_MAX_TRIED = 720
# Totals this close are a tie: the sums are added in another order than scipy's.
_TIE = 1e-9

_STD_POS = 1.0 / 20.0
_STD_VEL = 1.0 / 160.0


def iou_matrix(a: npt.ArrayLike, b: npt.ArrayLike) -> F64:
    """Pairwise IoU of ``N x 4`` and ``M x 4`` xyxy boxes."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    if len(a) == 0 or len(b) == 0:
        return np.zeros((len(a), len(b)))
    x1 = np.maximum(a[:, None, 0], b[None, :, 0])
    y1 = np.maximum(a[:, None, 1], b[None, :, 1])
    x2 = np.minimum(a[:, None, 2], b[None, :, 2])
    y2 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-9), 0.0)


def _to_xyah(box: F64) -> F64:
    w, h = box[2] - box[0], max(box[3] - box[1], 1e-6)
    return np.array([box[0] + w / 2, box[1] + h / 2, w / h, h])


def _to_xyxy(xyah: F64) -> F64:
    cx, cy, a, h = xyah[:4]
    w = a * h
    return np.array([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2])


_F = np.eye(8)
_F[:4, 4:] = np.eye(4)
_H = np.eye(4, 8)


@dataclass
class _Track:
    track_id: int
    mean: F64
    cov: F64
    lost_frames: int = 0
    hits: int = 1

    @classmethod
    def start(cls, track_id: int, box: F64) -> _Track:
        m = np.r_[_to_xyah(box), np.zeros(4)]
        h = m[3]
        std = np.array(
            [
                *(2 * _STD_POS * h, 2 * _STD_POS * h, 1e-2, 2 * _STD_POS * h),
                *(10 * _STD_VEL * h, 10 * _STD_VEL * h, 1e-5, 10 * _STD_VEL * h),
            ]
        )
        return cls(track_id, m, np.diag(std**2))

    def predict(self) -> None:
        if self.lost_frames > 0:
            # A hidden person is most likely where they were last seen; coasting on a
            # stale velocity drifts the box away from where they reappear.
            self.mean[4:] = 0.0
        h = self.mean[3]
        std = np.array(
            [
                *(_STD_POS * h, _STD_POS * h, 1e-2, _STD_POS * h),
                *(_STD_VEL * h, _STD_VEL * h, 1e-5, _STD_VEL * h),
            ]
        )
        self.mean = _F @ self.mean
        self.cov = _F @ self.cov @ _F.T + np.diag(std**2)

    def correct(self, box: F64) -> None:
        z = _to_xyah(box)
        h = self.mean[3]
        r = np.diag(np.array([_STD_POS * h, _STD_POS * h, 1e-1, _STD_POS * h]) ** 2)
        s = _H @ self.cov @ _H.T + r
        k = np.linalg.solve(s, (self.cov @ _H.T).T).T
        self.mean = self.mean + k @ (z - _H @ self.mean)
        self.cov = (np.eye(8) - k @ _H) @ self.cov
        self.lost_frames = 0
        self.hits += 1

    @property
    def box(self) -> F64:
        return _to_xyxy(self.mean)


class ByteTracker:
    """Assigns stable integer ids (from 1) to per-frame person boxes."""

    def __init__(
        self,
        *,
        high_score: float = 0.5,
        low_score: float = 0.1,
        new_track_score: float = 0.5,
        match_iou: float = 0.2,
        low_match_iou: float = 0.5,
        max_lost_frames: int = 30,
    ) -> None:
        self.high_score = high_score
        self.low_score = low_score
        self.new_track_score = new_track_score
        self.match_iou = match_iou
        self.low_match_iou = low_match_iou
        self.max_lost_frames = max_lost_frames
        self.reset()

    def reset(self) -> None:
        self._tracks: list[_Track] = []
        self._next_id = 1

    def update(self, boxes_xyxy: npt.ArrayLike, scores: npt.ArrayLike) -> npt.NDArray[np.int64]:
        """Track ids for this frame's detections, in their order; -1 for a detection that
        is too weak to start a track and matched none."""
        boxes = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
        conf = np.asarray(scores, dtype=np.float64).reshape(-1)
        ids = np.full(len(boxes), -1, dtype=np.int64)
        for track in self._tracks:
            track.predict()

        high = [i for i in range(len(boxes)) if conf[i] >= self.high_score]
        low = [i for i in range(len(boxes)) if self.low_score <= conf[i] < self.high_score]
        pool = list(range(len(self._tracks)))
        matched_tracks: set[int] = set()

        # Stage 1: confident detections against every track, live or lost.
        pairs, rest_high = self._match(high, pool, boxes, self.match_iou)
        for d, t in pairs:
            self._tracks[t].correct(boxes[d])
            ids[d] = self._tracks[t].track_id
            matched_tracks.add(t)
        # Stage 2: weak detections only against live tracks left unmatched.
        live_left = [
            t for t in pool if t not in matched_tracks and self._tracks[t].lost_frames == 0
        ]
        pairs, _ = self._match(low, live_left, boxes, self.low_match_iou)
        for d, t in pairs:
            self._tracks[t].correct(boxes[d])
            ids[d] = self._tracks[t].track_id
            matched_tracks.add(t)

        for t in pool:
            if t not in matched_tracks:
                self._tracks[t].lost_frames += 1
        self._tracks = [tr for tr in self._tracks if tr.lost_frames <= self.max_lost_frames]
        for d in rest_high:
            if conf[d] >= self.new_track_score:
                self._tracks.append(_Track.start(self._next_id, boxes[d]))
                ids[d] = self._next_id
                self._next_id += 1
        return ids

    def _match(
        self, dets: list[int], tracks: list[int], boxes: F64, min_iou: float
    ) -> tuple[list[tuple[int, int]], list[int]]:
        if not dets or not tracks:
            return [], list(dets)
        iou = iou_matrix(boxes[dets], np.array([self._tracks[t].box for t in tracks]))
        pairs = [(dets[r], tracks[c]) for r, c in _matched(iou, min_iou)]
        used = {d for d, _ in pairs}
        return pairs, [d for d in dets if d not in used]


def _matched(iou: F64, min_iou: float) -> list[tuple[int, int]]:
    """The (row, column) pairs of at least ``min_iou`` in the assignment of rows to
    columns with the largest total IoU: what scipy's ``linear_sum_assignment`` gives.

    A scene holds a few people, so every assignment is tried; only a large problem, or
    tied best assignments whose kept pairs differ, is handed to scipy. Importing
    ``scipy.optimize`` costs 0.6-1.4 s of every run's start-up (bench/RESULTS.md, issue
    17 session 8).
    """
    n, m = iou.shape
    flipped = n > m  # permute the longer side
    short, long_ = (m, n) if flipped else (n, m)
    if math.perm(long_, short) > _MAX_TRIED:
        return _scipy_matched(iou, min_iou)
    best_total = -math.inf
    kept_sets: set[tuple[tuple[int, int], ...]] = set()
    for perm in itertools.permutations(range(long_), short):
        pairs = [(p, i) if flipped else (i, p) for i, p in enumerate(perm)]
        total = sum(float(iou[r, c]) for r, c in pairs)
        if total > best_total + _TIE:  # a clearly better one: the ties so far are out
            best_total, kept_sets = total, set()
        if total >= best_total - _TIE:
            best_total = max(best_total, total)
            kept_sets.add(tuple(sorted((r, c) for r, c in pairs if iou[r, c] >= min_iou)))
    if len(kept_sets) != 1:  # best assignments that keep other pairs: scipy's choice
        return _scipy_matched(iou, min_iou)
    return list(kept_sets.pop())


def _scipy_matched(iou: F64, min_iou: float) -> list[tuple[int, int]]:
    from scipy.optimize import linear_sum_assignment

    rows, cols = linear_sum_assignment(-iou)
    return [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if iou[r, c] >= min_iou]
