"""``readtheroom run``: the whole pipeline over recordings."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from readtheroom.cli.executor import (
    add_executor_arguments,
    executor_from_args,
    requests_per_min,
)
from readtheroom.cli.reason import VLM_OPTIONS, add_cache_mode_arguments, add_vlm_arguments

if TYPE_CHECKING:
    from readtheroom.engine.config import EngineConfig


HELP = "run the pipeline on a recording, a folder or a dataset"


def add_detector_argument(
    parser: argparse.ArgumentParser,
    *,
    default: str | None = None,
    required: bool | None = None,
    help: str = "gaze-shift detector: a file from `readtheroom train` (.skops), or a "
    "registered name (geometric: training-free)",
) -> None:
    """``--detector`` (``--model`` before it was renamed); required unless it has a
    default (or ``required=False``: ``ros2 run`` can take it from a params file)."""
    from readtheroom.cli.flags import add_renamed

    add_renamed(
        parser,
        "--detector",
        "--model",
        required=default is None if required is None else required,
        default=default,
        type=Path,
        metavar="DETECTOR",
        help=help,
    )


def add_pose_argument(parser: argparse.ArgumentParser | Any, *, default: str | None) -> None:
    from readtheroom.cli.flags import add_plugin_choice
    from readtheroom.perception import DEFAULT_BACKEND, POSE_BACKENDS

    add_plugin_choice(
        parser,
        "--pose",
        POSE_BACKENDS,
        default=default,
        what=f"pose backend (default: {DEFAULT_BACKEND})" if default is None else "pose backend",
    )


def add_pose_width_argument(
    parser: argparse.ArgumentParser | Any, default: int | None = None
) -> None:
    """``--pose-width``; ``default`` None is the engine's working width (640 px)."""
    from readtheroom.perception import DEFAULT_POSE_WIDTH_PX

    width = DEFAULT_POSE_WIDTH_PX if default is None else default
    what = "the detector's 640x360" if width == DEFAULT_POSE_WIDTH_PX else "the frame's own size"
    parser.add_argument(
        "--pose-width",
        type=int,
        default=width,
        metavar="PX",
        help="width pose runs at, aspect kept, never enlarged; keypoints stay in the frame's "
        f"pixels (default: %(default)s px, {what}; 0: the frame's own size)",
    )


def add_pose_fps_argument(parser: argparse.ArgumentParser | Any) -> None:
    parser.add_argument(
        "--pose-fps",
        type=float,
        default=None,
        metavar="HZ",
        help="read frames at about this rate, never below it: pose, the gate and the clips "
        "see only those (default: the detector's grid, 15 fps: every other frame of a 30 "
        "fps camera; 0: every frame; `ros2 run` gets every frame and runs pose at the rate)",
    )


def add_body_fps_argument(parser: argparse.ArgumentParser | Any) -> None:
    """``--body-fps HZ``, the same in every command that runs pose (perception.head_pose
    .body_rate: None is the default, resolved for the pose backend)."""
    from readtheroom.perception.head_led import DEFAULT_BODY_FPS

    default = (
        f"{DEFAULT_BODY_FPS:g} Hz where the face mesh carries the body (mediapipe), every "
        "pose frame with other backends"
        if DEFAULT_BODY_FPS
        else "0, the body on every pose frame"
    )
    parser.add_argument(
        "--body-fps",
        type=float,
        default=None,
        metavar="HZ",
        help="run the whole-body pose at about this rate only; between, each body moves "
        "with its face, found by the face mesh on every pose frame (default: "
        f"{default}; 0: every pose frame)",
    )


def add_engine_arguments(parser: argparse.ArgumentParser) -> None:
    """Options shared by ``run`` and ``ros2 run``."""
    from readtheroom.stage1.detectors import DEFAULT_DETECTOR

    add_detector_argument(
        parser,
        default=DEFAULT_DETECTOR,
        help="gaze-shift detector: a registered name (default %(default)s: training-free, "
        "the better one on real footage; docs/stage1.md) or a file from `readtheroom "
        "train` (.skops)",
    )
    pose = parser.add_mutually_exclusive_group()
    add_pose_argument(pose, default=None)
    pose.add_argument("--keypoints", type=Path, default=None, help="precomputed keypoints Parquet")
    add_pose_width_argument(parser)
    add_pose_fps_argument(parser)
    add_body_fps_argument(parser)
    add_vlm_arguments(parser)
    parser.add_argument(
        "--cache",
        type=Path,
        default=None,
        help="response cache (default OUT/cache.sqlite); one cache across strategies shares samples",
    )
    add_cache_mode_arguments(parser)
    parser.add_argument(
        "--blur-bystanders", action="store_true", help="blur faces of non-focal people in clips"
    )
    from readtheroom.cli.flags import add_plugin_choice
    from readtheroom.decisions import GATES, POLICIES

    add_plugin_choice(parser, "--policy", POLICIES, default="prompt", what="decision policy")
    add_plugin_choice(
        parser, "--gate", GATES, default="preamble", what="VLM gate", dest="gate_kind"
    )
    parser.add_argument(
        "--decision-model",
        type=Path,
        default=None,
        help="decision_model.json from `eval policies` (calibration, sensor, transitions)",
    )


