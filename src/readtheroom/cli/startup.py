"""The one start-up line of ``detect`` and ``run``: what will run, and what is off and why.

Printed on stderr before the long steps, so a video without depth says at once that the
proxemic half of the gate is off, rather than ending with a silent "0 proxemic".
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from readtheroom.recordings import RecordingInfo


def startup_line(
    command: str,
    recording: Path,
    *,
    pose: str,
    detector: str,
    keypoints: Path | None = None,
    has_distance: bool | None = None,
    reused: Path | None = None,
    body_fps: float = 0.0,
    info: RecordingInfo | None = None,
) -> str:
    """``readtheroom COMMAND: NAME: streams ...; pose ...; detector ...[; ... off: why]``.

    With ``keypoints``, perception does not run; ``has_distance`` then says whether the
    keypoints carry any distance (None: not known yet, nothing is claimed). With
    ``reused`` (what an earlier run kept), pose does not run either: its keypoints are
    replayed. ``body_fps``: the whole body's rate when pose runs, if not every frame.
    ``info``: the recording as the command opened it (None: opened here to read it).
    """
    from readtheroom.errors import RecordingError
    from readtheroom.recordings import open_recording

    parts: list[str] = []
    off: list[str] = []
    try:
        if info is None:
            with open_recording(recording) as rec:
                info = rec.info()
        streams = ", ".join(f"{k} {v}" for k, v in info.streams.items() if v)
        parts.append(f"streams {streams} ({info.width_px}x{info.height_px} px, {info.fps:g} fps)")
        no_depth = info.streams.get("depth") is None
    except RecordingError:
        # the command itself reports a bad recording, in its own words, right after
        parts.append("streams unknown")
        no_depth = False
    if keypoints is not None:
        parts.append(f"keypoints {keypoints}")
        if has_distance is False:
            off.append("proxemic trigger off: the keypoints hold no distance")
    else:
        if reused is not None:
            parts.append(f"keypoints reused from {reused}")
        else:
            parts.append(f"pose {pose}" + (f", body at {body_fps:g} Hz" if body_fps else ""))
        if no_depth:
            off.append("proxemic trigger off: no depth stream")
    parts.append(f"detector {detector}")
    return f"readtheroom {command}: {recording.name}: " + "; ".join(parts + off)
