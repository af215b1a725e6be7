"""The same inputs and seed give the same outputs whatever PYTHONHASHSEED (issue 21 item 4).

A small ``run`` (heuristic VLM, one simulated recording with its keypoints) runs in two
processes with different hash seeds, into the same path one after the other (so paths
written into the outputs agree), and every file they write is compared.

Compared byte for byte: everything (clips, report, events) except JSON/JSONL records and
the response cache, which are compared field by field without the fields that measure
the wall clock (``bench.run_compare.CLOCK_FIELDS``: durations and the cache's time of
day); the kill -9 trials (tests/test_kill9.py) compare with the same helper.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

from bench.run_compare import differing, snapshot

from readtheroom.formats import read_dataset

SRC = Path(__file__).resolve().parents[1] / "src"


def _run(args: list[str], hash_seed: str, out: Path) -> dict[str, Any]:
    env = {**os.environ, "PYTHONHASHSEED": hash_seed, "PYTHONPATH": str(SRC)}
    cmd = [sys.executable, "-m", "readtheroom.cli.main", *args, "--out", str(out)]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    files = snapshot(out)
    out.rename(out.with_name(f"{out.name}-{hash_seed}"))
    return files


def test_run_is_identical_whatever_the_hash_seed(
    sim_bags: Path, sim_model: Path, tmp_path: Path
) -> None:
    ds = read_dataset(sim_bags)
    ep = ds.episode("d1_e001")  # its analyses tie on claim votes: set order showed there
    args = [
        "run",
        str(ds.path(ep, "bag")),
        "--keypoints",
        str(ds.path(ep, "keypoints")),
        "--detector",
        str(sim_model),
        "--no-progress",
    ]
    first = _run(args, "1", tmp_path / "run")
    second = _run(args, "2", tmp_path / "run")
    assert "calls.jsonl" in first and any(k.endswith(".mp4") for k in first)
    assert sorted(first) == sorted(second)
    assert differing(first, second) == []
