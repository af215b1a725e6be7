"""The generated references stay in step with the declarations (no ROS needed)."""

from __future__ import annotations

from pathlib import Path

from readtheroom.engine.ros2.reference import (
    SAMPLE_PARAMS,
    TABLE_END,
    TABLE_START,
    all_specs,
    parameter_table,
    sample_yaml,
)

ROOT = Path(__file__).resolve().parents[1]


def test_docs_parameter_table_is_generated_from_the_declarations() -> None:
    doc = (ROOT / "docs" / "ros2.md").read_text()
    table = doc.split(TABLE_START + "\n", 1)[1].split(TABLE_END, 1)[0]
    assert table == parameter_table(), (
        "docs/ros2.md's parameter table is stale: run "
        "python -m readtheroom.engine.ros2.reference docs docs/ros2.md"
    )
    for spec in all_specs():  # one row each, ranges where declared
        assert f"| `{spec.name}` |" in table


def test_sample_params_file_is_generated_from_the_declarations() -> None:
    assert SAMPLE_PARAMS.read_text() == sample_yaml(), (
        "params.yaml is stale: run python -m readtheroom.engine.ros2.reference yaml "
        "src/readtheroom/engine/ros2/params.yaml"
    )


def test_table_rows_show_type_range_and_run_time() -> None:
    rows = {line.split("|")[1].strip(): line for line in parameter_table().splitlines()[2:]}
    assert rows["`trigger.threshold`"].startswith(
        "| `trigger.threshold` | float | `0.5` | 0 .. 1 | yes |"
    )
    assert "| int | `5` | 1 .. 50 |  |" in rows["`k`"]
    assert r"consistency \| critique \| single" in rows["`strategy`"]


def test_zed_msgs_definitions_match_the_recordings_typestore() -> None:
    from readtheroom.recordings import typestore as ts

    defs = {**ts._ZED_MSGS_COMMON, "zed_msgs/msg/Object": ts._ZED_OBJECT_CURRENT}
    for full, text in defs.items():
        path = ROOT / "msgs" / "zed_msgs" / "msg" / f"{full.split('/')[-1]}.msg"
        lines = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]
        assert "\n".join(lines) + "\n" == text.replace("zed_msgs/", ""), path
