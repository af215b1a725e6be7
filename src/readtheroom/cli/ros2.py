"""``readtheroom ros2 run`` (the node on live topics) and ``ros2 play`` (replay a bag).

Needs the ``ros2`` extra; rclpy is imported only when a subcommand runs, so the rest of
the command line works without it. See docs/ros2.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from readtheroom.cli.reason import VLM_OPTIONS, reasoner_options
from readtheroom.cli.run import add_engine_arguments
from readtheroom.errors import ConfigError

# readtheroom.engine.ros2.settings.NodeConfig's, spelled out: `readtheroom --help` imports
# no stage, and settings imports the recordings layer.
DEFAULT_RGB_TOPIC = "/zed/zed_node/rgb/image_rect_color/compressed"


HELP = "the ROS 2 node (needs the ros2 extra)"


def register(sub: Any) -> None:
    p = sub.add_parser("ros2", help=HELP)
    verbs = p.add_subparsers(dest="ros2_command", metavar="VERB", required=True)

    run = verbs.add_parser(
        "run",
        help="run the pipeline on live camera topics",
        description="Every flag is also a ROS parameter (docs/ros2.md): "
        "`--ros-args -p name:=value`, `--params-file FILE` and `-r from:=to` remaps "
        "go last and win over the flags.",
    )
    add_engine_arguments(run)  # a params file or -p detector:= overrides --detector
    run.add_argument(
        "--rgb-topic",
        default=DEFAULT_RGB_TOPIC,
        help="camera topic; CompressedImage when it ends in /compressed (default: %(default)s)",
    )
    fmt = run.add_mutually_exclusive_group()
    fmt.add_argument("--compressed", dest="rgb_compressed", action="store_const", const=True)
    fmt.add_argument("--raw", dest="rgb_compressed", action="store_const", const=False)
    run.add_argument(
        "--depth-topic", default="/zed/zed_node/depth/depth_registered", help="'' for none"
    )
    run.add_argument("--twist-topic", default="/cmd_vel", help="velocity commands; '' for none")
    run.add_argument("--decision-topic", default="/readtheroom/decision")
    run.add_argument("--image-topic", default="/readtheroom/annotated", help="'' for none")
    run.add_argument("--fps", type=float, default=None, help="camera rate (default: measured)")
    run.add_argument(
        "--reliable",
        action="store_true",
        help="subscribe RELIABLE with a deep queue (replays) instead of best effort",
    )
    run.add_argument("--out", type=Path, default=None, help="folder for clips/ and decisions.jsonl")
    run.add_argument("--close-timeout", type=float, default=120.0, help="seconds to drain Stage II")
    run.add_argument(
        "--lifecycle",
        action="store_true",
        help="a managed node: waits unconfigured for configure / activate (docs/ros2.md)",
    )
    _add_ros_arguments(run)
    run.set_defaults(func=run_node)

    play = verbs.add_parser("play", help="replay a bag's camera, depth and cmd_vel topics")
    play.add_argument("bag", type=Path, help="ROS 2 bag folder (sqlite3 or MCAP)")
    play.add_argument(
        "--rate", type=float, default=1.0, help="x real time; 0 = as fast as possible"
    )
    play.add_argument("--topic", action="append", default=None, help="topic to play (repeatable)")
    _add_ros_arguments(play)
    play.set_defaults(func=play_bag)


def _add_ros_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--domain-id", type=int, default=None, help="ROS domain (default: ROS_DOMAIN_ID)"
    )
    parser.add_argument(
        "--localhost-only", action="store_true", help="keep DDS discovery on this machine"
    )
    parser.add_argument(
        "--ros-args",
        dest="ros_args",
        nargs=argparse.REMAINDER,
        default=[],
        metavar="ARG",
        help="the rest goes to ROS (rclpy.init): -p name:=value, --params-file FILE, "
        "-r from:=to, --log-level ...; must come last",
    )


def _ros_args(args: Any) -> list[str]:
    return ["--ros-args", *args.ros_args] if args.ros_args else []


def _setup_ros(args: Any) -> None:
    from readtheroom.engine.ros2.env import check_domain_id, restrict_discovery_to_localhost

    if args.domain_id is not None:
        check_domain_id(args.domain_id)
    if args.localhost_only:
        restrict_discovery_to_localhost()  # os.environ, read by the rmw at rclpy.init


def parameter_defaults(args: Any) -> dict[str, Any]:
    """The engine parameters' defaults from the flags (``-p`` and params files win)."""
    from readtheroom.cli.flags import chosen_options
    from readtheroom.stage2 import VLM_BACKENDS

    def text(path: Path | None) -> str:
        return "" if path is None else str(path)

    values: dict[str, Any] = {
        "out": text(args.out),
        "detector": text(args.detector),
        "keypoints": text(args.keypoints),
        "vlm": args.vlm,
        **reasoner_options(args),
        "cache": text(args.cache),
        "cache_mode": args.cache_mode,
        "blur_bystanders": args.blur_bystanders,
        "policy": args.policy,
        "gate": args.gate_kind,
        "decision_model": text(args.decision_model),
        "pose_width": args.pose_width,
        # a ROS parameter has no None: -1 stands for "the detector's grid"
        "pose_fps": -1.0 if args.pose_fps is None else float(args.pose_fps),
        # and for "the default body rate" (perception.head_pose.body_rate)
        "body_fps": -1.0 if args.body_fps is None else float(args.body_fps),
    }
    if args.pose is not None:
        values["pose"] = args.pose
    for name, value in chosen_options(args, VLM_BACKENDS, args.vlm, VLM_OPTIONS).items():
        values[f"vlm_options.{args.vlm}.{name}"] = value
    return values


