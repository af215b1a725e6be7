"""``readtheroom keypoints RECORDING --pose NAME --out kp.parquet``."""

from __future__ import annotations

import argparse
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
    from readtheroom.cli.run import add_pose_argument, add_pose_width_argument
    from readtheroom.perception import DEFAULT_BACKEND

    parser: argparse.ArgumentParser = sub.add_parser(
        "keypoints",
        help=HELP,
        description="Run a pose backend over a bag or video; writes the keypoints Parquet "
        "schema of docs/formats.md (the one the simulator writes).",
        epilog=_options_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("recording", help="ROS bag (folder, .db3, .mcap, .bag) or video file")
    add_pose_argument(parser, default=DEFAULT_BACKEND)
    add_deprecated_alias(parser, "--backend", "--pose", "pose")
    add_pose_width_argument(parser)
    parser.add_argument("--out", required=True, help="output .parquet path")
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
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from readtheroom.cli.flags import parse_key_values
    from readtheroom.cli.run import pose_width
    from readtheroom.formats import write_keypoints
    from readtheroom.perception import POSE_BACKENDS, extract_keypoints

    options = parse_key_values(args.option, POSE_BACKENDS, args.pose, "--option")
    df = extract_keypoints(
        args.recording,
        args.pose,
        progress=not args.no_progress,
        start_s=args.start,
        end_s=args.end,
        width_px=pose_width(args.pose_width),
        **options,
    )
    meta = {
        "fps": df.attrs.get("fps"),
        "width_px": df.attrs.get("width_px"),
        "height_px": df.attrs.get("height_px"),
        "source": args.pose,
        "pose_width_px": df.attrs.get("pose_width_px"),
    }
    write_keypoints(args.out, df, metadata=meta)
    tracks = df["track_id"].nunique() if len(df) else 0
    print(
        f"{args.out}: {len(df)} rows, {tracks} track(s), {df.attrs.get('frames', 0)} frames "
        f"({args.pose})"
    )
    return 0
