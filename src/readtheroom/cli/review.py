"""``readtheroom review RUN_DIR [--port P]``: the expert review page on 127.0.0.1."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

HELP = "review a run's Stage II outputs in the browser (serves on 127.0.0.1 only)"


def register(sub: Any) -> None:
    parser: argparse.ArgumentParser = sub.add_parser(
        "review",
        help=HELP,
        description="Serve a page listing the run's events: clip, analyses, synthesis, action; "
        "the expert's verdicts are saved at once in RUN_DIR/verdicts.sqlite.",
    )
    parser.add_argument("run_dir", type=Path, help="the --out folder of `readtheroom run`")
    parser.add_argument("--port", type=int, default=8765, help="port (0: any free port)")
    parser.add_argument(
        "--annotate",
        type=Path,
        action="append",
        default=[],
        metavar="VIDEO",
        help="a browser-playable video (H.264 mp4) to annotate in 2 s intervals; repeatable",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from readtheroom.evaluation.review.server import ReviewServer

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
