"""docs/extending.md's two examples, each one file, installed as a throwaway third-party
package (a module and an entry point in a temporary folder, no file of the project
edited): their contract tests run without being asked for, and the CLI offers them."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "extending.md"


def _examples() -> dict[str, str]:
    """``{file name: code}`` of the ```python blocks that start with ``# file: NAME``."""
    blocks = re.findall(
        r"```python\n# file: (\S+)\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S
    )
    return dict(blocks)


def _install(tmp_path: Path) -> dict[str, str]:
    """The examples as modules plus a dist-info declaring their entry points."""
    examples = _examples()
    assert set(examples) == {"canned_vlm.py", "motion_pose.py"}
    for name, code in examples.items():
        (tmp_path / name).write_text(code, encoding="utf-8")
    info = tmp_path / "throwaway_plugins-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: throwaway-plugins\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[readtheroom.vlm_backends]\ncanned = canned_vlm\n\n"
        "[readtheroom.pose_backends]\nmotion = motion_pose\n"
    )
    path = os.pathsep.join([str(tmp_path), str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])
    return {**os.environ, "PYTHONPATH": path}


def test_the_examples_are_one_file_each_and_import_nothing_heavy_at_the_top() -> None:
    for name, code in _examples().items():
        top = [line for line in code.splitlines() if line.startswith(("import ", "from "))]
        assert all("cv2" not in line for line in top), (name, top)
        assert "register(" in code, name


@pytest.mark.slow
def test_a_throwaway_backend_gets_the_contract_tests_and_the_cli(tmp_path: Path) -> None:
    env = _install(_mk(tmp_path / "site"))
    tests = [
        str(ROOT / "tests" / f) for f in ("test_stage2_backends.py", "test_perception_backends.py")
    ]
    run = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-rA", "-p", "no:cacheprovider", "-k", "contract", *tests],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600,
    )  # fmt: skip
    out = run.stdout
    assert run.returncode == 0, out[-3000:]
    for name in ("canned", "motion"):
        passed = re.findall(rf"PASSED \S+::test_contract_(\w+)\[{name}\]", out)
        assert len(passed) >= 3, (name, passed, out[-3000:])
    assert "test_contract_answers_a_clip_through_the_reasoner[canned]" in out
    assert "test_contract_streams_frames[motion]" in out
    cli = [sys.executable, "-m", "readtheroom.cli.main"]
    reason = subprocess.run([*cli, "reason", "--help"], capture_output=True, text=True, env=env)
    assert "canned" in reason.stdout and "--intention" in reason.stdout
    assert "--latency-s" in reason.stdout and "default 0.0 s" in reason.stdout
    keypoints = subprocess.run(
        [*cli, "keypoints", "--help"], capture_output=True, text=True, env=env
    )
    assert "motion" in keypoints.stdout
    assert "min_area_px (int >= 1, default 1500 px)" in keypoints.stdout
    given = ["--vlm", "canned", "--latency-s", "99"]
    bad = subprocess.run(
        [*cli, "reason", "ev.jsonl", "--recording", "r.mp4", "--out", str(tmp_path / "o"), *given],
        capture_output=True, text=True, env=env,
    )  # fmt: skip
    assert bad.returncode == 2
    assert bad.stderr.strip().splitlines()[-1] == (
        "readtheroom reason: error: VLM backend 'canned': option latency_s=99.0: must be <= 60"
    )


def _mk(path: Path) -> Path:
    path.mkdir(parents=True)
    return path


def test_discovering_every_backend_imports_no_sdk_or_model_library() -> None:
    """The registries import every backend module to list them; the SDKs and model
    libraries load only when a backend is built."""
    code = (
        "import sys\n"
        "from readtheroom.perception import POSE_BACKENDS\n"
        "from readtheroom.stage2 import VLM_BACKENDS\n"
        "assert len(VLM_BACKENDS.names()) >= 4 and len(POSE_BACKENDS.names()) >= 5\n"
        "heavy = ('google.genai', 'openai', 'mediapipe', 'ultralytics', 'rtmlib', 'torch')\n"
        "print([m for m in heavy if m in sys.modules])\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "[]"
