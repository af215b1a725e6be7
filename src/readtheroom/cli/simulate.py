"""``readtheroom simulate``: write a simulated café dataset (bags, keypoints, annotations)."""

from __future__ import annotations

import argparse
from typing import Any

HELP = "simulate a café deployment: ROS 2 bags, keypoints, annotations, dataset.json"


def register(sub: Any) -> None:
    parser: argparse.ArgumentParser = sub.add_parser(
        "simulate",
        help=HELP,
        description="Simulate a café deployment in the shape of the paper's dataset. "
        "Deterministic for a seed; re-running resumes (complete episodes are kept).",
    )
    parser.add_argument("--out", required=True, help="dataset folder to write")
    parser.add_argument("--days", type=int, default=5, help="deployment days (default 5)")
    parser.add_argument("--episodes", type=int, default=106, help="approach episodes (default 106)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--storage", choices=("sqlite3", "mcap"), default="sqlite3", help="ROS 2 bag storage"
    )
    parser.add_argument(
        "--keypoints-only",
        action="store_true",
        help="skip rendering and bags (fast training datasets)",
    )
    parser.add_argument("--jobs", type=int, default=2, help="parallel worker processes")
    parser.add_argument(
        "--profile",
        choices=("paper", "hard"),
        default="paper",
        help="paper: calibrated for the paper's Stage I figures (default); hard: the pose "
        "noise measured on real footage and the hard negatives of real people "
        "(docs/simulator.md)",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from readtheroom.sim import simulate

    ds = simulate(
        args.out,
        days=args.days,
        episodes=args.episodes,
        seed=args.seed,
        storage=args.storage,
        keypoints_only=args.keypoints_only,
        jobs=args.jobs,
        profile=args.profile,
        progress=True,
    )
    n_test = len(ds.split("test"))
    print(
        f"{ds.root}: {len(ds.episodes)} episode{'' if len(ds.episodes) == 1 else 's'} "
        f"({len(ds.episodes) - n_test} train, {n_test} test) -> {ds.root / 'dataset.json'}"
    )
    return 0
