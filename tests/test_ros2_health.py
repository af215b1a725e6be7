"""What /diagnostics reports, computed without ROS; and the launch file without launch."""

from __future__ import annotations

import pytest

from readtheroom.engine.ros2.health import ERROR, OK, WARN, Health, percentile
from readtheroom.errors import ConfigError
from readtheroom.records import Action, Decision, Intent


def _answer(k: int, latency_s: float | None, failed: bool = False) -> Decision:
    intent = None if failed else Intent.INTERACT
    return Decision(1.0, 1, Action.PROBE, "x", f"e{k}", intent, 0.1, latency_s)


def test_rates_latency_errors_and_dropped_frames() -> None:
    health = Health(window_s=5.0)
    assert health.report(0.0, fps=None, queue_depth=0).message == "waiting for the camera"
    stamps = [k / 15 for k in range(30) if k not in (10, 11, 20)]  # three frames lost
    for i, t in enumerate(stamps):
        health.on_frame(100.0 + i * 0.1, 1000.0 + t, 15.0)  # processed at 10 frames/s
    health.on_decision(Decision(0.0, 1, Action.PROBE, "default"))  # no VLM call behind it
    for k, latency in enumerate([1.0, 2.0, 3.0, 4.0]):
        health.on_decision(_answer(k, latency))
    health.on_decision(_answer(9, None, failed=True))
    report = health.report(100.0 + 26 * 0.1, fps=15.0, queue_depth=2, refused=1, bad=4)
    assert report.level == OK, report.message
    assert report.frame_rate_hz == pytest.approx(10.0)
    assert report.frames_processed == 27 and report.frames_dropped == 3
    assert (report.vlm_calls, report.vlm_errors) == (5, 1)
    assert report.vlm_error_rate == pytest.approx(0.2)
    assert report.vlm_latency_median_s == 2.5
    assert report.vlm_latency_p95_s == pytest.approx(3.85)
    values = dict(report.key_values())
    assert values["queue_depth"] == "2" and values["bad_messages"] == "4"
    assert values["frames_refused"] == "1" and values["vlm_latency_p95_s"] == "3.850"


def test_levels_say_what_is_wrong() -> None:
    slow = Health(window_s=5.0)
    for i in range(10):
        slow.on_frame(i * 0.5, i / 15, 15.0)  # 2 frames/s of a 15 fps camera
    assert slow.report(4.5, fps=15.0, queue_depth=0).level == WARN
    assert slow.report(60.0, fps=15.0, queue_depth=0).level == ERROR  # the camera stopped
    failing = Health()
    failing.on_frame(0.0, 0.0, 15.0)
    for k in range(4):
        failing.on_decision(_answer(k, None, failed=k > 0))
    report = failing.report(0.1, fps=15.0, queue_depth=0)
    assert report.level == WARN and report.message == "3 of 4 VLM calls failed"


def test_percentile_matches_numpy() -> None:
    import numpy as np

    values = [0.3, 0.1, 0.9, 0.5, 0.7, 0.2]
    for q in (0.0, 50.0, 95.0, 100.0):
        assert percentile(values, q) == pytest.approx(float(np.percentile(values, q)))


def test_launch_file_imports_without_launch_and_runs_the_node_command() -> None:
    from readtheroom.cli.main import build_parser
    from readtheroom.engine.ros2 import SAMPLE_PARAMS
    from readtheroom.engine.ros2.launch import generate_launch_description, node_command

    cmd = node_command(lifecycle=True)
    words = cmd[cmd.index("ros2") :]
    args = build_parser("ros2", full=False).parse_args(words)
    assert args.lifecycle and args.ros_args == ["--params-file", str(SAMPLE_PARAMS)]
    assert SAMPLE_PARAMS.is_file()
    try:
        import launch  # noqa: F401
    except ImportError:
        with pytest.raises(ConfigError, match="needs ROS 2's `launch` package"):
            generate_launch_description()