def _check_flags(args: Any) -> None:
    """The files named by flags, before rclpy is even imported (the node checks the
    parameters' values again, whichever way they came)."""
    from readtheroom.stage1 import DETECTORS

    detector = args.detector
    if detector is not None and not (
        Path(detector).is_file() or str(detector) in DETECTORS.names()
    ):
        raise ConfigError(f"--detector {detector}: no such file; check the path")
    if args.keypoints is not None and not Path(args.keypoints).is_file():
        raise ConfigError(f"--keypoints {args.keypoints}: no such file; check the path")


def run_node(args: Any) -> int:
    _setup_ros(args)
    _check_flags(args)
    from readtheroom.engine.ros2.settings import NodeConfig
    from readtheroom.engine.ros2.spin import run_node as spin
    from readtheroom.engine.ros2.tuning import EngineFromParameters

    node_config = NodeConfig(
        rgb_topic=args.rgb_topic,
        rgb_compressed=args.rgb_compressed,
        depth_topic=args.depth_topic,
        twist_topic=args.twist_topic,
        decision_topic=args.decision_topic,
        image_topic=args.image_topic,
        fps=args.fps,
        reliable=args.reliable,
        queue_depth=100 if args.reliable else 5,
        close_timeout_s=args.close_timeout,
    )
    factory = EngineFromParameters(parameter_defaults(args))
    result = spin(
        factory,
        node_config,
        domain_id=args.domain_id,
        ros_args=_ros_args(args),
        lifecycle=args.lifecycle,
    )
    stats = result.stats
    topic = result.parameters.get("decision_topic", args.decision_topic)
    print(
        f"readtheroom ros2: {stats.frames_processed} frames, "
        f"{stats.decisions_published} decisions published on {topic}"
        + (f", {stats.bad_messages} bad messages skipped" if stats.bad_messages else "")
    )
    out = result.parameters.get("out")
    if out:
        from readtheroom.atomic import write_jsonl

        path = Path(out) / "decisions.jsonl"
        write_jsonl(path, (d.to_dict() for d in result.decisions))
        print(f"decisions: {path}")
    return 0


def play_bag(args: Any) -> int:
    _setup_ros(args)
    from readtheroom.engine.ros2.play import play_bag as play

    counts = play(
        args.bag,
        rate=args.rate,
        topics=args.topic,
        domain_id=args.domain_id,
        ros_args=_ros_args(args),
    )
    for topic, n in sorted(counts.items()):
        print(f"{topic}: {n} messages")
    if not counts:
        print(f"readtheroom ros2 play: {args.bag}: nothing to play", file=sys.stderr)
    return 0
