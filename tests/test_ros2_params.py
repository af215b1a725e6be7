"""The node's settings as ROS parameters, with real rclpy: a params file, ``--ros-args``
overrides and remaps, and run-time changes through ``set_parameters``."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from tests.test_ros2_node import ROS_ERROR, ros_isolated  # noqa: F401  (the fixture)

from readtheroom.errors import ConfigError

pytestmark = [
    pytest.mark.ros2,
    pytest.mark.skipif(bool(ROS_ERROR), reason=ROS_ERROR or "ok"),
]

YAML = """\
/**:
  ros__parameters:
    rgb_topic: /camera/image_raw
    depth_topic: ""
    fps: 12.0
    vlm: heuristic
    temperature: 0.4
    trigger:
      threshold: 0.65
      near_m: 1.0
    vlm_options:
      heuristic:
        model: keypoint-cues-v1
"""


class FakeEngine:
    """Records how it was built; retuning needs only the attributes it sets."""

    def __init__(self, config: Any, fps: float) -> None:
        from types import SimpleNamespace

        self.config, self.fps = config, fps
        self.trigger = SimpleNamespace(config=config.trigger)
        self.decider = SimpleNamespace(far_m=config.trigger.far_m)
        self.reasoner = SimpleNamespace(temperature=config.temperature, eta=config.eta)

    def process_frame(self, frame: Any) -> list[Any]:
        return []

    def annotate(self, frame: Any) -> Any:
        return frame.rgb

    def close(self, timeout_s: float = 0.0) -> list[Any]:
        return []


@pytest.fixture
def make_node(ros_isolated: int) -> Iterator[Any]:  # noqa: F811
    """``make_node(*ros_args, **flag_defaults)`` -> (node, factory); torn down after."""
    from readtheroom.engine.ros2.node import ReadTheRoomNode
    from readtheroom.engine.ros2.spin import init_context
    from readtheroom.engine.ros2.tuning import EngineFromParameters

    made: list[tuple[Any, Any]] = []

    def make(*ros_args: str, **defaults: Any) -> tuple[Any, Any]:
        context = init_context(
            ros_isolated, ["--ros-args", "--disable-external-lib-logs", *ros_args]
        )
        factory = EngineFromParameters({"detector": "geometric", **defaults}, build=FakeEngine)
        try:
            node = ReadTheRoomNode(factory, context=context)
        except BaseException:
            context.try_shutdown()
            raise
        made.append((node, context))
        return node, factory

    yield make
    for node, context in made:
        node.destroy()
        context.try_shutdown()


def test_parameters_come_from_a_params_file(make_node: Any, tmp_path: Path) -> None:
    params = tmp_path / "params.yaml"
    params.write_text(YAML)
    node, factory = make_node("--params-file", str(params))
    assert node.config.rgb_topic == "/camera/image_raw"
    assert node.config.depth_topic == ""
    assert node.config.fps == 12.0 and not node.config.compressed
    config = factory.config
    assert config.temperature == 0.4
    assert config.trigger.threshold == 0.65 and config.trigger.near_m == 1.0
    assert config.trigger.far_m == 4.0  # not in the file: the declared default
    assert config.vlm_options == {"model": "keypoint-cues-v1"}
    assert node._engine.fps == 12.0  # a given rate starts the engine at once


def test_the_shipped_params_file_is_the_declared_defaults(make_node: Any) -> None:
    from readtheroom.engine.ros2 import SAMPLE_PARAMS

    node, factory = make_node("--params-file", str(SAMPLE_PARAMS), detector="geometric")
    _, plain = make_node()
    assert factory.config == plain.config
    assert node.config.rgb_topic.endswith("/compressed")


def test_ros_args_override_the_flags_and_remap_topics(make_node: Any) -> None:
    node, factory = make_node(
        "-p", "eta:=0.5", "-p", "rgb_format:=raw", "-p", "k:=3", "-r", "/cmd_vel:=/robot/cmd_vel",
        eta=0.2, k=7, temperature=0.9,
    )  # fmt: skip
    assert factory.config.eta == 0.5 and factory.config.k == 3  # -p wins over a flag
    assert factory.config.temperature == 0.9  # the flag, where no -p is given
    assert not node.config.compressed
    topics = {sub.topic_name for sub in node.node.subscriptions}
    assert "/robot/cmd_vel" in topics and "/cmd_vel" not in topics


def test_pose_working_size_and_rate_are_parameters(make_node: Any) -> None:
    _node, factory = make_node("-p", "pose_width:=320", "-p", "pose_fps:=0.0")
    assert factory.config.pose_width_px == 320 and factory.config.pose_fps == 0.0
    _node, factory = make_node()  # the defaults: 640 px, the detector's grid
    assert factory.config.pose_width_px == 640 and factory.config.pose_fps is None
    assert factory.config.pose_rate_fps == factory.config.trigger.fps


def test_bad_parameter_values_are_one_line_errors(make_node: Any) -> None:
    with pytest.raises(ConfigError, match=r"parameter rgb_format='png': choose one of auto"):
        make_node("-p", "rgb_format:=png")
    with pytest.raises(ConfigError, match=r"parameter eta: .*float \(0 \.\. 1\)"):
        make_node("-p", "eta:=1.5")
    with pytest.raises(ConfigError, match=r"detector nowhere.skops: no such file"):
        make_node("-p", "detector:=nowhere.skops")
    with pytest.raises(ConfigError, match=r"-p detector:=: .*Couldn't parse parameter override"):
        make_node("-p", "detector:=")  # not even YAML: rcl refuses it at init
    with pytest.raises(ConfigError, match=r"^no detector: pass --detector FILE or -p detector"):
        make_node("-p", "detector:=''")


def test_the_keypoint_source_is_a_parameter(make_node: Any) -> None:
    from tests.test_ros2_node import missing_messages

    from readtheroom.engine.ros2.hri_bodies import LiveHriBodies

    node, _ = make_node()
    assert node.config.keypoints == "pose" and node._live_pose is None
    with pytest.raises(ConfigError, match=r"^keypoint_source zed: set zed_topic"):
        make_node("-p", "keypoint_source:=zed")
    with pytest.raises(ConfigError, match=r"keypoint_source='ros4hri': choose one of auto"):
        make_node("-p", "keypoint_source:=ros4hri")
    if missing_messages("hri_msgs/IdsList", "hri_msgs/Skeleton2D"):
        return  # the ROS4HRI source needs the built messages (test_ros2_hri_live skips)
    node, _ = make_node("-p", "keypoint_source:=hri")
    assert isinstance(node._live_pose, LiveHriBodies)
    assert "/humans/bodies/tracked" in {s.topic_name for s in node.node.subscriptions}


def test_safe_parameters_change_while_the_node_runs(make_node: Any) -> None:
    from rclpy.parameter import Parameter

    node, factory = make_node("-p", "fps:=15.0")
    engine = node._engine
    results = node.node.set_parameters(
        [
            Parameter("trigger.threshold", value=0.8),
            Parameter("trigger.far_m", value=3.0),
            Parameter("eta", value=0.1),
            Parameter("temperature", value=0.2),
        ]
    )
    assert all(r.successful for r in results), [r.reason for r in results]
    assert engine.trigger.config.threshold == 0.8 and engine.config.trigger.threshold == 0.8
    assert engine.decider.far_m == 3.0
    assert (engine.reasoner.eta, engine.reasoner.temperature) == (0.1, 0.2)
    assert factory.config.eta == 0.1  # an engine built later gets the new values too
    # What would break the running engine is refused, and nothing changes.
    (read_only,) = node.node.set_parameters([Parameter("k", value=2)])
    assert not read_only.successful and "read-only" in read_only.reason
    (inverted,) = node.node.set_parameters([Parameter("trigger.near_m", value=3.5)])
    assert not inverted.successful and "near_m" in inverted.reason
    assert engine.trigger.config.near_m == 1.2
    assert node.node.get_parameter("trigger.near_m").value == 1.2


def test_the_real_engine_takes_a_retuned_config(tmp_path: Path) -> None:
    """apply_to_engine on an Engine: the trigger, the reasoner and the decision layer."""
    from readtheroom.engine import Engine, EngineConfig
    from readtheroom.engine.ros2.tuning import apply_to_engine, retuned

    engine = Engine(
        EngineConfig(model_path=Path("geometric"), vlm="heuristic"), 15.0, pose=object()
    )  # type: ignore[arg-type]
    try:
        config = retuned(
            engine.config, {"trigger.threshold": 0.9, "eta": 0.05, "trigger.far_m": 3.0}
        )
        apply_to_engine(engine, config)
        assert engine.trigger.config.threshold == 0.9
        assert engine.reasoner.eta == 0.05  # type: ignore[attr-defined]
        assert engine.decider.far_m == 3.0
        with pytest.raises(ConfigError, match="read at start-up only"):
            retuned(engine.config, {"k": 3})
    finally:
        engine.close(timeout_s=1.0)


def test_ros_args_are_split_off_before_argparse() -> None:
    from readtheroom.cli.main import build_parser
    from readtheroom.cli.ros2 import _ros_args, parameter_defaults

    args = build_parser("ros2", full=False).parse_args(
        ["ros2", "run", "--vlm", "heuristic", "--eta", "0.2", "--ros-args", "-p", "k:=3",
         "--params-file", "p.yaml", "-r", "/a:=/b"]
    )  # fmt: skip
    assert str(args.detector) == "geometric"  # the default; a params file may name another
    assert _ros_args(args) == [
        "--ros-args",
        "-p",
        "k:=3",
        "--params-file",
        "p.yaml",
        "-r",
        "/a:=/b",
    ]
    defaults = parameter_defaults(args)
    assert defaults["detector"] == "geometric"
    assert defaults["eta"] == 0.2 and defaults["vlm"] == "heuristic" and "pose" not in defaults
