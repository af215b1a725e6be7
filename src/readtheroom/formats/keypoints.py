"""Keypoints Parquet: one row per (frame, person), COCO-17 keypoints in pixels.

Columns (see docs/formats.md):

- ``frame`` int64, ``t_s`` float64 (seconds from recording start), ``track_id`` int64
- ``bbox_x1, bbox_y1, bbox_x2, bbox_y2`` float32 pixels
- ``distance_m`` float32, NaN when no valid depth
- for each COCO-17 name (``nose``, ``left_eye`` ...): ``<name>_x``, ``<name>_y`` float32
  pixels (NaN when missing) and ``<name>_conf`` float32 in [0, 1] (0 when missing)

The file may carry extra columns (kept, ignored) and key/value metadata
(``fps``, ``width_px``, ``height_px``, ``source``).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from readtheroom.atomic import atomic_open
from readtheroom.errors import FormatError
from readtheroom.records import COCO17, FramePeople, PersonObservation

ID_COLUMNS = ("frame", "t_s", "track_id")
BBOX_COLUMNS = ("bbox_x1", "bbox_y1", "bbox_x2", "bbox_y2")
KP_XY_COLUMNS = tuple(c for name in COCO17 for c in (f"{name}_x", f"{name}_y"))
KP_CONF_COLUMNS = tuple(f"{name}_conf" for name in COCO17)
KEYPOINT_COLUMNS: tuple[str, ...] = (
    *ID_COLUMNS,
    *BBOX_COLUMNS,
    "distance_m",
    *(c for name in COCO17 for c in (f"{name}_x", f"{name}_y", f"{name}_conf")),
)
_FLOAT32 = set(KEYPOINT_COLUMNS) - {"frame", "t_s", "track_id"}


def empty_table() -> pd.DataFrame:
    df = pd.DataFrame({c: pd.Series(dtype="float32") for c in KEYPOINT_COLUMNS})
    return _coerce(df)


def _coerce(df: pd.DataFrame) -> pd.DataFrame:
    out = df.copy()
    out["frame"] = out["frame"].astype("int64")
    out["track_id"] = out["track_id"].astype("int64")
    out["t_s"] = out["t_s"].astype("float64")
    for c in _FLOAT32:
        out[c] = out[c].astype("float32")
    return out


def validate(df: pd.DataFrame, source: str) -> pd.DataFrame:
    """Check columns and ids; returns the frame sorted by (frame, track_id)."""
    missing = [c for c in KEYPOINT_COLUMNS if c not in df.columns]
    if missing:
        shown = ", ".join(missing[:6]) + (" ..." if len(missing) > 6 else "")
        raise FormatError(
            f"{source}: keypoints file lacks column(s) {shown}; "
            "see docs/formats.md for the keypoints Parquet schema"
        )
    for c in ID_COLUMNS:
        if df[c].isna().any():
            raise FormatError(
                f"{source}: column {c!r} has NaN in {int(df[c].isna().sum())} row(s); "
                "every row needs frame, t_s and track_id"
            )
    if df.duplicated(subset=["frame", "track_id"]).any():
        raise FormatError(
            f"{source}: duplicate (frame, track_id) rows; one row per person per frame"
        )
    out = _coerce(df)
    return out.sort_values(["frame", "track_id"], kind="stable").reset_index(drop=True)


def read_keypoints(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Read and validate a keypoints Parquet file. Metadata lands in ``df.attrs``."""
    p = Path(path)
    if not p.is_file():
        raise FormatError(f"{p}: keypoints file not found; create it with `readtheroom keypoints`")
    try:
        table = pq.read_table(p)
    except (pa.ArrowInvalid, OSError) as err:
        raise FormatError(f"{p}: not a readable Parquet file ({err}); re-export it") from err
    df = validate(table.to_pandas(), str(p))
    meta = table.schema.metadata or {}
    raw = meta.get(b"readtheroom")
    if raw:
        df.attrs.update(json.loads(raw))
    return df


