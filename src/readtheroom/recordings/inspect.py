"""Describe many recordings at once: expand folders of bags, report each, go on past bad ones."""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path

from readtheroom.errors import RecordingError

from .reader import BAG_FILE_SUFFIXES, VIDEO_SUFFIXES, RecordingInfo, open_recording


@dataclass(frozen=True, slots=True)
class InspectResult:
    path: Path
    info: RecordingInfo | None = None
    error: RecordingError | None = None


def expand(paths: Iterable[str | Path]) -> Iterator[Path]:
    """Each recording named by ``paths``; a folder that is not a bag is searched for bags
    and videos (a bag folder's own .db3/.mcap files are not listed twice). A folder that
    holds .db3/.mcap files but no metadata.yaml is yielded as is, so opening it reports it.
    """
    for raw in paths:
        p = Path(raw)
        if not p.is_dir() or (p / "metadata.yaml").is_file():
            yield p
            continue
        found: list[Path] = []
        for root, dirs, files in os.walk(p):
            here = Path(root)
            if "metadata.yaml" in files or any(f.endswith((".db3", ".mcap")) for f in files):
                found.append(here)
                dirs.clear()
                continue
            dirs.sort()
            found.extend(
                here / f
                for f in sorted(files)
                if Path(f).suffix.lower() in (*VIDEO_SUFFIXES, ".bag") and not f.startswith(".")
            )
        yield from (sorted(found) if found else [p])


def inspect_recordings(paths: Iterable[str | Path]) -> Iterator[InspectResult]:
    """Open each recording, read it through and describe it; a bad one yields its error
    and the rest go on."""
    for p in expand(paths):
        try:
            with open_recording(p) as rec:
                info = rec.info()
                notes = rec.verify()  # the whole file, not only the first frames
            yield InspectResult(p, info=replace(info, notes=info.notes + notes))
        except RecordingError as err:
            yield _without_camera(p) or InspectResult(p, error=err)


def _without_camera(path: Path) -> InspectResult | None:
    """A bag that opens but has no camera (TF and /humans only, say) is described from
    its index, as ``ros2 bag info`` would; anything else keeps its error."""
    if path.suffix.lower() in VIDEO_SUFFIXES:
        return None
    from .bag import describe_bag

    try:
        info = describe_bag(path)
    except RecordingError:
        return None
    return InspectResult(path, info=info) if info.streams["rgb"] is None else None


__all__ = ["BAG_FILE_SUFFIXES", "InspectResult", "expand", "inspect_recordings"]
