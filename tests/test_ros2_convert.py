"""The ROS-free half of the node: stamp pairing, the frame clock, message fields, JSON."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from readtheroom.engine.ros2.convert import (
    FrameClock,
    StampPairer,
    decision_json,
    image_fields,
    stamp_s,
)
from readtheroom.engine.ros2.env import check_domain_id, restrict_discovery_to_localhost
from readtheroom.errors import ConfigError
from readtheroom.records import Action, Decision, Intent

PERIOD = 1.0 / 15.0


def _feed(
    pairer: StampPairer[str, str], events: list[tuple[str, float]]
) -> list[tuple[str, str | None]]:
    out = []
    for kind, t in events:
        name = f"{kind}{round(t / PERIOD)}"
        pairs = pairer.add_rgb(t, name) if kind == "rgb" else pairer.add_depth(t, name)
        out += [(p.rgb, p.depth) for p in pairs]
    return out + [(p.rgb, p.depth) for p in pairer.flush()]


def test_same_stamps_pair_exactly_whichever_arrives_first() -> None:
    events = []
    for k in range(6):
        t = 100.0 + k * PERIOD
        events += [("rgb", t), ("depth", t)] if k % 2 else [("depth", t), ("rgb", t)]
    pairs = _feed(StampPairer(), events)
    assert pairs == [(f"rgb{k + 1500}", f"depth{k + 1500}") for k in range(6)]


def test_slow_depth_serves_the_frames_until_the_next_one() -> None:
    # The simulator's layout: depth on every third frame, written after its RGB.
    events = []
    for k in range(7):
        events.append(("rgb", k * PERIOD))
        if k % 3 == 0:
            events.append(("depth", k * PERIOD))
    pairs = _feed(StampPairer(), events)
    assert [d for _, d in pairs] == ["depth0"] * 3 + ["depth3"] * 3 + ["depth6"]
    assert [r for r, _ in pairs] == [f"rgb{k}" for k in range(7)]


def test_a_frame_waits_for_depth_then_gives_up() -> None:
    pairer: StampPairer[str, str] = StampPairer(max_wait_s=0.3)
    assert pairer.add_rgb(0.0, "a") == []  # depth may still come
    assert pairer.add_rgb(0.2, "b") == []
    released = pairer.add_rgb(0.31, "c")  # 0.31 s past "a": stop waiting for it
    assert [(p.rgb, p.depth) for p in released] == [("a", None)]
    late = pairer.add_depth(0.19, "d")  # final for b (stamped after 0.2 - half period)
    assert [(p.rgb, p.depth) for p in late] == [("b", "d")]


def test_depth_older_than_max_age_is_not_used() -> None:
    pairer: StampPairer[str, str] = StampPairer(max_age_s=1.0)
    pairer.add_depth(0.0, "d0")
    assert [p.depth for p in pairer.add_rgb(0.0, "r0")] == ["d0"]
    assert pairer.add_rgb(0.9, "r1") == []  # a newer depth may still come
    assert [(p.rgb, p.depth) for p in pairer.add_rgb(1.25, "r2")] == [("r1", "d0")]
    assert [(p.rgb, p.depth) for p in pairer.flush()] == [("r2", None)]  # 1.25 s old


def test_queues_stay_bounded_when_depth_never_comes() -> None:
    pairer: StampPairer[int, str] = StampPairer(max_pending=8, max_wait_s=1e9)
    out = []
    for k in range(100):
        out += pairer.add_rgb(k * PERIOD, k)
    assert len(pairer._rgb) <= 8
    assert [p.rgb for p in out] == list(range(len(out)))


def test_without_depth_every_frame_goes_out_at_once() -> None:
    pairer: StampPairer[str, str] = StampPairer(use_depth=False)
    assert [(p.rgb, p.depth) for p in pairer.add_rgb(1.0, "a")] == [("a", None)]
    assert pairer.add_depth(1.0, "d") == []


def test_frame_clock_counts_from_the_first_stamp_and_refuses_going_back() -> None:
    clock = FrameClock()
    assert clock.tick(50.0) == (0, 0.0)
    assert clock.tick(50.5) == (1, 0.5)
    assert clock.tick(50.5) is None
    assert clock.tick(49.0) is None
    assert clock.tick(51.0) == (2, 1.0)
    assert clock.t0_s == 50.0


def test_stamp_and_image_fields() -> None:
    assert stamp_s(SimpleNamespace(sec=3, nanosec=250_000_000)) == pytest.approx(3.25)
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    fields = image_fields(rgb)
    assert (fields["height"], fields["width"], fields["encoding"], fields["step"]) == (
        2,
        3,
        "rgb8",
        9,
    )
    assert bytes(fields["data"]) == rgb.tobytes()
    with pytest.raises(ValueError, match="HxWx3 uint8"):
        image_fields(np.zeros((2, 3), np.uint8))


def test_decision_json_adds_the_ros_time() -> None:
    d = Decision(
        t_s=2.5,
        track_id=7,
        action=Action.APPROACH,
        why="waved",
        event_id="e1",
        intent=Intent.INTERACT,
        uncertainty=0.2,
        latency_s=0.01,
    )
    payload = json.loads(decision_json(d, 1000.0))
    assert payload == {**d.to_dict(), "stamp_s": 1002.5}
    assert json.loads(decision_json(d, None))["stamp_s"] is None


def test_env_helpers() -> None:
    env: dict[str, str] = {}
    restrict_discovery_to_localhost(env)
    assert env == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    env = {"ROS_DISTRO": "humble"}
    restrict_discovery_to_localhost(env)
    assert env["ROS_LOCALHOST_ONLY"] == "1"
    assert check_domain_id(42) == 42
    with pytest.raises(ConfigError, match=r"0\.\.101"):
        check_domain_id(250)


def test_import_errors_name_the_extra_or_the_cause(monkeypatch: pytest.MonkeyPatch) -> None:
    import builtins
    import sys

    from readtheroom.engine.ros2.env import import_rclpy
    from readtheroom.errors import MissingExtraError

    monkeypatch.setitem(sys.modules, "rclpy", None)  # as if the extra were not installed
    with pytest.raises(MissingExtraError, match=r"readtheroom\[ros2\]"):
        import_rclpy()

    real_import = builtins.__import__

    def broken(name: str, *args: object, **kwargs: object) -> object:
        if name == "rclpy":
            raise ImportError("librcl_action.so: cannot open shared object file: No such file")
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "rclpy")
    monkeypatch.setattr(builtins, "__import__", broken)
    with pytest.raises(ConfigError, match=r"libraries do not load.*without -S"):
        import_rclpy()


def test_cli_rejects_a_bad_domain_id(capsys: pytest.CaptureFixture[str]) -> None:
    from readtheroom.cli.main import main

    code = main(["ros2", "play", "nowhere", "--domain-id", "300"])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err == "readtheroom ros2: error: --domain-id 300 is out of range: use 0..101"


def test_cli_checks_the_model_before_waiting_for_frames(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from readtheroom.cli.main import main

    missing = tmp_path / "nope.skops"
    assert main(["ros2", "run", "--detector", str(missing)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"readtheroom ros2: error: --detector {missing}: no such file; check the path"
