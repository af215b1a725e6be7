"""Native-library stderr noise is dropped by default and shown with -vv."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from readtheroom.perception.native_logs import SHOW_ENV, quiet_native_logs

REPO = Path(__file__).resolve().parents[1]


def test_fd2_writes_inside_the_block_are_dropped(
    capfd: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv(SHOW_ENV, raising=False)
    with quiet_native_logs():
        os.write(2, b"native noise\n")
        with quiet_native_logs():  # nested: the outer block still restores the real stderr
            os.write(2, b"inner noise\n")
    os.write(2, b"after\n")
    err = capfd.readouterr().err
    assert "noise" not in err
    assert "after" in err


def test_fd2_writes_are_kept_when_asked(
    capfd: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(SHOW_ENV, "1")
    with quiet_native_logs():
        os.write(2, b"native noise\n")
    assert "native noise" in capfd.readouterr().err


def _keypoints_stderr(clip: Path, out: Path, *flags: str) -> list[str]:
    env = {**os.environ, "PYTHONPATH": str(REPO / "src")}
    env.pop(SHOW_ENV, None)
    cmd = [sys.executable, "-m", "readtheroom.cli.main", *flags, "keypoints", str(clip)]
    cmd += ["--out", str(out), "--end", "0.5", "--no-progress"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300, check=True)
    return proc.stderr.splitlines()


@pytest.mark.realdata
@pytest.mark.slow
def test_keypoints_on_real_footage_prints_no_native_noise(realdata: Path, tmp_path: Path) -> None:
    pytest.importorskip("mediapipe")
    clip = realdata / "two_girls_turns.mp4"
    quiet = _keypoints_stderr(clip, tmp_path / "a.parquet")
    assert len(quiet) <= 2, quiet
    assert not any("EGL" in line or "XNNPACK" in line for line in quiet), quiet
    loud = _keypoints_stderr(clip, tmp_path / "b.parquet", "-vv")
    assert any("XNNPACK" in line for line in loud), loud


_IMPORT_MEDIAPIPE = """
import sys
from readtheroom.perception.native_logs import import_mediapipe
import_mediapipe("a test")
print("matplotlib.pyplot" in sys.modules, "matplotlib" in sys.modules)
from mediapipe.python.solutions import drawing_utils
import matplotlib.pyplot as plt
print(type(plt).__name__, drawing_utils.plt.figure is plt.figure)
import matplotlib
print(type(matplotlib).__name__, matplotlib.pyplot is plt)
"""


def test_mediapipe_is_imported_without_matplotlib_which_still_works_after() -> None:
    pytest.importorskip("mediapipe")
    # a fresh interpreter: this one may have imported either already
    out = subprocess.run(
        [sys.executable, "-c", _IMPORT_MEDIAPIPE], capture_output=True, text=True, check=True
    )
    assert out.stdout.split() == ["False", "False", "module", "True", "module", "True"]


_IMPORT_MEDIAPIPE_AFTER_MATPLOTLIB = """
import sys
import matplotlib
from readtheroom.perception.native_logs import import_mediapipe
import_mediapipe("a test")
print("matplotlib.pyplot" in sys.modules, sys.modules["matplotlib"] is matplotlib)
from mediapipe.python.solutions import drawing_utils
import matplotlib.pyplot as plt
print(drawing_utils.plt.figure is plt.figure)
"""


def test_with_matplotlib_imported_already_only_pyplot_waits() -> None:
    pytest.importorskip("mediapipe")
    out = subprocess.run(
        [sys.executable, "-c", _IMPORT_MEDIAPIPE_AFTER_MATPLOTLIB],
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.split() == ["False", "True", "True"]
