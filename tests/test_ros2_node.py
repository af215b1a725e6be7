"""The ROS 2 node for real: a bag replayed over DDS into the node, in one process.

A player node publishes a recorded bag's messages (rclpy publishers, Fast DDS, the bag's
own CDR bytes), the node under test subscribes, runs an engine and publishes decisions
and annotated images, and a listener node collects them. One executor spins all three,
and the replay goes in lockstep (each message is delivered before the next is sent), so
the node sees every frame and the checks are exact. Isolated from other ROS traffic:
a domain id of its own and discovery restricted to localhost.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from readtheroom.records import Action, Decision, Frame, Intent, Twist

try:
    import rclpy
    from sensor_msgs.msg import Image
    from std_msgs.msg import String

    ROS_ERROR = ""
except ImportError as err:  # the ros2 extra is optional
    ROS_ERROR = f"rclpy not importable ({err}); install with pip install -e '.[ros2]'"

pytestmark = [
    pytest.mark.ros2,
    pytest.mark.skipif(bool(ROS_ERROR), reason=ROS_ERROR or "ok"),
]


def missing_messages(*types: str) -> str:
    """'' when every ``package/Type`` imports, else why not: a skip reason."""
    import importlib

    for msg_type in types:
        package, name = msg_type.split("/")
        try:
            getattr(importlib.import_module(f"{package}.msg"), name)
        except (ImportError, AttributeError) as err:
            return f"message packages not built ({err}); run `make msgs`"
    return ""


FPS = 15.0
N_FRAMES = 24
W, H = 64, 48


@pytest.fixture(scope="module")
def ros_isolated(tmp_path_factory: pytest.TempPathFactory) -> Iterator[int]:
    """A domain id for this test run, localhost-only discovery, logs under tmp."""
    from readtheroom.engine.ros2.env import restrict_discovery_to_localhost

    saved = dict(os.environ)
    restrict_discovery_to_localhost()
    os.environ["ROS_LOG_DIR"] = str(tmp_path_factory.mktemp("ros_log"))
    yield 20 + os.getpid() % 70
    os.environ.clear()
    os.environ.update(saved)


def _rgb(k: int) -> np.ndarray:
    rng = np.random.default_rng(k)
    return rng.integers(0, 256, (H, W, 3), dtype=np.uint8)


def _depth(k: int) -> np.ndarray:
    d = np.full((H // 2, W // 2), 1.0 + 0.1 * k, np.float32)
    d[0, :3] = np.nan  # holes survive the trip
    return d


def make_bag(path: Path, rgb_encoding: str) -> Path:
    """A small recording in the simulator's layout: RGB every frame, half-size depth on
    every third frame, a velocity command every frame."""
    from readtheroom.recordings.writer import BagWriter

    with BagWriter(path, rgb_encoding=rgb_encoding) as bag:
        for k in range(N_FRAMES):
            t = k / FPS
            bag.write_frame(t, _rgb(k), _depth(k) if k % 3 == 0 else None)
            bag.write_twist(t, Twist(linear_x_mps=0.01 * k))
    return path


class RecordingEngine:
    """Stand-in with the Engine's three methods: records frames, decides on a schedule.

    Track 1 gets Probe on its first frame and Approach at frame 10; track 2 (seen from
    frame 5) gets Leave when the stream closes, as a drained Stage II answer would. At
    frame 15 an answer for track 1 becomes ready in the background: only ``poll`` has it.
    """

    def __init__(self, fps: float) -> None:
        self.fps = fps
        self.frames: list[Frame] = []
        self.closed = False
        self.queued: list[Decision] = []

    def poll(self) -> list[Decision]:
        ready, self.queued = self.queued, []
        return ready

    def process_frame(self, frame: Frame) -> list[Decision]:
        self.frames.append(frame)
        out = []
        if frame.index == 0:
            out.append(Decision(frame.t_s, 1, Action.PROBE, "default: new person"))
        if frame.index == 5:
            out.append(Decision(frame.t_s, 2, Action.PROBE, "default: new person"))
        if frame.index == 10:
            out.append(
                Decision(
                    frame.t_s, 1, Action.APPROACH, "looked and waved", "e1", Intent.INTERACT, 0.2
                )
            )
        if frame.index == 15:
            self.queued.append(Decision(frame.t_s, 1, Action.LEAVE, "turned away", "e3"))
        return out

    def annotate(self, frame: Frame) -> np.ndarray:
        img = frame.rgb.copy()
        img[:4, :4] = (255, 0, 0)
        return img

    def close(self, timeout_s: float = 60.0) -> list[Decision]:
        self.closed = True
        last = self.frames[-1].t_s
        return [Decision(last, 2, Action.LEAVE, "walked past", "e2", Intent.NO_INTENT, 0.0)]


def spin_until(executor: Any, done: Callable[[], bool], what: str, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        executor.spin_once(timeout_sec=0.01)


def replay_into_node(
    bag: Path,
    domain_id: int,
    engine_factory: Any,
    extra_topics: tuple[str, ...] = (),
    listen: Callable[[Any], None] | None = None,
    wait_for: Callable[[], bool] | None = None,
    feeder: Any = None,
    **node_options: Any,
) -> dict:
    """Replay ``bag`` in lockstep into a ReadTheRoomNode; collect what it publishes.
    ``extra_topics`` are played too (the node's ``zed_topic``); ``listen(listener)`` adds
    subscriptions to the listener node, and the replay ends once ``wait_for()`` holds.
    ``feeder`` publishes what the bag lacks: ``attach(player_node, node)`` once, then
    ``before(message, spin)`` before each bag message goes out (``spin(done, what,
    timeout_s=10.0)`` spins until ``done()``), and ``matched()`` must hold before the replay starts."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data

    from readtheroom.engine.ros2.node import NodeConfig, ReadTheRoomNode
    from readtheroom.engine.ros2.play import BagPlayer, BagSource
    from readtheroom.engine.ros2.spin import init_context

    context = init_context(domain_id, ["--ros-args", "--disable-external-lib-logs"])
    executor = SingleThreadedExecutor(context=context)
    got: dict[str, Any] = {"decisions": [], "images": []}
    with BagSource(bag) as source:
        topics = list(source.topics)
    if node_options.get("depth_topic") == "":  # the node will not listen: do not play it
        topics = [t for t in topics if "depth" not in t]
    topics += extra_topics
    rgb_topic = next(t for t in topics if "rgb" in t)
    try:
        with BagSource(bag, topics) as source:
            config = NodeConfig(rgb_topic=rgb_topic, reliable=True, queue_depth=50, **node_options)
            node = ReadTheRoomNode(engine_factory, config, context=context)
            player_node = rclpy.create_node("test_player", context=context)
            listener = rclpy.create_node("test_listener", context=context)
            listener.create_subscription(
                String, config.decision_topic, lambda m: got["decisions"].append(m.data), 100
            )
            if config.image_topic:
                listener.create_subscription(
                    Image, config.image_topic, got["images"].append, qos_profile_sensor_data
                )
            if listen is not None:
                listen(listener)
            for n in (node.node, player_node, listener):
                executor.add_node(n)
            player = BagPlayer(player_node, source.topics)
            if feeder is not None:
                feeder.attach(player_node, node)
            listened = {sub.topic_name for sub in listener.subscriptions}

            def discovered() -> bool:  # every topic the listener wants is matched
                pubs = [p for p in node.node.publishers if p.topic_name in listened]
                fed = feeder is None or feeder.matched()
                return (
                    fed and player.matched() and all(p.get_subscription_count() > 0 for p in pubs)
                )

            spin_until(executor, discovered, "discovery")
            stats = node.stats
            for message in source:
                role = (
                    "rgb"
                    if message.topic == rgb_topic
                    else "zed"
                    if message.topic in extra_topics
                    else "depth"
                    if "depth" in message.topic
                    else "twist"
                )
                if feeder is not None:
                    feeder.before(message, lambda *a, **k: spin_until(executor, *a, **k))
                before = getattr(stats, f"{role}_received")
                player.publish(message)
                spin_until(
                    executor,
                    lambda r=role, b=before: getattr(stats, f"{r}_received") > b,
                    f"{message.topic} at {message.t_s:.3f} s",
                )
            # Answers that became ready between frames go out on the node's poll timer.
            spin_until(
                executor, lambda: not getattr(node._engine, "queued", None), "polled answers"
            )
            node.finish()
            n_expected = len(node.decisions)
            spin_until(executor, lambda: len(got["decisions"]) >= n_expected, "the decisions")
            if wait_for is not None:
                spin_until(executor, wait_for, "what the test listens for")
            got["node"] = node
            got["t0_s"] = node._clock.t0_s
            for n in (node.node, player_node, listener):
                executor.remove_node(n)
                n.destroy_node()
    finally:
        executor.shutdown()
        context.try_shutdown()
    return got


@pytest.mark.parametrize("rgb_encoding", ["jpeg", "bgr8"])
def test_node_sees_the_bag_as_the_offline_reader_does(
    tmp_path: Path, ros_isolated: int, rgb_encoding: str
) -> None:
    from readtheroom.recordings import open_recording

    bag = make_bag(tmp_path / "bag", rgb_encoding)
    engines: list[RecordingEngine] = []

    def factory(fps: float) -> RecordingEngine:
        engines.append(RecordingEngine(fps))
        return engines[-1]

    got = replay_into_node(bag, ros_isolated, factory)
    (engine,) = engines
    assert engine.fps == pytest.approx(FPS, rel=1e-3)  # measured from the stamps
    assert engine.closed
    with open_recording(bag) as rec:
        offline = list(rec.frames())
    assert len(engine.frames) == len(offline) == N_FRAMES
    for live, ref in zip(engine.frames, offline, strict=True):
        assert live.index == ref.index
        assert live.t_s == pytest.approx(ref.t_s, abs=1e-6)
        np.testing.assert_array_equal(live.rgb, ref.rgb)
        assert ref.depth_m is not None and live.depth_m is not None
        np.testing.assert_array_equal(live.depth_m, ref.depth_m)  # NaN == NaN here
    # Twist has no header: the node attaches the latest command received, so frames get
    # one once the first has arrived (offline pairs by log time; nothing reads it yet).
    speeds = [f.twist.linear_x_mps for f in engine.frames[1:] if f.twist is not None]
    assert len(speeds) == N_FRAMES - 1 and speeds == sorted(speeds)
    # Depth on every third frame, served to the two frames after it.
    assert [float(f.depth_m[5, 5]) for f in engine.frames] == pytest.approx(
        [1.0 + 0.1 * (3 * (k // 3)) for k in range(N_FRAMES)]
    )
    # Exact RGB for the lossless encoding (JPEG only matches the offline decode).
    if rgb_encoding == "bgr8":
        np.testing.assert_array_equal(engine.frames[7].rgb, _rgb(7))

    node = got["node"]
    assert node.stats.frames_processed == N_FRAMES
    assert node.stats.bad_messages == node.stats.frames_refused == 0
    published = [json.loads(s) for s in got["decisions"]]
    assert [(d["track_id"], d["action"]) for d in published] == [
        (1, "probe"),
        (2, "probe"),
        (1, "approach"),
        (1, "leave"),  # via poll, before the stream ended
        (2, "leave"),  # drained by close
    ]
    t0_s = got["t0_s"]
    assert t0_s == pytest.approx(1_700_000_000.0)  # the bag's header stamps
    for payload, decision in zip(published, node.decisions, strict=True):
        assert payload == {**decision.to_dict(), "stamp_s": pytest.approx(t0_s + decision.t_s)}
    assert published[2]["intent"] == "Interact" and published[2]["event_id"] == "e1"
    assert published[2]["t_s"] == pytest.approx(10 / FPS, abs=1e-6)

    images = got["images"]
    assert images, "no annotated image arrived"
    first = images[0]
    assert (first.encoding, first.height, first.width, first.step) == ("rgb8", H, W, 3 * W)
    img = np.frombuffer(bytes(first.data), np.uint8).reshape(H, W, 3)
    k = round((first.header.stamp.sec + first.header.stamp.nanosec * 1e-9 - t0_s) * FPS)
    np.testing.assert_array_equal(img[:4, :4], np.full((4, 4, 3), (255, 0, 0), np.uint8))
    np.testing.assert_array_equal(img[4:], offline[k].rgb[4:])


def test_node_without_depth_and_with_a_given_rate(tmp_path: Path, ros_isolated: int) -> None:
    bag = make_bag(tmp_path / "bag", "png")
    engines: list[RecordingEngine] = []

    def factory(fps: float) -> RecordingEngine:
        engines.append(RecordingEngine(fps))
        return engines[-1]

    got = replay_into_node(bag, ros_isolated, factory, depth_topic="", fps=12.5, image_topic="")
    (engine,) = engines
    assert engine.fps == 12.5
    assert len(engine.frames) == N_FRAMES
    assert all(f.depth_m is None for f in engine.frames)
    np.testing.assert_array_equal(engine.frames[3].rgb, _rgb(3))  # PNG is lossless
    assert got["images"] == []
    assert len(got["decisions"]) == 5


NODE_SCRIPT = """
import json, sys
import numpy as np
from readtheroom.engine.ros2.node import NodeConfig
from readtheroom.engine.ros2.spin import run_node
from readtheroom.records import Action, Decision

class CountingEngine:  # stand-in: one Probe per frame count milestone, a Leave when drained
    def __init__(self, fps):
        self.n = 0
    def process_frame(self, frame):
        self.n += 1
        return [Decision(frame.t_s, 1, Action.PROBE, "first frame")] if self.n == 1 else []
    def annotate(self, frame):
        return frame.rgb
    def close(self, timeout_s=60.0):
        return [Decision(0.0, 1, Action.LEAVE, f"drained after {self.n} frames")]

print("ready", flush=True)
run = run_node(CountingEngine, NodeConfig(rgb_topic=sys.argv[1], reliable=True, queue_depth=100),
               domain_id=int(sys.argv[2]), ros_args=["--ros-args", "--disable-external-lib-logs"])
print(json.dumps({"frames": run.stats.frames_processed,
                  "decisions": [d.to_dict() for d in run.decisions]}), flush=True)
"""


def test_ctrl_c_drains_and_exits_cleanly(tmp_path: Path, ros_isolated: int) -> None:
    """The node in its own process, the bag played over DDS, then Ctrl-C: the frames are
    processed, Stage II is drained and published, the process exits 0. (SIGTERM takes the
    same path; a second process start would cost another ~10 s of imports.)"""
    import signal
    import subprocess
    import sys

    from readtheroom.engine.ros2.play import BagSource, play_bag

    bag = make_bag(tmp_path / "bag", "jpeg")
    with BagSource(bag) as source:
        rgb_topic = next(t for t in source.topics if "rgb" in t)
    proc = subprocess.Popen(
        [sys.executable, "-c", NODE_SCRIPT, rgb_topic, str(ros_isolated)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        counts = play_bag(
            bag,
            rate=0,
            domain_id=ros_isolated,
            ros_args=["--ros-args", "--disable-external-lib-logs"],
            wait_s=15.0,
        )
        assert counts[rgb_topic] == N_FRAMES
        time.sleep(1.0)  # let the last frames reach the node
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    result = json.loads(out.strip().splitlines()[-1])
    assert result["frames"] == N_FRAMES
    assert [d["action"] for d in result["decisions"]] == ["probe", "leave"]
    assert result["decisions"][1]["why"] == f"drained after {N_FRAMES} frames"


@pytest.fixture(scope="module")
def sim_episode(sim_bags: Path) -> tuple[Path, Path]:
    """The shortest episode of the shared simulated deployment: its bag and keypoints."""
    from readtheroom.formats import read_dataset

    ds = read_dataset(sim_bags)
    ep = min(ds.episodes, key=lambda e: e.duration_s)
    return ds.path(ep, "bag"), ds.path(ep, "keypoints")


def test_node_gives_the_offline_engines_decisions(
    tmp_path: Path, ros_isolated: int, sim_episode: tuple[Path, Path], sim_model: Path
) -> None:
    """The real engine (precomputed keypoints, heuristic VLM) behind the node, fed a
    simulated bag over DDS, decides what the same engine decides reading the bag."""
    from readtheroom.engine import Engine, EngineConfig
    from readtheroom.recordings import open_recording

    bag, keypoints = sim_episode
    model = sim_model

    def config(name: str) -> EngineConfig:
        return EngineConfig(
            model_path=model,
            keypoints_path=keypoints,
            vlm="heuristic",
            strategy="consistency",
            clip_dir=tmp_path / name / "clips",
            cache_path=tmp_path / name / "cache.sqlite",
        )

    with open_recording(bag) as rec:
        fps = rec.fps
        offline_engine = Engine(config("offline"), fps)
        offline = []
        for frame in rec.frames():
            offline += offline_engine.process_frame(frame)
        offline += offline_engine.close()

    got = replay_into_node(bag, ros_isolated, lambda f: Engine(config("node"), f), fps=fps)

    def key(d: dict[str, Any]) -> tuple[Any, ...]:
        return (d["t_s"], d["track_id"], d["event_id"] or "")

    def comparable(d: dict[str, Any]) -> dict[str, Any]:
        return {k: v for k, v in d.items() if k not in ("latency_s", "stamp_s")}  # wall time

    published = sorted((comparable(json.loads(s)) for s in got["decisions"]), key=key)
    expected = sorted((comparable(d.to_dict()) for d in offline), key=key)
    assert any(d["event_id"] for d in expected), "the episode should reach Stage II"
    assert published == expected


def test_first_signal_asks_to_stop_and_a_second_abandons_the_drain() -> None:
    import signal

    from readtheroom.engine.ros2.spin import _Interrupts

    before = signal.getsignal(signal.SIGINT)
    interrupts = _Interrupts()
    interrupts.install()
    try:
        assert signal.getsignal(signal.SIGTERM) is interrupts
        interrupts(signal.SIGINT, None)  # the loop sees the flag and drains
        assert interrupts.requested
        with pytest.raises(KeyboardInterrupt):
            interrupts(signal.SIGTERM, None)
    finally:
        interrupts.restore()
    assert signal.getsignal(signal.SIGINT) is before
