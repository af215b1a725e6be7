"""``readtheroom keypoints RECORDING --pose NAME --out kp.parquet``; ``readtheroom keypoints
DATASET``: every episode of a dataset that has no keypoints yet, beside its recording;
``readtheroom keypoints FOLDER_OR_DATASET --out DIR [--executor ray]``: one file each."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

HELP = "track people with COCO-17 keypoints and distance into a keypoints Parquet file"


def _options_epilog() -> str:
    """Every pose backend's ``--option`` keys, from the registry."""
    from readtheroom.options import option_specs
    from readtheroom.perception import POSE_BACKENDS

    lines = ["pose backends and their --option KEY=VALUE:"]
    for plugin in POSE_BACKENDS:
        extra = f" (pip install 'readtheroom[{plugin.extra}]')" if plugin.extra else ""
        lines.append(f"  {plugin.name}{extra}")
        for spec in option_specs(plugin.options) if plugin.options else ():
            lines.append(f"    {spec.describe()}: {spec.help}")
    return "\n".join(lines)


def register(sub: Any) -> None:
    from readtheroom.cli.flags import add_deprecated_alias
    from readtheroom.cli.run import (
        add_body_fps_argument,
        add_pose_argument,
        add_pose_width_argument,
    )
    from readtheroom.perception import DEFAULT_BACKEND

    parser: argparse.ArgumentParser = sub.add_parser(
        "keypoints",
        help=HELP,
        description="Run a pose backend over a bag or video; writes the keypoints Parquet "
        "schema of docs/formats.md (the one the simulator writes).",
        epilog=_options_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "recording",
        help="ROS bag (folder, .db3, .mcap, .bag) or video file; a dataset folder (with "
        "dataset.json) without --out: each episode without keypoints, written beside its "
        "recording; a folder of recordings or a dataset with --out DIR: one NAME.parquet each",
    )
    add_pose_argument(parser, default=DEFAULT_BACKEND)
    add_deprecated_alias(parser, "--backend", "--pose", "pose")
    add_pose_width_argument(parser)
    add_head_pose_argument(parser)
    add_body_fps_argument(parser)
    parser.add_argument(
        "--out", help="output .parquet path (required for one recording); a folder for many"
    )
    parser.add_argument("--start", type=float, default=None, metavar="S", help="start time, s")
    parser.add_argument("--end", type=float, default=None, metavar="S", help="end time, s")
    parser.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="backend option, repeatable (e.g. path=kp.parquet for precomputed, "
        "weights=yolo11n-pose.pt for ultralytics, detect_every=3 for mediapipe; all below)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--force",
        action="store_true",
        help="over many recordings or a dataset: make every file again, even those that exist",
    )
    from readtheroom.cli.executor import add_executor_arguments

    add_executor_arguments(parser)
    parser.set_defaults(func=run)


def add_head_pose_argument(parser: argparse.ArgumentParser) -> None:
    """``--head-pose NAME|none`` (eval realdata's flag name), the default being the one
    ``run`` and ``detect`` use for the pose backend (perception.head_pose)."""
    from readtheroom.perception.head_pose import DEFAULT_ESTIMATORS, HEAD_POSE_ESTIMATORS

    defaults = ", ".join(f"{pose}: {est}" for pose, est in DEFAULT_ESTIMATORS.items())
    parser.add_argument(
        "--head-pose",
        choices=[*(p.name for p in HEAD_POSE_ESTIMATORS), "none"],
        default=None,
        help="head-pose stream on each head crop (yaw/pitch/roll columns); default: the one "
        f"run and detect add for the pose backend ({defaults}; none for the others)",
    )


def head_pose_of(args: argparse.Namespace) -> str | None:
    from readtheroom.perception.head_pose import default_estimator

    if args.head_pose is None:
        return default_estimator(args.pose)
    return None if args.head_pose == "none" else str(args.head_pose)


