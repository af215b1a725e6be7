"""``readtheroom ros2 run`` (the node on live topics) and ``ros2 play`` (replay a bag).

Needs the ``ros2`` extra; rclpy is imported only when a subcommand runs, so the rest of
the command line works without it. See docs/ros2.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

from readtheroom.cli.run import add_engine_arguments, config_from_args
from readtheroom.errors import ConfigError

# The defaults of readtheroom.engine.ros2.node.NodeConfig, without importing rclpy here.
DEFAULT_RGB_TOPIC = "/zed/zed_node/rgb/image_rect_color/compressed"

#: Events, outcomes and decisions the live engine keeps (its report is the topic).
LIVE_HISTORY = 1000


HELP = "the ROS 2 node (needs the ros2 extra)"


def register(sub: Any) -> None:
    p = sub.add_parser("ros2", help=HELP)
    verbs = p.add_subparsers(dest="ros2_command", metavar="VERB", required=True)

    run = verbs.add_parser("run", help="run the pipeline on live camera topics")
    add_engine_arguments(run)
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


def _setup_ros(args: Any) -> None:
    from readtheroom.engine.ros2.env import check_domain_id, restrict_discovery_to_localhost

    if args.domain_id is not None:
        check_domain_id(args.domain_id)
    if args.localhost_only:
        restrict_discovery_to_localhost()  # os.environ, read by the rmw at rclpy.init


def run_node(args: Any) -> int:
    _setup_ros(args)
    config = config_from_args(args)
    # The engine is built once the camera's rate is known; check its inputs before that.
    for flag, path in (("--detector", config.model_path), ("--keypoints", config.keypoints_path)):
        if path is not None and not Path(path).is_file():
            raise ConfigError(f"{flag} {path}: no such file; check the path")
    from readtheroom.engine import Engine
    from readtheroom.engine.ros2.node import NodeConfig
    from readtheroom.engine.ros2.node import run_node as spin

    config = dataclasses.replace(
        config,
        recording="ros2",
        clip_dir=None if args.out is None else args.out / "clips",
        history=LIVE_HISTORY,  # a robot runs for hours: the engine keeps only the recent past
    )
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
    result = spin(lambda fps: Engine(config, fps), node_config, domain_id=args.domain_id)
    stats = result.stats
    print(
        f"readtheroom ros2: {stats.frames_processed} frames, "
        f"{stats.decisions_published} decisions published on {args.decision_topic}"
        + (f", {stats.bad_messages} bad messages skipped" if stats.bad_messages else "")
    )
    if args.out is not None:
        from readtheroom.atomic import write_jsonl

        write_jsonl(args.out / "decisions.jsonl", (d.to_dict() for d in result.decisions))
        print(f"decisions: {args.out / 'decisions.jsonl'}")
    return 0


def play_bag(args: Any) -> int:
    _setup_ros(args)
    from readtheroom.engine.ros2.play import play_bag as play

    counts = play(args.bag, rate=args.rate, topics=args.topic, domain_id=args.domain_id)
    for topic, n in sorted(counts.items()):
        print(f"{topic}: {n} messages")
    if not counts:
        print(f"readtheroom ros2 play: {args.bag}: nothing to play", file=sys.stderr)
    return 0
