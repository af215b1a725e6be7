"""Time grid and 2 s windows: keypoint rows of any frame rate -> windows at the model's fps.

Windows are defined in seconds. Each track's per-frame head features and distance are
resampled onto the absolute grid ``t = k / fps`` (``k`` an integer): a grid point between
two consecutive samples of the track is linearly interpolated, unless the samples are
more than ``max_gap_s`` apart (the track was lost), when it is NaN. a grid point that
coincides with a sample (within a microsecond) takes the sample as is, so 15 fps input
on a 15 fps grid passes through unchanged. The window ending at grid point ``k`` holds
grid points ``k - W + 1 .. k``.

The streaming gate calls :func:`interpolate` per new sample and the batch path calls
:func:`resample_track` per track; both evaluate the same elementwise formula, so they
produce identical numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pandas as pd

from readtheroom.errors import StageOneError
from readtheroom.formats.keypoints import HEAD_POSE_COLUMNS, keypoint_arrays
from readtheroom.stage1.config import GateConfig
from readtheroom.stage1.features import (
    F64,
    N_FEATURES,
    N_PX,
    head_pixel_features,
    off_axis_deg,
    seq_sum,
    window_features,
)

EPS_S = 1e-6
I64 = npt.NDArray[np.int64]


def grid_index_at_or_before(t_s: float | F64, fps: float) -> I64:
    """The last grid index ``k`` with ``k / fps <= t_s`` (to a microsecond)."""
    return np.floor((np.asarray(t_s, dtype=np.float64) + EPS_S) * fps).astype(np.int64)


def interpolate(
    ks: I64,
    t0: F64 | np.float64,
    v0: F64,
    t1: F64 | np.float64,
    v1: F64,
    fps: float,
    max_gap_s: float,
) -> F64:
    """Values at grid points ``ks`` lying in ``(t0, t1]``; rows broadcast against ``ks``."""
    g = ks.astype(np.float64) / fps
    exact = np.abs(t1 - g) <= EPS_S
    span = t1 - t0
    with np.errstate(invalid="ignore", divide="ignore"):
        w = (g - t0) / span
    lerp = v0 + w[:, None] * (v1 - v0)
    lost = np.broadcast_to((span > max_gap_s) | ~np.isfinite(span), g.shape)
    out = np.where(exact[:, None], v1, np.where(lost[:, None], np.nan, lerp))
    return np.asarray(out, dtype=np.float64)


def settling(t_s: F64, max_gap_s: float, settle_s: float) -> npt.NDArray[np.bool_]:
    """Samples within ``settle_s`` of the start of their track segment.

    A segment starts at a track's first sample and at every sample more than
    ``max_gap_s`` after its predecessor (the track was lost and found again). Pose
    estimators re-initialise there: BlazePose's first frame comes from its detector's
    coarse box, the next ones from the tracked landmarks, and the skeleton jumps by a
    few percent of the torso in between; a window holding that jump scores like a head
    turn, so a track fired by being born (docs/stage1.md, "Track births").
    """
    t = np.asarray(t_s, dtype=np.float64)
    if settle_s <= 0.0 or len(t) == 0:
        return np.zeros(len(t), dtype=np.bool_)
    new = np.ones(len(t), dtype=bool)
    new[1:] = (t[1:] - t[:-1]) > max_gap_s
    start = np.maximum.accumulate(np.where(new, t, -np.inf))
    out: npt.NDArray[np.bool_] = (t - start) < settle_s - EPS_S
    return out


def resample_track(
    t_s: F64, values: F64, fps: float, max_gap_s: float, settle_s: float = 0.0, blank: int = 0
) -> tuple[I64, F64]:
    """Grid indices and values ``(m, k)`` of one track's samples ``(n,)``, ``(n, k)``.

    Samples must be in time order; a sample not later than its predecessor is dropped.
    The first ``blank`` columns of :func:`settling` samples are NaN (missing).
    """
    t = np.asarray(t_s, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    keep = np.ones(len(t), dtype=bool)
    if len(t) > 1:
        keep[1:] = np.diff(np.maximum.accumulate(t)) > 0
    t, v = t[keep], v[keep]
    if blank > 0 and settle_s > 0.0:
        v = v.copy()
        v[settling(t, max_gap_s, settle_s), :blank] = np.nan
    if len(t) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros((0, v.shape[1]))
    khi = grid_index_at_or_before(t, fps)
    counts = np.empty(len(t), dtype=np.int64)
    counts[0] = int(abs(khi[0] / fps - t[0]) <= EPS_S)
    counts[1:] = np.diff(khi)
    total = int(counts.sum())
    sample = np.repeat(np.arange(len(t)), counts)
    offset = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    ks = np.repeat(khi - counts + 1, counts) + offset
    prev = np.maximum(sample - 1, 0)
    t0 = np.where(sample > 0, t[prev], -np.inf)
    out = interpolate(ks, t0, v[prev], t[sample], v[sample], fps, max_gap_s)
    return ks, out


@dataclass(frozen=True)
class TrackWindows:
    """Every grid point of one track, with the score inputs of the window ending there.

    ``X`` rows are NaN where no complete, valid window ends at that grid point (the first
    ``W - 1`` points, and windows with too much missing).
    """

    track_id: int
    ks: I64  # grid indices, contiguous
    t_s: F64  # ks / fps
    distance_m: F64  # at each grid point (NaN: no reading)
    X: F64  # (m, 21)
    excluded: npt.NDArray[np.bool_]  # beyond far_m for the whole window
    mean_distance_m: F64  # mean finite distance over the window


def table_off_axis_deg(df: pd.DataFrame) -> F64:
    """Per row, the head-pose stream's angle from the camera (features.off_axis_deg);
    all NaN for a table without the stream (formats.keypoints.HEAD_POSE_COLUMNS)."""
    if not all(c in df.columns for c in HEAD_POSE_COLUMNS[:2]):
        return np.full(len(df), np.nan)
    yaw = df[HEAD_POSE_COLUMNS[0]].to_numpy(dtype=np.float32).astype(np.float64)
    pitch = df[HEAD_POSE_COLUMNS[1]].to_numpy(dtype=np.float32).astype(np.float64)
    return off_axis_deg(yaw, pitch)


def window_distance_stats(dist_windows: F64, far_m: float) -> tuple[npt.NDArray[np.bool_], F64]:
    """``(n, W)`` distances -> (beyond far_m for the whole window, mean finite distance)."""
    finite = np.isfinite(dist_windows)
    n_fin = finite.sum(axis=1)
    beyond = np.where(finite, dist_windows > far_m, True).all(axis=1) & (n_fin > 0)
    total = seq_sum(np.where(finite, dist_windows, 0.0))
    mean = np.divide(total, n_fin, out=np.full(len(n_fin), np.nan), where=n_fin > 0)
    return beyond, mean


def _check_table(df: pd.DataFrame, source: str) -> None:
    need = ("frame", "t_s", "track_id", "distance_m")
    missing = [c for c in need if c not in df.columns]
    if missing:
        raise StageOneError(
            f"{source}: keypoints table lacks column(s) {', '.join(missing)}; "
            "read it with readtheroom.formats.read_keypoints (docs/formats.md)"
        )
    for c in ("t_s", "track_id"):
        if df[c].isna().any():
            raise StageOneError(
                f"{source}: column {c!r} has NaN; every keypoints row needs t_s and track_id"
            )


def track_windows(
    df: pd.DataFrame, config: GateConfig, source: str = "keypoints"
) -> list[TrackWindows]:
    """All tracks of a keypoints table on the grid, each grid point scored-ready."""
    _check_table(df, source)
    if len(df) == 0:
        return []
    try:
        xy, conf = keypoint_arrays(df)
    except KeyError as err:
        raise StageOneError(
            f"{source}: keypoints table lacks keypoint columns ({err}); see docs/formats.md"
        ) from err
    feats = head_pixel_features(xy, conf, config.min_conf)
    # Distances are float32 in the file format and in PersonObservation: same here.
    dist = df["distance_m"].to_numpy(dtype=np.float32).astype(np.float64)
    values = np.column_stack((feats, dist, table_off_axis_deg(df)))
    tids = df["track_id"].to_numpy(dtype=np.int64)
    ts = df["t_s"].to_numpy(dtype=np.float64)
    order = np.lexsort((ts, tids))
    tids, ts, values = tids[order], ts[order], values[order]
    bounds = np.flatnonzero(np.diff(tids)) + 1
    out: list[TrackWindows] = []
    length = config.window_len
    for lo, hi in zip(np.r_[0, bounds], np.r_[bounds, len(tids)], strict=True):
        ks, grid = resample_track(
            ts[lo:hi], values[lo:hi], config.fps, config.max_gap_s, config.settle_s, N_PX
        )
        m = len(ks)
        x = np.full((m, N_FEATURES), np.nan)
        excluded = np.zeros(m, dtype=bool)
        mean_d = np.full(m, np.nan)
        if m >= length:
            # the eight head columns, then the head-pose stream's (after the distance)
            cols = np.delete(grid, N_PX, axis=1)
            fw = np.lib.stride_tricks.sliding_window_view(cols, length, axis=0)
            x[length - 1 :] = window_features(fw.transpose(0, 2, 1), config.min_valid_frac)
            dw = np.lib.stride_tricks.sliding_window_view(grid[:, N_PX], length)
            excluded[length - 1 :], mean_d[length - 1 :] = window_distance_stats(dw, config.far_m)
        out.append(
            TrackWindows(
                track_id=int(tids[lo]),
                ks=ks,
                t_s=ks / config.fps,
                distance_m=grid[:, N_PX].copy(),
                X=x,
                excluded=excluded,
                mean_distance_m=mean_d,
            )
        )
    return out


def window_at(tw: TrackWindows, t_end_s: float, fps: float) -> int | None:
    """Row of ``tw`` whose window ends at the grid point at or before ``t_end_s``."""
    k = int(grid_index_at_or_before(t_end_s, fps))
    if len(tw.ks) == 0 or k < tw.ks[0] or k > tw.ks[-1]:
        return None
    return int(k - tw.ks[0])


__all__ = [
    "EPS_S",
    "TrackWindows",
    "grid_index_at_or_before",
    "interpolate",
    "resample_track",
    "settling",
    "table_off_axis_deg",
    "track_windows",
    "window_at",
]