def run(args: argparse.Namespace) -> int:
    from readtheroom.cli.flags import parse_key_values
    from readtheroom.cli.run import body_fps, pose_width
    from readtheroom.errors import ConfigError
    from readtheroom.formats import write_keypoints
    from readtheroom.formats.manifest import MANIFEST
    from readtheroom.perception import POSE_BACKENDS, extract_keypoints
    from readtheroom.perception.head_pose import body_rate, estimator_identity

    options = parse_key_values(args.option, POSE_BACKENDS, args.pose, "--option")
    # many recordings: the working width and body rate travel with the backend's options
    # (and are part of what made each file, so a changed --pose-width remakes them; the
    # body rate resolved, so a changed default does too)
    estimator = head_pose_of(args)
    each = {
        **options,
        "width_px": pose_width(args.pose_width),
        "head_pose": estimator,
        "body_fps": body_rate(estimator, body_fps(args.body_fps)),
    }
    if args.out is None and (Path(args.recording) / MANIFEST).is_file():
        return _dataset(args, each)
    many = _many(Path(args.recording))
    if many is not None:
        if args.out is None:
            raise ConfigError(f"keypoints {args.recording}: pass --out DIR for many recordings")
        return _run_many(args, many, each)
    if args.out is None:
        raise ConfigError(f"keypoints {args.recording}: pass --out KP.parquet")
    df = extract_keypoints(
        args.recording,
        args.pose,
        progress=not args.no_progress,
        start_s=args.start,
        end_s=args.end,
        width_px=pose_width(args.pose_width),
        head_pose=each["head_pose"],
        body_fps=each["body_fps"],
        **options,
    )
    meta = {
        "fps": df.attrs.get("fps"),
        "width_px": df.attrs.get("width_px"),
        "height_px": df.attrs.get("height_px"),
        "source": args.pose,
        "pose_width_px": df.attrs.get("pose_width_px"),
        "head_pose": estimator_identity(each["head_pose"]),
    }
    write_keypoints(args.out, df, metadata=meta)
    tracks = df["track_id"].nunique() if len(df) else 0
    print(
        f"{args.out}: {len(df)} rows, {tracks} track(s), {df.attrs.get('frames', 0)} frames "
        f"({args.pose}{body_note(df)}{head_pose_note(df, each['head_pose'])})"
    )
    return 0


def body_note(df: Any) -> str:
    """``, body at 3 Hz``: the whole body's rate the keypoints were made with."""
    rate = df.attrs.get("body_fps")
    return "" if rate is None else f", body {_body_hz(rate)}"


def _body_hz(rate: float) -> str:
    return f"at {rate:g} Hz" if rate else "on every frame"


def head_pose_note(df: Any, estimator: str | None) -> str:
    """``, head pose facemesh on 80% of rows``: how much of the table carries the stream."""
    from readtheroom.formats.keypoints import rows_with_head_pose

    if estimator is None:
        return ", no head pose"
    return f", head pose {estimator} on {rows_with_head_pose(df)}/{len(df)} rows"


def _dataset(args: argparse.Namespace, options: dict[str, Any]) -> int:
    from readtheroom.perception.dataset_keypoints import dataset_keypoints

    if args.start is not None or args.end is not None:
        from readtheroom.errors import ConfigError

        raise ConfigError(
            f"keypoints {args.recording}: a dataset's keypoints cover whole recordings; "
            "drop --start and --end"
        )
    done = dataset_keypoints(
        args.recording, args.pose, force=args.force, progress=not args.no_progress, **options
    )
    for ep in done:
        what = "kept (--force recomputes)" if ep.kept else f"{ep.rows} rows, {ep.tracks} track(s)"
        if ep.kept_body_fps is not None:
            made, asked = _body_hz(ep.kept_body_fps), _body_hz(options["body_fps"])
            what = f"kept, made with the body {made}, not {asked} (--force remakes it)"
        print(f"{ep.episode_id}: {ep.path}: {what}")
    print(f"next: readtheroom review --annotate {args.recording}")
    return 0


def _many(target: Path) -> list[tuple[str, Path]] | None:
    """``(name, recording)`` of a dataset or a folder of recordings; None for one recording."""
    from readtheroom.formats.manifest import MANIFEST, read_dataset
    from readtheroom.recordings import is_recording

    if (target / MANIFEST).is_file():
        ds = read_dataset(target)
        return [(ep.episode_id, ds.path(ep, "bag")) for ep in ds.episodes if "bag" in ep.files]
    if target.is_dir() and not is_recording(target):
        found = sorted(p for p in target.iterdir() if is_recording(p))
        return [(p.stem if p.is_file() else p.name, p) for p in found] or None
    return None


def _run_many(args: argparse.Namespace, items: list[tuple[str, Path]], options: Any) -> int:
    from readtheroom.cli.executor import executor_from_args
    from readtheroom.perception.batch import keypoints_many

    executor = executor_from_args(args)
    try:
        batch = keypoints_many(
            items, Path(args.out), args.pose, options, executor=executor, force=args.force
        )
    finally:
        executor.close()
    for name, message in batch.failures.items():
        print(f"readtheroom keypoints: {name}: error: {message} (skipped)", file=sys.stderr)
    print(
        f"{len(items)} recordings ({len(batch.done)} done, {len(batch.skipped)} resumed, "
        f"{len(batch.failures)} failed) into {args.out}/ ({args.pose})"
    )
    return 2 if batch.failures else 0