def config_from_args(args: Any) -> EngineConfig:
    from readtheroom.cli.flags import chosen_options
    from readtheroom.decisions import GATES, POLICIES
    from readtheroom.engine.config import EngineConfig
    from readtheroom.perception import DEFAULT_BACKEND, POSE_BACKENDS
    from readtheroom.stage2 import STRATEGIES, VLM_BACKENDS

    # An unknown name fails now, in one line listing the known ones, not after perception.
    for registry, name in (
        (POSE_BACKENDS, args.pose or DEFAULT_BACKEND),
        (STRATEGIES, args.strategy),
        (POLICIES, args.policy),
        (GATES, args.gate_kind),
    ):
        registry.plugin(name)
    return EngineConfig(
        model_path=args.detector,
        pose=args.pose or DEFAULT_BACKEND,
        pose_width_px=pose_width(args.pose_width),
        pose_fps=pose_fps(args.pose_fps),
        body_fps=body_fps(args.body_fps),
        keypoints_path=args.keypoints,
        vlm=args.vlm,
        vlm_options=chosen_options(args, VLM_BACKENDS, args.vlm, VLM_OPTIONS),
        strategy=args.strategy,
        prompts=args.prompts,
        k=args.k,
        temperature=args.temperature,
        eta=args.eta,
        seed=args.seed,
        cache_path=args.cache,
        cache_mode=args.cache_mode,
        blur_bystanders=args.blur_bystanders,
        policy=args.policy,
        gate=args.gate_kind,
        decision_model_path=args.decision_model,
    )


def pose_width(value: int) -> int | None:
    """``--pose-width``: 0 is the frame's own size; a width below 16 px is refused."""
    if value and value < 16:
        from readtheroom.errors import ConfigError

        raise ConfigError(f"--pose-width {value}: use at least 16 px, or 0 for the frame's size")
    return value or None


def pose_fps(value: float | None) -> float | None:
    if value is not None and value < 0:
        from readtheroom.errors import ConfigError

        raise ConfigError(f"--pose-fps {value:g}: use a rate in Hz, or 0 for every frame")
    return value


def body_fps(value: float | None) -> float | None:
    """``--body-fps``: None is the default, 0 the body on every pose frame; a negative
    rate is refused."""
    if value is not None and value < 0:
        from readtheroom.errors import ConfigError

        raise ConfigError(f"--body-fps {value:g}: use a rate in Hz, or 0 for every pose frame")
    return value


def register(sub: Any) -> None:
    p = sub.add_parser("run", help=HELP)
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
    add_executor_arguments(p)
    p.add_argument(
        "--force",
        action="store_true",
        help="run afresh even where --out holds outputs made with other options",
    )
    p.set_defaults(func=run)


def write_report(run_dir: Path) -> Path:
    """report.html of a run directory (one recording's or a batch's)."""
    from readtheroom.evaluation.report import write_report as render
    from readtheroom.evaluation.rundir import load_run

    return render(load_run(run_dir))


