"""The README quickstart in a real browser, on a small folder of generated videos:
`dataset init` -> `keypoints` -> `review --annotate` (Debian's chromium, driven by Playwright,
labelling by keyboard only) -> `train` -> `eval stage1` -> `run`.

With READTHEROOM_SCREENSHOT=1 the annotate page is saved as docs/annotate.png.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from own_footage import own_folder, run_beside
from readtheroom.cli.main import main
from readtheroom.evaluation.review.server import ReviewServer
from readtheroom.formats import read_annotations, read_dataset
from test_review_browser import ARGS, CHROMIUM

pytestmark = pytest.mark.browser

DOCS_SCREENSHOT = Path(__file__).resolve().parents[1] / "docs" / "annotate.png"
NAMES = ("day1/a.mp4", "day1/b.mp4", "day2/c.mp4")


def _keys(page, *keys: str) -> None:
    for key in keys:
        page.keyboard.press(key)


def _saved(page, n: int) -> None:
    """Wait until the page has answered ``n`` label requests in all."""
    try:
        page.wait_for_function(f"window.__saves >= {n}", timeout=30_000)
    except Exception:
        got = page.evaluate("[window.__saves, document.getElementById('status').textContent]")
        raise AssertionError(f"waited for {n} label requests; page: {got}") from None


def _annotate_person_one(page, saves: int) -> int:
    """Label p1 of the open recording by keyboard: two gaze shifts (the second also a
    look-away), a proxemic entry with a request and the approach, and a quiet 2 s row."""
    page.wait_for_function("document.querySelectorAll('#ann-table tbody tr').length === 4")
    _keys(page, "Home", *["ArrowRight"] * 5, "i", "ArrowRight", "ArrowRight", "i")  # 2.5-3.5 s
    _saved(page, saves := saves + 1)
    _keys(page, "2")  # preamble gaze-shift
    _keys(page, *["ArrowRight"] * 4, "i", "ArrowRight", "ArrowRight", "i", "2")  # 5.5-6.5 s
    _keys(page, "w", "4")  # cue look-away
    _keys(page, "ArrowRight", "i", "ArrowRight", "i", "3")  # 7.0-7.5 s, proxemic-entry
    _keys(page, "e", "2", "r", "2")  # signal request, decision approach
    _keys(page, *["Shift+ArrowLeft"] * 3, "g", "q", "1")  # the 0-2 s grid row: preamble none
    _saved(page, saves := saves + 9)
    return saves


def _playwright() -> Any:
    """Playwright's sync API; the test is skipped where chromium or Playwright is missing."""
    if not CHROMIUM.is_file():
        pytest.skip("/usr/bin/chromium missing: `make test-browser` installs chromium")
    return pytest.importorskip("playwright.sync_api", reason="pip install 'readtheroom[browser]'")


@contextmanager
def _chromium(sync_api: Any, tmp_path: Path) -> Iterator[Any]:
    """A new page in a fresh headless chromium."""
    with sync_api.sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            str(tmp_path / "profile"), executable_path=str(CHROMIUM), args=ARGS, headless=True,
            viewport={"width": 1360, "height": 760}, bypass_csp=True,
        )  # fmt: skip
        try:
            yield ctx.new_page()
        finally:
            ctx.close()


