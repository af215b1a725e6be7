"""report.html's per-person timelines and its tables, on the small known run and on a
real run over a simulated bag."""

from __future__ import annotations

import json
import re
import shutil
import xml.etree.ElementTree as ET

import pytest

from readtheroom.evaluation.report import build_report
from readtheroom.evaluation.report_markdown import markdown_html
from readtheroom.evaluation.rundir import load_run
from readtheroom.evaluation.timeline import (
    FAR_M,
    LANE_H,
    LEFT,
    MAX_DISTANCE_M,
    NEAR_M,
    RIGHT,
    WIDTH,
    episode_svg,
)
from test_review_fixture import build_run

SVG = "{http://www.w3.org/2000/svg}"


def _svg(markup: str) -> ET.Element:
    return ET.fromstring(
        markup.replace('<svg class="tl"', f'<svg xmlns="{SVG[1:-1]}" class="tl"', 1)
    )


def test_lanes_marks_and_seek_targets(tmp_path):
    run = load_run(build_run(tmp_path))
    root = _svg(episode_svg(run, "ep1"))
    # ep1: one tracked person (track 1) with two gaze triggers at 2 s and 4 s
    assert len(root.findall(f".//{SVG}rect[@class='lane']")) == 1
    seeks = [e for e in root.iter() if e.get("data-key")]
    keys = {e.get("data-key") for e in seeks}
    assert keys == {"ep1/g1", "ep1/g2"}  # = the ids of the event cards of the report
    circles = {
        e.get("data-key"): float(e.get("cx", "nan")) for e in seeks if e.tag == f"{SVG}circle"
    }
    t_end = 6.0  # the last clip window ends at 6 s (g1: [0, 6))
    x = lambda t: LEFT + t / t_end * (WIDTH - LEFT - RIGHT)  # noqa: E731
    assert circles["ep1/g1"] == pytest.approx(x(4.0), abs=0.1)
    assert circles["ep1/g2"] == pytest.approx(x(2.0), abs=0.1)
    # a click seeks the clip to the trigger: t minus the clip's start (g1's clip: 0-6 s)
    g1 = next(e for e in seeks if e.get("data-key") == "ep1/g1" and e.tag == f"{SVG}circle")
    assert (float(g1.get("data-t", "")), float(g1.get("data-t0", ""))) == (4.0, 0.0)
    # the gate's distance lines
    assert root.find(f".//{SVG}line[@class='near']") is not None
    near = float(root.find(f".//{SVG}line[@class='near']").get("y1", ""))  # type: ignore[union-attr]
    far = float(root.find(f".//{SVG}line[@class='far']").get("y1", ""))  # type: ignore[union-attr]
    assert near - far == pytest.approx((FAR_M - NEAR_M) / MAX_DISTANCE_M * LANE_H, abs=0.1)


def test_report_holds_timelines_rounded_numbers_and_tables(tmp_path):
    root = build_run(tmp_path)
    (root / "stage1").mkdir()
    (root / "stage1" / "comparison.md").write_text(
        "# Stage I\n\n| detector | F1 |\n|---|---|\n| gbt | 0.80 |\n| distance | 0.41 |\n"
    )
    page = build_report(load_run(root))
    assert page.count('<svg class="tl"') == 2  # ep1, ep2
    assert "<th>detector</th><th>F1</th>" in page and "<td class=n>0.80</td>" in page
    assert "|---|" not in page
    # every seek target is a card on the page
    for key in set(re.findall(r'data-key="([^"]+)"', page)):
        assert f'class="card" id="{key}"' in page
    assert "t=4.00 s" in page and "uncertainty: 0.60" in page


def test_markdown_without_a_table_stays_text():
    assert markdown_html("| a | b |\n| 1 | 2 |") == "<p>| a | b |</p><p>| 1 | 2 |</p>"
    assert markdown_html("## Title\n\nplain <b>") == "<h4>Title</h4><p>plain &lt;b&gt;</p>"


def test_big_clips_are_linked_not_inlined(tmp_path):
    root = build_run(tmp_path)
    run = load_run(root)
    assert "data:video/mp4;base64," in build_report(run)  # 4 small clips: embedded
    big = next(root.glob("*/clips/*.mp4"))
    big.write_bytes(big.read_bytes() + b"\0" * 6_000_000)  # past the 5 MB default
    page = build_report(load_run(root))
    assert "data:video/mp4" not in page and "are linked relative to the run folder" in page


def test_timeline_of_a_real_run_draws_the_gaze_curve(sim_bags, sim_model, tmp_path):
    from readtheroom.cli.run import write_report
    from readtheroom.engine import EngineConfig
    from readtheroom.engine.run import run_many
    from readtheroom.formats import read_dataset, read_keypoints

    ds = read_dataset(sim_bags)
    ep = max((e for e in ds.episodes if "bag" in e.files), key=lambda e: len(e.people))
    cfg = EngineConfig(
        model_path=sim_model,
        keypoints_path=ds.path(ep, "keypoints"),
        vlm="heuristic",
        strategy="consistency",
    )
    out = tmp_path / "run"
    meta = {"dataset": str(sim_bags), "model": str(sim_model)}
    run_many([(ep.episode_id, ds.path(ep, "bag"), cfg)], out, meta=meta)
    page = write_report(out).read_text()  # the CLI writes the report after the run
    svg = _svg(re.search(r'<svg class="tl".*?</svg>', page, re.S).group(0))  # type: ignore[union-attr]
    tracks = set(read_keypoints(ds.path(ep, "keypoints"))["track_id"])
    lanes = svg.findall(f".//{SVG}rect[@class='lane']")
    assert len(lanes) == len(tracks) > 1
    assert len(svg.findall(f".//{SVG}polyline[@class='dist']")) == len(lanes)
    # a person seen too briefly for a full 2 s window has no gaze curve
    assert 1 <= len(svg.findall(f".//{SVG}polyline[@class='gaze']")) <= len(lanes)
    events = [
        json.loads(x) for x in (out / ep.episode_id / "events.jsonl").read_text().splitlines()
    ]
    marks = [e for e in svg.iter() if e.get("class") == "seek"]
    calls = [e for e in svg.iter() if e.get("class") == "seek call"]
    assert len(marks) == len(events) and {e["kind"] for e in events} == {"gaze", "proxemic"}
    assert len(calls) == len((out / ep.episode_id / "calls.jsonl").read_text().splitlines())
    # without the detector in run.json, the lane falls back to the trigger scores
    meta_path = out / "run.json"
    meta_path.write_text(json.dumps({"dataset": str(sim_bags)}))
    bare = build_report(load_run(out))
    assert 'polyline class="gaze"' not in bare and "only at triggers" in bare
    shutil.rmtree(out)
