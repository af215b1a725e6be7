"""report.html's timelines in a real browser (Debian's chromium driven by Playwright): a
click on a trigger scrolls to its event card and plays its clip from the trigger."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from readtheroom.evaluation.report import write_report
from readtheroom.evaluation.rundir import load_run
from test_review_fixture import build_run, write_clip

pytestmark = pytest.mark.browser

CHROMIUM = Path("/usr/bin/chromium")
# docs/report_timeline.png is refreshed only on request (READTHEROOM_SCREENSHOT=1), as
# test_review_browser does with docs/review.png, so a test run never rewrites a tracked file
DOCS_SCREENSHOT = Path(__file__).resolve().parents[1] / "docs" / "report_timeline.png"


def test_clicking_a_trigger_plays_its_clip(tmp_path):
    if not CHROMIUM.is_file():
        pytest.skip("/usr/bin/chromium missing: `make test-browser` installs chromium")
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="pip install 'readtheroom[browser]'"
    )
    root = build_run(tmp_path)
    write_clip(root / "ep1" / "clips" / "g1.mp4", n_frames=90)  # the whole 6 s window
    page_path = write_report(load_run(root))
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(
            executable_path=str(CHROMIUM), args=["--no-sandbox", "--disable-gpu"], headless=True
        )
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.goto(page_path.as_uri())
            mark = page.locator('circle.seek[data-key="ep1/g1"]')
            assert mark.count() == 1
            seek_s = float(mark.get_attribute("data-t") or "nan") - float(
                mark.get_attribute("data-t0") or "nan"
            )
            mark.click()
            video = 'document.getElementById("ep1/g1").querySelector("video")'
            assert seek_s == 4.0  # g1 fired at 4 s; its clip starts at 0 s
            # seeked, not merely played from 0 (which would take 4 s to get there)
            page.wait_for_function(f"{video}.currentTime >= 3.99", timeout=2_000)
            assert not page.evaluate(f"{video}.paused")
            in_view = page.evaluate(
                'document.getElementById("ep1/g1").getBoundingClientRect().top < innerHeight'
            )
            assert in_view
            shot = (
                DOCS_SCREENSHOT
                if os.environ.get("READTHEROOM_SCREENSHOT") == "1"
                else tmp_path / "report_timeline.png"
            )
            page.evaluate("document.querySelector('svg.tl').scrollIntoView()")
            page.screenshot(path=str(shot))
            assert shot.stat().st_size > 10_000  # a rendered page, not an empty image
        finally:
            browser.close()