def write_keypoints(
    path: str | os.PathLike[str], df: pd.DataFrame, metadata: Mapping[str, object] | None = None
) -> None:
    """Write ``df`` (validated) atomically, with optional metadata (fps, size, source)."""
    out = validate(df, str(path))
    table = pa.Table.from_pandas(out, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    merged: dict[str, object] = {str(k): v for k, v in out.attrs.items()}
    merged.update(metadata or {})
    meta[b"readtheroom"] = json.dumps(merged, default=str).encode()
    table = table.replace_schema_metadata(meta)
    with atomic_open(path, "wb") as fh:
        pq.write_table(table, fh)


def keypoint_arrays(df: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """``(xy, conf)`` arrays of shape ``(N, 17, 2)`` and ``(N, 17)`` from a table."""
    xy = df.loc[:, list(KP_XY_COLUMNS)].to_numpy(dtype=np.float32).reshape(-1, len(COCO17), 2)
    conf = df.loc[:, list(KP_CONF_COLUMNS)].to_numpy(dtype=np.float32)
    return xy, conf


def row_of(p: PersonObservation) -> dict[str, float]:
    """One person as a row of the keypoints table (a dict keyed by column name), without
    building a DataFrame: what per-frame drawing code needs."""
    row: dict[str, float] = {
        "track_id": float(p.track_id),
        "bbox_x1": p.bbox_xyxy_px[0],
        "bbox_y1": p.bbox_xyxy_px[1],
        "bbox_x2": p.bbox_xyxy_px[2],
        "bbox_y2": p.bbox_xyxy_px[3],
        "distance_m": p.distance_m,
    }
    for k, name in enumerate(COCO17):
        row[f"{name}_x"] = float(p.keypoints_xy_px[k, 0])
        row[f"{name}_y"] = float(p.keypoints_xy_px[k, 1])
        row[f"{name}_conf"] = float(p.keypoint_conf[k])
    return row


def table_from_observations(frames: Iterable[FramePeople]) -> pd.DataFrame:
    """Flatten perception output into the keypoints table (columns filled as arrays with
    their final dtypes: the engine calls this per clip)."""
    people = [(fp, p) for fp in frames for p in fp.people]
    if not people:
        return empty_table()
    n = len(people)
    xy = np.stack([p.keypoints_xy_px for _, p in people]).astype(np.float32, copy=False)
    conf = np.stack([p.keypoint_conf for _, p in people]).astype(np.float32, copy=False)
    bbox = np.array([p.bbox_xyxy_px for _, p in people], dtype=np.float32).reshape(n, 4)
    cols: dict[str, np.ndarray] = {
        "frame": np.array([fp.frame_index for fp, _ in people], dtype=np.int64),
        "t_s": np.array([fp.t_s for fp, _ in people], dtype=np.float64),
        "track_id": np.array([p.track_id for _, p in people], dtype=np.int64),
        **{c: bbox[:, i] for i, c in enumerate(BBOX_COLUMNS)},
        "distance_m": np.array([p.distance_m for _, p in people], dtype=np.float32),
    }
    for k, name in enumerate(COCO17):
        cols[f"{name}_x"] = xy[:, k, 0]
        cols[f"{name}_y"] = xy[:, k, 1]
        cols[f"{name}_conf"] = conf[:, k]
    return pd.DataFrame({c: cols[c] for c in KEYPOINT_COLUMNS})


def observations_from_table(df: pd.DataFrame) -> list[FramePeople]:
    """Group a keypoints table back into per-frame records (inverse of the above)."""
    xy, conf = keypoint_arrays(df)
    bbox = df.loc[:, list(BBOX_COLUMNS)].to_numpy(dtype=np.float32)
    frames = df["frame"].to_numpy()
    ts = df["t_s"].to_numpy()
    tids = df["track_id"].to_numpy()
    dist = df["distance_m"].to_numpy(dtype=np.float32)
    out: list[FramePeople] = []
    start = 0
    n = len(df)
    while start < n:
        stop = start
        while stop < n and frames[stop] == frames[start]:
            stop += 1
        people = tuple(
            PersonObservation(
                track_id=int(tids[i]),
                bbox_xyxy_px=(
                    float(bbox[i, 0]),
                    float(bbox[i, 1]),
                    float(bbox[i, 2]),
                    float(bbox[i, 3]),
                ),
                keypoints_xy_px=xy[i],
                keypoint_conf=conf[i],
                distance_m=float(dist[i]),
            )
            for i in range(start, stop)
        )
        out.append(FramePeople(frame_index=int(frames[start]), t_s=float(ts[start]), people=people))
        start = stop
    return out
