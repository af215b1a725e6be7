"""``readtheroom run``: the whole pipeline over recordings."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from readtheroom.cli.reason import add_vlm_arguments, backend_options

if TYPE_CHECKING:
    from readtheroom.engine.config import EngineConfig


def add_engine_arguments(parser: argparse.ArgumentParser) -> None:
    """Options shared by ``run`` and ``ros2 run``."""
    parser.add_argument("--model", type=Path, required=True, help="gaze-shift detector (.skops)")
    pose = parser.add_mutually_exclusive_group()
    pose.add_argument("--pose", default=None, help="pose backend (default: mediapipe)")
    pose.add_argument("--keypoints", type=Path, default=None, help="precomputed keypoints Parquet")
    parser.add_argument("--vlm", default="heuristic", help="VLM backend (default: heuristic)")
    parser.add_argument("--vlm-model", default=None, help="model name for the VLM backend")
    add_vlm_arguments(parser)
    parser.add_argument("--strategy", default="consistency", help="consistency | critique | single")
    parser.add_argument("--prompts", default="paper", help="prompt set name or folder")
    parser.add_argument("--k", type=int, default=5, help="samples per analysis (paper: 5)")
    parser.add_argument("--temperature", type=float, default=0.7)
    parser.add_argument("--eta", type=float, default=0.4, help="deferral threshold on u_SC")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--blur-bystanders", action="store_true", help="blur faces of non-focal people in clips"
    )
    parser.add_argument("--policy", default="prompt", help="prompt | threshold | pomdp")
    parser.add_argument(
        "--gate", dest="gate_kind", default="preamble", help="preamble | voi | both"
    )
    parser.add_argument(
        "--decision-model",
        type=Path,
        default=None,
        help="decision_model.json from `eval policies` (calibration, sensor, transitions)",
    )


def config_from_args(args: Any) -> EngineConfig:
    from readtheroom.engine.config import EngineConfig

    # the same backend options as `reason` (its --model is our --vlm-model)
    as_reason = argparse.Namespace(**{**vars(args), "model": args.vlm_model})
    vlm_options = backend_options(as_reason)
    return EngineConfig(
        model_path=args.model,
        pose=args.pose or "mediapipe",
        keypoints_path=args.keypoints,
        vlm=args.vlm,
        vlm_options=vlm_options,
        strategy=args.strategy,
        prompts=args.prompts,
        k=args.k,
        temperature=args.temperature,
        eta=args.eta,
        seed=args.seed,
        blur_bystanders=args.blur_bystanders,
        policy=args.policy,
        gate_kind=args.gate_kind,
        decision_model_path=args.decision_model,
    )


def register(sub: Any) -> None:
    p = sub.add_parser("run", help="run the pipeline on a recording, a folder or a dataset")
    p.add_argument(
        "recording", type=Path, help="bag folder, video, folder of recordings, or dataset"
    )
    add_engine_arguments(p)
    p.add_argument("--out", type=Path, required=True, help="run directory")
    p.add_argument("--realtime", action="store_true", help="replay at the recorded rate")
    p.add_argument(
        "--split",
        default="test",
        help="dataset split to run (default: test; 'all' for every episode)",
    )
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)


def run(args: Any) -> int:
    from readtheroom.engine.run import run_many
    from readtheroom.engine.sources import plan_items

    config = config_from_args(args)
    from readtheroom.engine.engine import load_detector

    print(f"detector: {load_detector(config.model_path).describe()}")  # loaded once, cached
    split = None if args.split == "all" else args.split
    items = plan_items(args.recording, config, split=split, use_dataset_keypoints=args.pose is None)

    def report(name: str, message: str) -> None:
        print(f"readtheroom run: {name}: error: {message} (skipped)", file=sys.stderr)

    if len(items) == 1 and not (args.recording / "dataset.json").is_file():
        from readtheroom.engine.run import run_recording

        name, path, cfg = items[0]
        result = run_recording(
            path, cfg, args.out, realtime=args.realtime, progress=not args.no_progress
        )
        print(
            f"{name}: {result.frames} frames, {result.events} events "
            f"(gaze {result.calls['gaze']}, proxemic {result.calls['proxemic']}), "
            f"decisions {result.decisions}, {result.speed_x:.1f}x real time"
        )
        print(f"report: {args.out / 'report.html'}")
        return 0
    meta = {
        "strategy": config.strategy,
        "vlm": config.vlm,
        "policy": config.policy,
        "gate": config.gate_kind,
        "split": args.split,
    }
    if (args.recording / "dataset.json").is_file():
        meta["dataset"] = str(args.recording.resolve())
    batch = run_many(
        items,
        args.out,
        realtime=args.realtime,
        progress=not args.no_progress,
        on_error=report,
        meta=meta,
    )
    summary = batch.to_dict()
    print(
        f"{summary['recordings']} recordings ({len(batch.skipped)} resumed, {len(batch.failures)} failed): "
        f"calls {summary['calls']}, decisions {summary['decisions']}"
    )
    return 2 if batch.failures else 0
