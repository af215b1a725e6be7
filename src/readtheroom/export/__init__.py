"""Exports of a run to the tools robotics and HRI researchers already use (docs/export.md).

- ``mcap``: a ROS 2 MCAP for Foxglove, rqt_bag and ``ros2 bag`` (:mod:`.mcap`);
- ``rerun``: a Rerun ``.rrd`` recording, with the ``rerun`` extra (:mod:`.rerun`);
- ELAN ``.eaf`` exchange of the 2 s interval annotations (:mod:`.elan`).

Each target is a writer ``(EpisodeView, out) -> Exported`` registered by name in
:data:`EXPORTERS`; :func:`export_run` reads the run (:func:`.source.episode_view`) and calls one. This module
imports nothing heavy: the CLI builds its ``--to`` choices from the registry.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Protocol

from readtheroom.registry import Registry


class Exported(Protocol):
    """What a writer returns: the file written; ``str()`` is the line the CLI prints."""

    @property
    def path(self) -> Path: ...


# Each target module registers its writer (``@EXPORTERS.register("mcap")``); the
# registry imports the package's modules the first time a name is looked up.
EXPORTERS: Registry[Exported] = Registry("export target", discover="readtheroom.export")


def export_run(
    run_dir: str | os.PathLike[str],
    target: str,
    out: str | os.PathLike[str],
    *,
    episode: str | None = None,
    recording: str | os.PathLike[str] | None = None,
    keypoints: str | os.PathLike[str] | None = None,
    model: str | os.PathLike[str] | None = None,
) -> Exported:
    """Export one episode of the run at ``run_dir`` to ``out`` in the ``target`` format."""
    from readtheroom.export.source import episode_view

    writer = EXPORTERS.factory(target)  # an unknown target fails before reading the run
    view = episode_view(run_dir, episode, recording=recording, keypoints=keypoints, model=model)
    return writer(view, out)


__all__ = ["EXPORTERS", "Exported", "export_run"]
