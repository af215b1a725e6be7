"""Keypoints Parquet: one row per (frame, person), COCO-17 keypoints in pixels.

Columns (see docs/formats.md):

- ``frame`` int64, ``t_s`` float64 (seconds from recording start), ``track_id`` int64
- ``bbox_x1, bbox_y1, bbox_x2, bbox_y2`` float32 pixels
- ``distance_m`` float32, NaN when no valid depth
- for each COCO-17 name (``nose``, ``left_eye`` ...): ``<name>_x``, ``<name>_y`` float32
  pixels (NaN when missing) and ``<name>_conf`` float32 in [0, 1] (0 when missing)

The file may carry extra columns (kept, ignored) and key/value metadata
(``fps``, ``width_px``, ``height_px``, ``source``).

Every read and write checks the table against :data:`KEYPOINT_SCHEMA` once, here: numeric
columns (a text column is refused), no NaN in ``frame``/``t_s``/``track_id``/bbox/conf,
no infinity anywhere, ``distance_m`` >= 0, confidences in [0, 1], whole-number ids, one
row per (frame, track_id), one ``t_s`` per frame, and ``t_s`` never decreasing as
``frame`` grows. A violation is a one-line :class:`FormatError` naming the column and the
first bad row (rows count from 0, in file order).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from readtheroom.atomic import atomic_open
from readtheroom.errors import FormatError
from readtheroom.records import COCO17, FramePeople, HeadPose, PersonObservation

#: The keypoints file of a folder that holds one recording's outputs, so no recording
#: stem prefixes its name: what a run keeps in a recording's folder (engine.kept_keypoints,
#: found again by the review page) and the simulator's file in each episode folder.
KEYPOINTS_FILE = "keypoints.parquet"
ID_COLUMNS = ("frame", "t_s", "track_id")
BBOX_COLUMNS = ("bbox_x1", "bbox_y1", "bbox_x2", "bbox_y2")
KP_XY_COLUMNS = tuple(c for name in COCO17 for c in (f"{name}_x", f"{name}_y"))
KP_CONF_COLUMNS = tuple(f"{name}_conf" for name in COCO17)
# Optional: written when the people carry a head pose (perception.head_pose), degrees,
# NaN where no face was found; a table without them has no head-pose stream.
HEAD_POSE_COLUMNS = ("head_yaw_deg", "head_pitch_deg", "head_roll_deg")


@dataclass(frozen=True, slots=True)
class ColumnSpec:
    """One column of the keypoints table: its dtype, unit and allowed values. The reader
    checks every column against its spec, and the fault-injection tests derive their bad
    files from these specs, so a new column gets its checks and bad cases together."""

    name: str
    dtype: str  # int64 | float64 | float32
    unit: str
    nan_ok: bool = False  # NaN means "no reading"; inf is never allowed
    min_value: float = -math.inf
    max_value: float = math.inf

    @property
    def integer(self) -> bool:
        return self.dtype == "int64"


KEYPOINT_SCHEMA: tuple[ColumnSpec, ...] = (
    ColumnSpec("frame", "int64", "frame index", min_value=0),
    ColumnSpec("t_s", "float64", "seconds from recording start"),
    ColumnSpec("track_id", "int64", "track id"),
    *(ColumnSpec(c, "float32", "pixels") for c in BBOX_COLUMNS),
    ColumnSpec("distance_m", "float32", "metres", nan_ok=True, min_value=0),
    *(
        spec
        for name in COCO17
        for spec in (
            ColumnSpec(f"{name}_x", "float32", "pixels", nan_ok=True),
            ColumnSpec(f"{name}_y", "float32", "pixels", nan_ok=True),
            ColumnSpec(f"{name}_conf", "float32", "confidence", min_value=0, max_value=1),
        )
    ),
)
KEYPOINT_COLUMNS: tuple[str, ...] = tuple(spec.name for spec in KEYPOINT_SCHEMA)


def empty_table() -> pd.DataFrame:
    df = pd.DataFrame({c: pd.Series(dtype="float32") for c in KEYPOINT_COLUMNS})
    return _coerce(df)


def _coerce(df: pd.DataFrame) -> pd.DataFrame:
    out = df.copy()
    for spec in KEYPOINT_SCHEMA:
        out[spec.name] = out[spec.name].astype(np.dtype(spec.dtype))
    return out


def _first(mask: npt.NDArray[np.bool_]) -> int:
    return int(np.flatnonzero(mask)[0])


def _check_column(df: pd.DataFrame, spec: ColumnSpec, source: str) -> None:
    """One line naming the column and the first bad row (rows count from 0)."""
    col = df[spec.name]
    where = f"{source}: column {spec.name!r} ({spec.dtype}, {spec.unit})"
    if not (pd.api.types.is_numeric_dtype(col) and not pd.api.types.is_bool_dtype(col)):
        numeric = pd.to_numeric(col, errors="coerce")
        bad = numeric.isna() & col.notna()
        row = _first(bad.to_numpy()) if bad.any() else 0
        raise FormatError(
            f"{where} holds {col.dtype} values ({col.iloc[row]!r} in row {row}); "
            "write numbers (docs/formats.md)"
        )
    v = col.to_numpy(dtype=np.float64, na_value=np.nan)
    nan = np.isnan(v)
    if nan.any() and not spec.nan_ok:
        raise FormatError(f"{where} is NaN in {int(nan.sum())} row(s), first row {_first(nan)}")
    if np.isinf(v).any():
        inf = np.isinf(v)
        raise FormatError(
            f"{where} is infinite in {int(inf.sum())} row(s), first row {_first(inf)}"
            + ("; write NaN for no reading" if spec.nan_ok else "")
        )
    out_of_range = ~nan & ((v < spec.min_value) | (v > spec.max_value))
    if out_of_range.any():
        row = _first(out_of_range)
        raise FormatError(
            f"{where} must lie in [{spec.min_value:g}, {spec.max_value:g}]; "
            f"row {row} holds {v[row]:g} ({int(out_of_range.sum())} row(s) out of range)"
        )
    if spec.integer and (v != np.round(v)).any():
        row = _first(v != np.round(v))
        raise FormatError(f"{where} must hold whole numbers; row {row} holds {v[row]:g}")


def _check_time(df: pd.DataFrame, source: str) -> None:
    """t_s is one value per frame and never goes back as frames go on (df is sorted)."""
    frames = df["frame"].to_numpy()
    ts = df["t_s"].to_numpy(dtype=np.float64)
    same_frame = frames[1:] == frames[:-1]
    split = np.flatnonzero(same_frame & ~np.isclose(ts[1:], ts[:-1], rtol=0, atol=1e-6))
    if len(split):
        raise FormatError(
            f"{source}: frame {frames[split[0]]} has rows with different t_s "
            f"({ts[split[0]]:g} and {ts[split[0] + 1]:g}); one time per frame"
        )
    back = np.flatnonzero(~same_frame & (ts[1:] < ts[:-1]))
    if len(back):
        i = back[0]
        raise FormatError(
            f"{source}: column 't_s' goes back in time: frame {frames[i + 1]} at "
            f"{ts[i + 1]:g} s comes after frame {frames[i]} at {ts[i]:g} s; "
            "t_s must grow with frame"
        )


def validate(df: pd.DataFrame, source: str) -> pd.DataFrame:
    """Check columns, dtypes, value ranges, ids and time order (one line naming the column
    and row at fault); returns the frame coerced and sorted by (frame, track_id)."""
    missing = [c for c in KEYPOINT_COLUMNS if c not in df.columns]
    if missing:
        shown = ", ".join(missing[:6]) + (" ..." if len(missing) > 6 else "")
        raise FormatError(
            f"{source}: keypoints file lacks column(s) {shown}; "
            "see docs/formats.md for the keypoints Parquet schema"
        )
    for spec in KEYPOINT_SCHEMA:
        _check_column(df, spec, source)
    dup = df.duplicated(subset=["frame", "track_id"], keep=False).to_numpy()
    if dup.any():
        rows = np.flatnonzero(dup)[:2]
        raise FormatError(
            f"{source}: rows {rows[0]} and {rows[1]} both hold frame "
            f"{df['frame'].iloc[rows[0]]}, track_id {df['track_id'].iloc[rows[0]]}; "
            "one row per person per frame"
        )
    out = _coerce(df)
    out = out.sort_values(["frame", "track_id"], kind="stable").reset_index(drop=True)
    _check_time(out, source)
    return out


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


def read_keypoints_metadata(path: str | os.PathLike[str]) -> dict[str, object]:
    """The key/value metadata of a keypoints file without reading its rows ({} when the
    file is missing, unreadable or has none)."""
    try:
        raw = (pq.read_schema(Path(path)).metadata or {}).get(b"readtheroom")
        meta = json.loads(raw) if raw else {}
    except (pa.ArrowInvalid, OSError, ValueError):
        return {}
    return meta if isinstance(meta, dict) else {}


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
    if p.head_pose is not None:
        row.update(zip(HEAD_POSE_COLUMNS, _angles(p), strict=True))
    return row


def rows_with_head_pose(df: pd.DataFrame) -> int:
    """How many rows of a keypoints table carry a head pose (0: no head-pose stream)."""
    col = HEAD_POSE_COLUMNS[0]
    return int(df[col].notna().sum()) if col in df.columns else 0


def _angles(p: PersonObservation) -> tuple[float, float, float]:
    hp = p.head_pose
    return (hp.yaw_deg, hp.pitch_deg, hp.roll_deg) if hp is not None else (math.nan,) * 3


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
    names = list(KEYPOINT_COLUMNS)
    if any(p.head_pose is not None for _, p in people):
        angles = np.array([_angles(p) for _, p in people], dtype=np.float32).reshape(n, 3)
        cols.update((c, angles[:, i]) for i, c in enumerate(HEAD_POSE_COLUMNS))
        names += HEAD_POSE_COLUMNS
    return pd.DataFrame({c: cols[c] for c in names})


def observations_from_table(df: pd.DataFrame) -> list[FramePeople]:
    """Group a keypoints table back into per-frame records (inverse of the above)."""
    xy, conf = keypoint_arrays(df)
    bbox = df.loc[:, list(BBOX_COLUMNS)].to_numpy(dtype=np.float32)
    frames = df["frame"].to_numpy()
    ts = df["t_s"].to_numpy()
    tids = df["track_id"].to_numpy()
    dist = df["distance_m"].to_numpy(dtype=np.float32)
    poses: list[HeadPose | None] = [None] * len(df)
    if all(c in df.columns for c in HEAD_POSE_COLUMNS):
        a = df.loc[:, list(HEAD_POSE_COLUMNS)].to_numpy(dtype=np.float64)
        poses = [None if np.isnan(r).any() else HeadPose(*map(float, r)) for r in a]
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
                head_pose=poses[i],
            )
            for i in range(start, stop)
        )
        out.append(FramePeople(frame_index=int(frames[start]), t_s=float(ts[start]), people=people))
        start = stop
    return out
