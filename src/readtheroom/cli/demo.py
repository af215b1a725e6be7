"""``readtheroom demo``: what ``make demo`` runs."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    p = sub.add_parser("demo", help="simulate, train, run and evaluate on the embedded defaults")
    p.add_argument("--out", type=Path, default=Path("demo_out"), help="output folder")
    p.add_argument("--episodes", type=int, default=40, help="episodes in the simulated café")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--strategy", default="consistency")
    p.set_defaults(func=run)


def run(args: Any) -> int:
    from readtheroom.demo import DemoConfig, run_demo

    run_demo(
        DemoConfig(out=args.out, episodes=args.episodes, seed=args.seed, strategy=args.strategy)
    )
    return 0
