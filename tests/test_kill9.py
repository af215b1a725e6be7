"""kill -9 in the middle of `readtheroom run` (issue 16), the quick version of
bench/bench_kill9.py (whose kills fall at random points): a batch of two small
recordings is SIGKILLed as soon as the first recording is finished (its lock file still
there: the case that left one behind before), rerun to completion, and compared with an uninterrupted run by ``bench.run_compare`` (the
determinism test's comparison: bytes, or records without the wall-clock fields, and
without what a resume changes about how answers were got: ``cached``, ``vlm_requests``)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import av
import pytest
from bench.run_compare import CLOCK_FIELDS, PROVENANCE_FIELDS, differing, snapshot

from readtheroom.engine.outdir import LOCK
from readtheroom.formats.keypoints import write_keypoints
from readtheroom.stage2.testing.tracks import synthetic_frames, synthetic_track

SRC = Path(__file__).resolve().parents[1] / "src"
FPS, N_FRAMES, SIZE = 15, 90, (120, 160)
IGNORE = CLOCK_FIELDS | PROVENANCE_FIELDS


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A folder with two 6 s videos (one person walking in: a proxemic event each) and
    the keypoints they share."""
    root = tmp_path_factory.mktemp("kill9")
    folder = root / "recs"
    folder.mkdir()
    for name, shade in (("a.mp4", 0), ("b.mp4", 40)):
        with av.open(str(folder / name), "w") as out:
            stream = out.add_stream("libx264", rate=FPS)
            stream.height, stream.width = SIZE
            stream.pix_fmt = "yuv420p"
            for frame in synthetic_frames(N_FRAMES, fps=FPS, size=SIZE):
                rgb = (frame.rgb // 2 + shade).astype("uint8")
                out.mux(stream.encode(av.VideoFrame.from_ndarray(rgb, format="rgb24")))
            out.mux(stream.encode(None))
    track = synthetic_track("facing", n_frames=N_FRAMES, fps=FPS, x_px=80, distance_m=(3.5, 0.8))
    write_keypoints(root / "keypoints.parquet", track)
    return folder, root / "keypoints.parquet"


def _argv(recordings: tuple[Path, Path], out: Path) -> list[str]:
    folder, keypoints = recordings
    return [
        *(sys.executable, "-m", "readtheroom.cli.main", "run", str(folder)),
        *("--keypoints", str(keypoints), "--detector", "geometric"),
        *("--out", str(out), "--no-progress"),
    ]


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(SRC), "PYTHONHASHSEED": "0"}


def _run(recordings: tuple[Path, Path], out: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        _argv(recordings, out), env=_env(), capture_output=True, text=True, timeout=600
    )


def _wait_for(path: Path, proc: subprocess.Popen[bytes]) -> None:
    deadline = time.monotonic() + 600
    while not path.exists():
        assert proc.poll() is None, f"the run ended before {path.name} appeared"
        assert time.monotonic() < deadline
        time.sleep(0.005)


def test_kill9_then_rerun_equals_an_uninterrupted_run(
    recordings: tuple[Path, Path], tmp_path: Path
) -> None:
    out = tmp_path / "run"  # every run writes here, then is renamed: paths inside agree
    done = _run(recordings, out)
    assert done.returncode == 0, done.stderr
    reference = snapshot(out, IGNORE)
    assert {"a/calls.jsonl", "b/calls.jsonl", "summary.json", "report.html"} <= set(reference)
    out.rename(tmp_path / "reference")

    proc = subprocess.Popen(
        _argv(recordings, out), env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:
        _wait_for(out / "a" / "summary.json", proc)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert not (out / "b" / "summary.json").exists(), "killed too late to test a resume"
    rerun = _run(recordings, out)
    assert rerun.returncode == 0, rerun.stderr
    assert "1 resumed, 0 failed)" in rerun.stdout  # a was kept, b run again
    assert not list(out.rglob(".*.tmp")) and not list(out.rglob(LOCK))
    assert differing(reference, snapshot(out, IGNORE)) == []
