"""The person boxes the annotate page draws on a recording, from a keypoints file.

A dataset's episode names its keypoints file in the manifest (:mod:`.dataset`). A run
directory keeps what its pose found as ``keypoints.parquet`` (one per recording folder,
written by ``engine.kept_keypoints``), its metadata naming the recording it was made
from (``made_by.recording.path``): :func:`kept_keypoints` finds those, so a recording
annotated beside its run (``review RUN_DIR --annotate REC``) gets its boxes too.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from readtheroom.errors import FormatError
from readtheroom.formats.keypoints import KEYPOINTS_FILE, read_keypoints, read_keypoints_metadata

log = logging.getLogger(__name__)


def kept_keypoints(run_root: Path) -> dict[Path, Path]:
    """The recordings a run's pose went over (resolved paths) -> the keypoints it kept."""
    found: dict[Path, Path] = {}
    for path in sorted(run_root.rglob(KEYPOINTS_FILE)):
        made_by = read_keypoints_metadata(path).get("made_by")
        recording = made_by.get("recording") if isinstance(made_by, dict) else None
        source = recording.get("path") if isinstance(recording, dict) else None
        if isinstance(source, str):
            found[Path(source).resolve()] = path
    return found


def read_boxes(path: Path, recording: Path, what: str) -> dict[str, Any] | None:
    """The boxes of a keypoints file, column by column, in pixels of ``width_px`` x
    ``height_px`` (the file's own size, else ``recording``'s frame size); None, logged, for
    a file that cannot be read (``what`` names the recording in that line)."""
    try:
        df = read_keypoints(path)
    except FormatError as err:
        log.warning("%s; no boxes for %s", err, what)
        return None
    size = (df.attrs.get("width_px"), df.attrs.get("height_px"))
    if not all(isinstance(v, int | float) and v > 0 for v in size):
        size = _frame_size_px(recording)
    out: dict[str, Any] = {
        "width_px": size[0],
        "height_px": size[1],
        "t_s": np.round(df["t_s"].to_numpy(float), 4).tolist(),
        "track_id": df["track_id"].astype(int).tolist(),
    }
    for col in ("bbox_x1", "bbox_y1", "bbox_x2", "bbox_y2"):
        out[col.removeprefix("bbox_")] = np.round(df[col].to_numpy(float), 1).tolist()
    return out


def _frame_size_px(recording: Path) -> tuple[int, int]:
    from readtheroom.recordings import open_recording

    with open_recording(recording) as rec:
        return rec.width_px, rec.height_px
