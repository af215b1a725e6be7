"""``readtheroom review RUN_DIR [--port P]``: the expert review page on 127.0.0.1;
``readtheroom review --annotate DATASET``: the annotate page over a dataset's episodes."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

HELP = "review a run's Stage II outputs, or annotate a dataset, in the browser (127.0.0.1 only)"


def register(sub: Any) -> None:
    parser: argparse.ArgumentParser = sub.add_parser(
        "review",
        help=HELP,
        description="Serve a page listing the run's events: clip, analyses, synthesis, action; "
        "the expert's verdicts are saved at once in RUN_DIR/verdicts.sqlite. Given a dataset "
        "folder (`review --annotate DATASET`), serve the annotate page instead: each episode's "
        "tracks boxed on the video, labelled by keyboard into DATASET/annotations.csv.",
    )
    parser.add_argument(
        "run_dir",
        type=Path,
        nargs="?",
        help="the --out folder of `readtheroom run`, or a dataset folder (dataset.json)",
    )
    parser.add_argument("--port", type=int, default=8765, help="port (0: any free port)")
    parser.add_argument(
        "--annotate",
        type=Path,
        action="append",
        default=[],
        metavar="VIDEO",
        help="a recording to annotate (bags and non-H.264 videos are converted once); "
        "repeatable; or, alone, a dataset folder: its episodes, per track",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from readtheroom.errors import ConfigError
    from readtheroom.evaluation.review.dataset import is_dataset_folder
    from readtheroom.evaluation.review.server import ReviewServer

    if args.run_dir is None:
        if len(args.annotate) != 1 or not is_dataset_folder(args.annotate[0]):
            raise ConfigError(
                "review: give a RUN_DIR (the --out folder of `readtheroom run`), or "
                "--annotate DATASET (a folder with dataset.json)"
            )
        args.run_dir, args.annotate = args.annotate[0], []
    if any(is_dataset_folder(p) for p in args.annotate):
        raise ConfigError(
            "review: annotate a dataset on its own: readtheroom review --annotate DATASET"
        )
    if is_dataset_folder(args.run_dir):
        return _annotate_dataset(args)
    if args.annotate:
        # bags and non-H.264 videos are converted once (kept in RUN_DIR/annotate/)
        print(f"preparing {len(args.annotate)} recording(s) for annotation...", flush=True)
    server = ReviewServer(args.run_dir, args.port, args.annotate)
    print(f"reviewing {server.app.root} at {server.url}  (Ctrl-C to stop)", flush=True)
    try:
        server.serve_forever()
    finally:
        server.close()
    return 0


def _annotate_dataset(args: argparse.Namespace) -> int:
    from readtheroom.evaluation.review.server import ReviewServer

    print(f"preparing the episodes of {args.run_dir} for annotation...", flush=True)
    server = ReviewServer(args.run_dir, args.port)
    ds = server.app.dataset
    assert ds is not None
    if missing := ds.without_keypoints():
        print(
            f"{len(missing)} episode(s) have no keypoints, so no boxes to pick people by: "
            f"run `readtheroom keypoints {args.run_dir}` first",
            flush=True,
        )
    if ds.elsewhere:
        print(f"{len(ds.elsewhere)} episode(s) name their own annotations file; not offered")
    print(
        f"annotating {len(ds.episodes)} episode(s) at {server.url}; labels go to "
        f"{ds.csv_path}  (Ctrl-C to stop)",
        flush=True,
    )
    try:
        server.serve_forever()
    finally:
        server.close()
    return 0
