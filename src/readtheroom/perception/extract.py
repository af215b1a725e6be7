"""Run a pose backend over a whole recording into the keypoints table."""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path
from typing import Any, Protocol

import pandas as pd
from tqdm import tqdm

from readtheroom.errors import ConfigError
from readtheroom.formats import table_from_observations
from readtheroom.records import Frame, FramePeople

from .base import POSE_BACKENDS, PoseBackend, create_backend
from .working_size import at_working_size, reads_pixels

log = logging.getLogger(__name__)


class FrameSource(Protocol):
    """What extract needs of a recording (``readtheroom.recordings.Recording`` has it)."""

    fps: float

    def frames(
        self, start_s: float | None = None, end_s: float | None = None
    ) -> Iterator[Frame]: ...


def extract_keypoints(
    recording: str | os.PathLike[str] | FrameSource,
    backend: str | PoseBackend = "mediapipe",
    *,
    progress: bool = False,
    start_s: float | None = None,
    end_s: float | None = None,
    width_px: int | None = None,
    head_pose: str | None = None,
    body_fps: float | None = None,
    **options: Any,
) -> pd.DataFrame:
    """Keypoints of everyone in every frame of ``recording`` (``start_s..end_s``).

    ``recording`` is a path (bag or video, opened with
    :func:`readtheroom.recordings.open_recording`) or an open recording; ``backend`` a
    registered name (built with ``options`` and closed afterwards) or a backend instance
    (reset first, left open). ``width_px`` is the working width pose runs at
    (:mod:`.working_size`; None: the frames' own size); the keypoints are in the frames'
    pixels either way. Returns the table of :mod:`readtheroom.formats.keypoints` with
    ``attrs`` fps, width_px, height_px, source (the backend's name) and pose_width_px.
    ``head_pose`` (an estimator of :mod:`.head_pose`, e.g. ``facemesh``) adds the
    head-pose columns, estimated on the frames' own pixels. ``body_fps`` runs the
    whole body at that rate only, each body carried by its face between
    (:mod:`.head_led`; needs ``head_pose``; 0: the body on every frame; None: the
    default, :func:`.head_pose.body_rate`); ``attrs["body_fps"]`` says which, for a
    backend that reads pixels (a stored file keeps its own).
    """
    if isinstance(backend, str):
        POSE_BACKENDS.factory(backend)  # an unknown name fails before the recording opens
    with ExitStack() as stack:
        if isinstance(recording, (str, os.PathLike)):
            from readtheroom.recordings import open_recording

            rec: Any = stack.enter_context(open_recording(Path(recording)))
        else:
            rec = recording
        if isinstance(backend, str):
            # Backends that read their own topic of the recording (zed) get it open.
            if getattr(POSE_BACKENDS.factory(backend), "needs_recording", False):
                options.setdefault("recording", rec)
            pose: PoseBackend = create_backend(backend, **options)
            stack.callback(pose.close)
        else:
            if options:
                raise ConfigError(
                    f"extract_keypoints: options {sorted(options)} given with a backend "
                    "instance; pass them when creating the backend"
                )
            pose = backend
            pose.reset()
        pose = at_working_size(pose, width_px)
        if body_fps and head_pose is None:
            raise ConfigError(
                "extract_keypoints: body_fps carries the body by the face: give head_pose too"
            )
        from .head_pose import body_rate

        body_hz = body_rate(head_pose, body_fps)
        measured = reads_pixels(pose)
        if head_pose is not None:
            from .head_pose import with_head_pose

            with_head: Any = with_head_pose(pose, head_pose, body_hz)
            # the estimator belongs to this call even when the backend was passed in
            stack.callback(with_head.estimator.close)
            pose = with_head
        total = _frame_total(rec, start_s, end_s)
        results: list[FramePeople] = []
        width = height = 0
        bar = stack.enter_context(
            tqdm(
                rec.frames(start_s=start_s, end_s=end_s),
                total=total,
                disable=not progress,
                file=sys.stderr,
                unit="frame",
                desc=f"keypoints ({pose.name})",
            )
        )
        for frame in bar:
            width, height = frame.width_px, frame.height_px
            results.append(pose.process(frame))
        df = table_from_observations(results)
        df.attrs.update(
            fps=float(getattr(rec, "fps", 0.0) or 0.0),
            width_px=int(getattr(rec, "width_px", 0) or width),
            height_px=int(getattr(rec, "height_px", 0) or height),
            source=pose.name,
            frames=len(results),
            pose_width_px=int(width_px or 0),
        )
        if measured:  # what a detector trained on these keypoints saw (stage1.detectors)
            df.attrs["body_fps"] = body_hz
        log.info("%d frames, %d person rows with %s", len(results), len(df), pose.name)
        return df


def _frame_total(rec: Any, start_s: float | None, end_s: float | None) -> int | None:
    fps = getattr(rec, "fps", None)
    duration = getattr(rec, "duration_s", None)
    if not fps or duration is None:
        return None
    lo = max(start_s or 0.0, 0.0)
    hi = duration if end_s is None else min(end_s, duration)
    return max(round(float(hi - lo) * float(fps)), 0)


def keypoints_for(
    recording: str | os.PathLike[str], keypoints: str | os.PathLike[str] | None = None
) -> pd.DataFrame:
    """A recording's keypoints table: ``keypoints`` if given, else ``keypoints.parquet``
    beside the recording, else this package's :func:`extract_keypoints` run over it."""
    from readtheroom.formats.keypoints import read_keypoints

    if keypoints is not None:
        return read_keypoints(keypoints)
    beside = Path(recording).with_name("keypoints.parquet")
    if beside.is_file():
        return read_keypoints(beside)
    return extract_keypoints(recording)
