"""The keypoints a run computed, kept in its folder and used again by the next run.

Pose is most of a run's time; the detector, the VLM or the policy change far more often
than the recording or the pose backend. So a recording's run folder keeps what pose
found as ``keypoints.parquet`` (docs/formats.md), its metadata holding ``made_by``: the
recording's identity (path, size, mtime) and the pose settings (backend, options,
working width, head-pose estimator and its revision). A later run into the same folder whose ``made_by`` is the same replays
the file instead of running pose again (``--force`` removes the outputs, not this file).
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from readtheroom.formats.keypoints import (
    KEYPOINTS_FILE,
    read_keypoints_metadata,
    table_from_observations,
    write_keypoints,
)
from readtheroom.perception.head_pose import default_estimator, estimator_identity
from readtheroom.records import FramePeople

log = logging.getLogger(__name__)

#: The fields of a run's fingerprint (``outdir.fingerprint``) that decide its keypoints.
POSE_FIELDS = ("pose", "pose_options", "pose_width_px", "pose_fps", "body_fps")


def pose_made_by(fingerprint: dict[str, Any]) -> dict[str, Any]:
    """What decides a run's keypoints, out of the run's fingerprint."""
    config = fingerprint.get("config", {})
    return {
        "recording": fingerprint.get("inputs", {}).get("recording"),
        **{name: config.get(name) for name in POSE_FIELDS},
        "grid_fps": config.get("trigger", {}).get("fps"),  # pose_fps None follows it
        # the stream the engine adds for the backend (a new estimator revision re-runs it)
        "head_pose": estimator_identity(default_estimator(str(config.get("pose")))),
    }


def reusable_keypoints(folder: Path, made_by: dict[str, Any]) -> Path | None:
    """``folder``'s keypoints file if the same recording and pose settings made it."""
    path = folder / KEYPOINTS_FILE
    if not path.is_file():
        return None
    if read_keypoints_metadata(path).get("made_by") != made_by:
        log.info("%s: made from another recording or pose setting; pose runs again", path)
        return None
    return path


def keep_keypoints(
    folder: Path,
    frames: Iterable[FramePeople],
    made_by: dict[str, Any],
    *,
    fps: float,
    width_px: int,
    height_px: int,
) -> Path:
    """Write what pose found in every frame as ``folder/keypoints.parquet``."""
    path = folder / KEYPOINTS_FILE
    metadata = {
        "fps": fps,
        "width_px": width_px,
        "height_px": height_px,
        "source": made_by.get("pose"),
        "pose_width_px": made_by.get("pose_width_px"),
        "body_fps": float(made_by.get("body_fps") or 0.0),  # as `keypoints` records it
        "made_by": made_by,
    }
    write_keypoints(path, table_from_observations(frames), metadata=metadata)
    return path