def run(args: Any) -> int:
    from readtheroom.engine.run import RunStart, resume_or_run, run_many
    from readtheroom.engine.sources import plan_items
    from readtheroom.stage2.reasoner import check_backend

    config = config_from_args(args)
    check_backend(config.vlm, config.vlm_options)  # before perception: one line, exit 2
    executor = executor_from_args(args)  # a missing extra too
    from readtheroom.engine.engine import load_detector

    detector = load_detector(config.model_path)  # loaded once, cached
    print(f"detector: {detector.describe()}")
    split = None if args.split == "all" else args.split
    items = plan_items(args.recording, config, split=split, use_dataset_keypoints=args.pose is None)
    warn_head_pose_mismatch(detector, config)  # once the recordings are known to be there
    warn_body_rate_mismatch(detector, config)

    def report(name: str, message: str) -> None:
        print(f"readtheroom run: {name}: error: {message} (skipped)", file=sys.stderr)

    if len(items) == 1 and not (args.recording / "dataset.json").is_file():
        from readtheroom.cli.startup import startup_line

        name, path, cfg = items[0]

        def announce(start: RunStart) -> None:  # only once the run really starts
            line = startup_line(
                "run",
                path,
                pose=cfg.pose,
                detector=Path(cfg.model_path).name,
                keypoints=cfg.keypoints_path,
                reused=start.replayed_keypoints,
                body_fps=cfg.body_rate_fps,
                info=start.recording,
            )
            print(line, file=sys.stderr)

        from readtheroom.executors import local_budget

        with local_budget(requests_per_min(args)):  # one recording runs here, any executor
            result, resumed = resume_or_run(
                path,
                cfg,
                args.out,
                force=args.force,
                realtime=args.realtime,
                progress=not args.no_progress,
                on_start=announce,
            )
        write_report(args.out)
        how = " (resumed)" if resumed else " (keypoints reused)" if result.pose_reused else ""
        print(
            f"{name}{how}: {result.frames} frames, {result.events} events "
            f"(gaze {result.calls['gaze']}, proxemic {result.calls['proxemic']}), "
            f"decisions {format_counts(result.decisions)}, {result.speed_x:.2f}x real time"
        )
        print(f"report: {args.out / 'report.html'}")
        return every_call_failed([result], args.out)
    meta = {
        "strategy": config.strategy,
        "vlm": config.vlm,
        "policy": config.policy,
        "gate": config.gate,
        "split": args.split,
        # the detector: timelines and exports rescore with it (a registered name stays a name)
        "model": str(args.detector.resolve() if args.detector.is_file() else args.detector),
    }
    if (args.recording / "dataset.json").is_file():
        meta["dataset"] = str(args.recording.resolve())
    try:
        batch = run_many(
            items,
            args.out,
            realtime=args.realtime,
            progress=not args.no_progress,
            on_error=report,
            meta=meta,
            force=args.force,
            executor=executor,
        )
    finally:
        executor.close()
    summary = batch.to_dict()
    if not batch.results:  # nothing to report on: say so, not "is this the --out folder"
        print(
            f"readtheroom run: all {len(items)} recordings failed; "
            f"see {args.out / 'failures.json'}",
            file=sys.stderr,
        )
        return 2
    write_report(args.out)
    print(
        f"{len(items)} recordings ({len(batch.results) - len(batch.skipped)} done, "
        f"{len(batch.skipped)} resumed, {len(batch.failures)} failed): "
        f"calls {format_counts(summary['calls'])}, decisions {format_counts(summary['decisions'])}"
    )
    if batch.failures:
        print(
            f"readtheroom run: {len(batch.failures)} of {len(items)} recordings failed; "
            f"see {args.out / 'failures.json'}",
            file=sys.stderr,
        )
    return 2 if batch.failures else every_call_failed(batch.results, args.out)


def every_call_failed(results: Any, out: Path) -> int:
    """1 (and one line) when Stage II was called and every call failed: the decisions are
    all fallback Probes, which must not pass for a run that worked."""
    total = sum(r.calls.get("total", 0) for r in results)
    failed = sum(r.failed_calls for r in results)
    if not total or failed < total:
        return 0
    print(
        f"readtheroom run: every one of the {total} Stage II call(s) failed in the VLM backend "
        f"or its replies were unreadable (Probe by fallback; status 'failed' in "
        f"{out}/.../calls.jsonl); check the server and rerun (answers already cached are reused)",
        file=sys.stderr,
    )
    return 1


def format_counts(counts: Any) -> str:
    """``{'gaze': 25, 'proxemic': 3}`` as ``gaze 25, proxemic 3`` (a number stays as is)."""
    if not isinstance(counts, dict):
        return str(counts)
    return ", ".join(f"{k} {v}" for k, v in counts.items()) or "none"


def warn_head_pose_mismatch(detector: Any, config: Any) -> None:
    """One stderr line when the detector's training keypoints and this run's differ in
    the head-pose stream (``detect`` says the same)."""
    from readtheroom.cli.detect import warn_head_pose_mismatch as warn

    keypoints = None
    if config.keypoints_path is not None:
        from readtheroom.formats import read_keypoints

        keypoints = read_keypoints(config.keypoints_path)
    warn("run", detector, config.pose_backend, keypoints)


def warn_body_rate_mismatch(detector: Any, config: Any) -> None:
    """One stderr line when the detector was trained on keypoints made at another body
    rate than this run's (pose's, or the one its --keypoints file records)."""
    from readtheroom.cli.detect import warn_body_rate_mismatch as warn

    rate: Any = config.body_rate_fps
    if config.keypoints_path is not None:
        from readtheroom.formats.keypoints import read_keypoints_metadata

        rate = read_keypoints_metadata(config.keypoints_path).get("body_fps")
    warn("run", detector, rate)
