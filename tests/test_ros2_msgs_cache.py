"""The msgs/ build cache key (msgs/cache_key.py) follows the message definitions."""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import pytest

MSGS = Path(__file__).resolve().parents[1] / "msgs"
PACKAGES = ["zed_msgs", "hri_msgs", "readtheroom_msgs"]


def _key(root: Path, capsys: pytest.CaptureFixture[str]) -> str:
    spec = importlib.util.spec_from_file_location("cache_key", root / "cache_key.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.main(PACKAGES)
    return capsys.readouterr().out.strip()


def test_the_key_changes_with_a_definition_and_only_then(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copy = tmp_path / "msgs"
    shutil.copytree(MSGS, copy)
    key = _key(MSGS, capsys)
    assert len(key) == 64 and _key(copy, capsys) == key  # the files, not where they are

    skeleton = copy / "hri_msgs" / "msg" / "Skeleton2D.msg"
    skeleton.write_text(skeleton.read_text().replace("[18]", "[]"))
    edited = _key(copy, capsys)
    assert edited != key

    (copy / "hri_msgs" / "msg" / "Extra.msg").write_text("float32 x\n")
    assert _key(copy, capsys) not in (key, edited)
