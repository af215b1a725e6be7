"""Live latency of the ROS 2 node: frame in -> Decision out (issue 19).

    .venv/bin/python -m bench.bench_ros2_latency [--episodes 3] [--seed 0]

A simulated episode's bag is played onto DDS at real time (15 fps, ``play_bag`` in a
thread, its own context), the node (the real engine: precomputed keypoints, the
training-free ``geometric`` detector, the heuristic VLM, self-consistency K=5) runs in
this process with its default best-effort subscriptions, and a listener in the same
process stamps, on one clock, when each camera frame and each decision arrives. A
decision's "frame in" is the frame that made it possible: for the default Probe of a new
person, the frame it is stamped with; for a Stage II decision, the frame that completed
its clip (the engine launches Stage II then: ``decisions.layer.clip_complete``). The
latency includes the clip's encoding and the VLM call for Stage II decisions. Decisions
drained at the end (not live) are not counted. CPU per frame: the process's CPU time
while the episode plays (node, player thread, listener, DDS, the Stage II loop) and the
spinning thread's alone (the node's callbacks and the listener's), over frames processed.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from bench.common import machine

FPS = 15.0


def percentile(values: list[float], q: float) -> float:
    from readtheroom.engine.ros2.health import percentile as pct

    return pct(values, q)


def run_episode(bag: Path, keypoints: Path, out: Path, domain_id: int) -> dict[str, Any]:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import CompressedImage, Image
    from std_msgs.msg import String

    from readtheroom.engine.ros2.convert import stamp_s
    from readtheroom.engine.ros2.node import NodeConfig, ReadTheRoomNode
    from readtheroom.engine.ros2.play import BagSource, play_bag
    from readtheroom.engine.ros2.spin import init_context
    from readtheroom.engine.ros2.tuning import EngineFromParameters

    with BagSource(bag) as source:
        topics = source.topics
    rgb_topic = next(t for t in topics if "rgb" in t)
    compressed = topics[rgb_topic].endswith("CompressedImage")
    ros_args = ["--ros-args", "--disable-external-lib-logs"]
    context = init_context(domain_id, ros_args)
    factory = EngineFromParameters(
        {
            "detector": "geometric",
            "keypoints": str(keypoints),
            "vlm": "heuristic",
            "out": str(out),
            "cache_mode": "off",
        }
    )
    # the camera rate given: the engine is built before the first frame (no start-up wait)
    config = NodeConfig(rgb_topic=rgb_topic, rgb_compressed=compressed, image_topic="", fps=FPS)
    node = ReadTheRoomNode(factory, config, context=context)
    listener = rclpy.create_node("bench_listener", context=context)
    frames: dict[float, float] = {}  # header stamp -> arrival (perf_counter)
    decisions: list[tuple[float, dict[str, Any]]] = []
    listener.create_subscription(
        CompressedImage if compressed else Image,
        rgb_topic,
        lambda m: frames.setdefault(stamp_s(m.header.stamp), time.perf_counter()),
        qos_profile_sensor_data,
    )
    listener.create_subscription(
        String,
        config.decision_topic,
        lambda m: decisions.append((time.perf_counter(), json.loads(m.data))),
        100,
    )
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node.node)
    executor.add_node(listener)
    done = threading.Event()

    def play() -> None:
        try:
            play_bag(bag, rate=1.0, domain_id=domain_id, ros_args=ros_args, wait_s=10.0)
        finally:
            done.set()

    player = threading.Thread(target=play, daemon=True)
    cpu0_s, spin0_s = time.process_time(), time.thread_time()
    player.start()
    try:
        while not done.is_set():
            executor.spin_once(timeout_sec=0.05)
        end = time.monotonic() + 2.0  # the last frames and answers in flight
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        live = list(decisions)
        # this thread spins the node (decode, pose source, Stage I, publishing) and the
        # listener; the process adds the player thread, DDS and the Stage II loop
        cpu = {"process_s": time.process_time() - cpu0_s, "spin_s": time.thread_time() - spin0_s}
        node.finish()
    finally:
        executor.remove_node(node.node)
        executor.remove_node(listener)
        node.destroy()
        listener.destroy_node()
        executor.shutdown()
        context.try_shutdown()
        player.join(timeout=10)
    got = latencies(frames, live, 1.0 / (node.stats.fps or FPS))
    return {**got, **cpu, "processed": node.stats.frames_processed}


def latencies(
    frames: dict[float, float], decisions: list[tuple[float, dict[str, Any]]], period_s: float
) -> dict[str, Any]:
    stamps = sorted(frames)
    rows = []
    for arrived, d in decisions:
        stamp = d["stamp_s"]
        if d["event_id"] is None:  # the default Probe: the frame it is stamped with
            due = [t for t in stamps if abs(t - stamp) < 1e-4]
        else:  # Stage II: the frame that completed its clip [start, end)
            due = [t for t in stamps if t >= stamp - period_s - 1e-4]
        if due:
            rows.append({"stage2": d["event_id"] is not None, "s": arrived - frames[due[0]]})
    return {"rows": rows, "frames": len(stamps)}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    from readtheroom.engine.ros2.env import restrict_discovery_to_localhost
    from readtheroom.formats import read_dataset
    from readtheroom.sim import simulate

    restrict_discovery_to_localhost()
    domain_id = 30 + os.getpid() % 60
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        os.environ["ROS_LOG_DIR"] = str(root / "ros_log")
        simulate(root / "cafe", episodes=args.episodes, seed=args.seed, jobs=1)
        ds = read_dataset(root / "cafe")
        rows: list[dict[str, Any]] = []
        frames = processed = 0
        recorded_s = cpu_process_s = cpu_spin_s = 0.0
        load_start = os.getloadavg()
        for ep in ds.episodes:
            got = run_episode(
                ds.path(ep, "bag"), ds.path(ep, "keypoints"), root / ep.episode_id, domain_id
            )
            rows += got["rows"]
            frames += got["frames"]
            processed += got["processed"]
            cpu_process_s += got["process_s"]
            cpu_spin_s += got["spin_s"]
            recorded_s += ep.duration_s
    all_s = [r["s"] for r in rows]
    stage2 = [r["s"] for r in rows if r["stage2"]]
    probe = [r["s"] for r in rows if not r["stage2"]]

    def summary(xs: list[float]) -> dict[str, Any]:
        if not xs:
            return {"n": 0}
        return {
            "n": len(xs),
            "median_ms": round(1000 * statistics.median(xs), 1),
            "p95_ms": round(1000 * percentile(xs, 95.0), 1),
            "max_ms": round(1000 * max(xs), 1),
        }

    print(
        json.dumps(
            {
                "machine": machine(),
                "load_avg_start": load_start,
                "load_avg_end": os.getloadavg(),
                "episodes": args.episodes,
                "recorded_s": round(recorded_s, 1),
                "frames_received": frames,
                "frames_processed": processed,
                "cpu_ms_per_frame_process": round(1000 * cpu_process_s / max(processed, 1), 2),
                "cpu_ms_per_frame_spin_thread": round(1000 * cpu_spin_s / max(processed, 1), 2),
                "all": summary(all_s),
                "stage2": summary(stage2),
                "default_probe": summary(probe),
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
