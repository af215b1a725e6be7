"""The review page in a real browser: Debian's chromium driven by Playwright.

It opens the page, plays an H.264 clip with the keyboard, records verdicts with the
keyboard, reloads, finds them saved, annotates intervals, and saves docs/review.png.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from readtheroom.evaluation.review.server import ReviewServer
from readtheroom.evaluation.verdicts import VerdictStore
from test_review_fixture import build_run

pytestmark = pytest.mark.browser

CHROMIUM = Path("/usr/bin/chromium")
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-quic",
]
# docs/review.png is refreshed only on request (READTHEROOM_SCREENSHOT=1), so that a test
# run never rewrites a tracked file; otherwise the screenshot goes to a temporary folder.
DOCS_SCREENSHOT = Path(__file__).resolve().parents[1] / "docs" / "review.png"


@pytest.fixture
def browser_page(tmp_path):
    if not CHROMIUM.is_file():
        pytest.skip(
            "/usr/bin/chromium missing: `make test-browser` installs chromium chromium-driver"
        )
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="pip install 'readtheroom[browser]'"
    )
    root = build_run(tmp_path)
    with ReviewServer(root, port=0) as srv, sync_api.sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            str(tmp_path / "profile"),  # a fresh user data dir
            executable_path=str(CHROMIUM),
            args=ARGS,
            headless=True,
            viewport={"width": 1360, "height": 860},
            # the page's CSP forbids eval; Playwright's wait_for_function needs it
            bypass_csp=True,
        )
        try:
            page = ctx.new_page()
            page.goto(srv.url)
            page.wait_for_selector("body[data-ready='1']", timeout=15_000)
            yield page, srv, root
        finally:
            ctx.close()


def _video(page, prop):
    return page.evaluate(f"document.getElementById('clip').{prop}")


def test_play_review_reload_screenshot(browser_page, tmp_path):
    page, _srv, root = browser_page
    # H.264 playability: Debian builds chromium with its system ffmpeg; if a build lacked
    # the H.264 decoder, canPlayType would be "" and the clip would raise MediaError 4.
    can = page.evaluate(
        "document.getElementById('clip').canPlayType('video/mp4; codecs=\"avc1.42E01E\"')"
    )
    assert can in ("probably", "maybe"), f"this chromium cannot decode H.264 (canPlayType={can!r})"
    page.wait_for_function("document.getElementById('clip').readyState >= 2", timeout=10_000)
    assert _video(page, "error") is None

    # the list names each event by recording, person and time, not by a truncated id
    first = page.text_content("#event-list li:first-child span")
    assert re.fullmatch(r"ep1 · p\d+ · \d+\.\d s", first or ""), first

    page.keyboard.press(" ")  # play
    page.wait_for_function("document.getElementById('clip').currentTime > 0.4", timeout=10_000)
    assert _video(page, "videoWidth") == 320

    # first event: log correct, 2 invented, action ambiguous, a note
    for key in ("c", "+", "+", "3"):
        page.keyboard.press(key)
    page.keyboard.press("n")
    page.keyboard.type("glance missed")
    page.keyboard.press("Escape")
    page.wait_for_function("document.getElementById('status').textContent.includes('saved ep1/g1')")
    # next event: log incorrect, action wrong
    page.keyboard.press("j")
    assert page.text_content("#ev-title") == "ep1/g2"
    page.keyboard.press("x")
    page.keyboard.press("2")
    page.wait_for_function("document.getElementById('status').textContent === 'saved ep1/g2'")

    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    assert page.text_content("#ev-title") == "ep1/g2"  # the page reopens where it was
    assert page.get_attribute("[data-log='0']", "class") == "on"
    assert page.get_attribute("[data-action='wrong']", "class") == "on"
    page.keyboard.press("k")
    assert page.text_content("#ev-title") == "ep1/g1"
    assert page.get_attribute("[data-log='1']", "class") == "on"
    assert page.get_attribute("[data-action='ambiguous']", "class") == "on"
    assert page.text_content("#invented") == "2"
    assert page.input_value("#note") == "glance missed"
    assert page.text_content("#progress") == "2/4 reviewed"

    v = VerdictStore(root).get("ep1/g1")
    assert (v.log_correct, v.invented, v.action, v.note) == (True, 2, "ambiguous", "glance missed")

    page.keyboard.press(" ")
    page.wait_for_function("document.getElementById('clip').currentTime > 0.8", timeout=10_000)
    page.keyboard.press(" ")  # pause on a frame for the screenshot
    shot = (
        DOCS_SCREENSHOT
        if os.environ.get("READTHEROOM_SCREENSHOT") == "1"
        else tmp_path / "review.png"
    )
    page.screenshot(path=str(shot))
    assert shot.stat().st_size > 10_000  # a rendered page, not an empty image


def test_annotate_tab_saves_interval_labels(browser_page):
    page, _srv, root = browser_page
    page.click("#tab-annotate")
    page.wait_for_selector("#ann-table tbody tr", timeout=10_000)
    rows = page.locator("#ann-table tbody tr")
    assert rows.count() == 1  # the 2 s clip is one interval
    page.fill("#ann-annotator", "expert")
    page.dispatch_event("#ann-annotator", "change")
    page.wait_for_selector("#ann-table tbody tr")
    page.select_option("#ann-table tbody tr >> nth=0 >> select[data-col='cue']", "wave")
    page.wait_for_function(
        "document.getElementById('status').textContent.startsWith('saved label')"
    )
    df = VerdictStore(root).labels()
    assert list(df["cue"]) == ["wave"] and list(df["annotator"]) == ["expert"]
    href = page.get_attribute("#ann-export", "href")
    assert href.startswith("/api/annotations.csv?recording=")
