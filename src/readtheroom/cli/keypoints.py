"""``readtheroom keypoints RECORDING --backend NAME --out kp.parquet``."""

from __future__ import annotations

import argparse
from typing import Any

from readtheroom.errors import ConfigError

# Named here rather than imported: the perception package (scipy, mediapipe glue) loads
# only when the command runs, so `readtheroom --help` stays quick.
DEFAULT_BACKEND = "mediapipe"
BACKENDS = "mediapipe, precomputed, rtmlib, ultralytics, zed"


def register(sub: Any) -> None:
    parser: argparse.ArgumentParser = sub.add_parser(
        "keypoints",
        help="track people with COCO-17 keypoints and distance into a keypoints Parquet file",
        description="Run a pose backend over a bag or video; writes the keypoints Parquet "
        "schema of docs/formats.md (the one the simulator writes).",
    )
    parser.add_argument("recording", help="ROS bag (folder, .db3, .mcap, .bag) or video file")
    parser.add_argument(
        "--backend",
        default=DEFAULT_BACKEND,
        help=f"pose backend: {BACKENDS} (default: {DEFAULT_BACKEND})",
    )
    parser.add_argument("--out", required=True, help="output .parquet path")
    parser.add_argument("--start", type=float, default=None, metavar="S", help="start time, s")
    parser.add_argument("--end", type=float, default=None, metavar="S", help="end time, s")
    parser.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="backend option, repeatable (e.g. path=kp.parquet for precomputed, "
        "weights=yolo11n-pose.pt for ultralytics, detect_every=3 for mediapipe)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def _value(text: str) -> object:
    lowered = text.lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


def parse_options(items: list[str]) -> dict[str, object]:
    options: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--option {item!r}: expected KEY=VALUE, e.g. detect_every=3")
        options[key.strip().replace("-", "_")] = _value(value.strip())
    return options


def run(args: argparse.Namespace) -> int:
    from readtheroom.formats import write_keypoints
    from readtheroom.perception import extract_keypoints

    options = parse_options(args.option)
    df = extract_keypoints(
        args.recording,
        args.backend,
        progress=not args.no_progress,
        start_s=args.start,
        end_s=args.end,
        **options,
    )
    meta = {
        "fps": df.attrs.get("fps"),
        "width_px": df.attrs.get("width_px"),
        "height_px": df.attrs.get("height_px"),
        "source": args.backend,
    }
    write_keypoints(args.out, df, metadata=meta)
    tracks = df["track_id"].nunique() if len(df) else 0
    print(
        f"{args.out}: {len(df)} rows, {tracks} track(s), {df.attrs.get('frames', 0)} frames "
        f"({args.backend})"
    )
    return 0