def test_quickstart_from_a_folder_of_videos(tmp_path: Path) -> None:
    sync_api = _playwright()
    videos = own_folder(tmp_path, NAMES)
    pose = tmp_path / "pose.parquet"

    assert main(["dataset", "init", str(videos)]) == 0
    assert (
        main(
            [
                "keypoints",
                str(videos),
                "--pose",
                "precomputed",
                "--option",
                f"path={pose}",
                "--no-progress",
            ]
        )
        == 0
    )
    shot = (
        DOCS_SCREENSHOT
        if os.environ.get("READTHEROOM_SCREENSHOT") == "1"
        else tmp_path / "annotate.png"
    )

    with ReviewServer(videos, port=0) as srv, _chromium(sync_api, tmp_path) as page:
        # count the page's answered label requests, to wait on them
        page.add_init_script(
            "window.__saves = 0; const f = window.fetch; window.fetch = async (...a) => {"
            " const r = await f(...a); if ((a[1] || {}).method === 'POST') window.__saves++;"
            " return r; };"
        )
        page.goto(srv.url)
        page.wait_for_selector("body[data-ready='1']", timeout=15_000)
        assert page.is_hidden("#tab-review") and page.is_visible("#annotate-view")
        page.wait_for_function("document.getElementById('ann-overlay').dataset.boxes === '1,2'")
        assert page.text_content("#ann-tracks") == "p1p2"
        _keys(page, "]")  # pick track 2, then back
        assert page.input_value("#ann-person") == "2"
        assert page.text_content("#ann-tracks button.on") == "p2"
        _keys(page, "[")
        assert page.input_value("#ann-person") == "1"

        saves = _annotate_person_one(page, 0)
        # a stray interval at 4.0-4.5 s, deleted again
        _keys(page, "Home", *["ArrowRight"] * 8, "i", "ArrowRight", "i")
        _saved(page, saves := saves + 1)
        _keys(page, "x")
        _saved(page, saves := saves + 1)
        page.wait_for_function(
            "document.getElementById('status').textContent === 'deleted label day1_a p1 4.00–4.50 s'"
        )
        # the screenshot: the first gaze shift selected, p1 facing the camera at 3.5 s
        _keys(page, "Home", "j", "j")  # nothing selected: the first row, then the next
        page.wait_for_selector("#ann-table tr.sel[data-t0='2.5']")
        _keys(page, "ArrowRight", "ArrowRight")
        page.wait_for_function("document.getElementById('ann-overlay').dataset.boxes === '1,2'")
        assert page.text_content("#ann-time") == "3.50 s"
        page.screenshot(path=str(shot))
        for name in ("day1_b", "day2_c"):
            page.select_option("#ann-recording", name)
            page.wait_for_function(f"document.getElementById('ann-export').href.endsWith('{name}')")
            saves = _annotate_person_one(page, saves)
        _keys(page, "]", "g", "1")  # p2 of day2_c: a quiet 0-2 s row
        _saved(page, saves := saves + 1)
    assert shot.stat().st_size > 10_000

    ds = read_dataset(videos)
    assert {e.files["annotations"] for e in ds.episodes} == {"annotations.csv"}
    df = read_annotations(videos / "annotations.csv", {e.episode_id for e in ds.episodes})
    for episode in ("day1_a", "day1_b", "day2_c"):  # every key press landed, in order
        a = df[(df["episode_id"] == episode) & (df["person_id"] == 1)]
        assert list(zip(a["t_start_s"], a["t_end_s"], a["preamble"], strict=True)) == [
            (0.0, 2.0, "none"), (2.5, 3.5, "gaze-shift"), (5.5, 6.5, "gaze-shift"),
            (7.0, 7.5, "proxemic-entry"),
        ]  # fmt: skip
        assert a["cue"].tolist()[2] == "look-away" and a["signal"].tolist()[3] == "request"
        assert a["decision"].tolist() == ["probe", "probe", "probe", "approach"]
    assert len(df) == 3 * 4 + 1 and set(df["annotator"]) == {"a"}

    model = tmp_path / "model.skops"
    assert main(["train", str(videos), "--out", str(model), "--grid", "tiny", "--folds", "2"]) == 0
    metrics = json.loads(model.with_name("model.metrics.json").read_text())
    assert metrics
    assert (
        main(
            ["eval", "stage1", str(videos), "--detector", str(model), "--out", str(tmp_path / "e1")]
        )
        == 0
    )
    assert (
        main(
            [
                "run",
                str(videos),
                "--detector",
                str(model),
                "--out",
                str(tmp_path / "run"),
                "--no-progress",
            ]
        )
        == 0
    )
    # run goes over the test split: the day the detector did not learn from
    runs = sorted(p.name for p in (tmp_path / "run").iterdir() if (p / "events.jsonl").is_file())
    assert runs == ["day2_c"]
    calls = (tmp_path / "run" / "day2_c" / "calls.jsonl").read_text().splitlines()
    assert any(json.loads(c)["event"]["kind"] == "proxemic" for c in calls)  # p1 within 1.2 m


def test_a_recording_annotated_beside_its_run_shows_the_boxes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """`review RUN --annotate REC`: the boxes come from the keypoints the run kept."""
    sync_api = _playwright()
    video, run = run_beside(tmp_path, monkeypatch)
    with ReviewServer(run, port=0, annotate=[video]) as srv, _chromium(sync_api, tmp_path) as page:
        page.goto(srv.url)
        page.wait_for_selector("body[data-ready='1']", timeout=15_000)
        page.click("#tab-annotate")
        page.wait_for_function("document.getElementById('ann-overlay').dataset.boxes === '1,2'")
        assert page.input_value("#ann-recording") == "a"
        assert page.text_content("#ann-tracks") == "p1p2"
