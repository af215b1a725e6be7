"""The same inputs and seed give the same outputs whatever PYTHONHASHSEED (issue 21 item 4).

A small ``run`` (heuristic VLM, one simulated recording with its keypoints) runs in two
processes with different hash seeds, into the same path one after the other (so paths
written into the outputs agree), and every file they write is compared.

Compared byte for byte: everything (clips, report, events) except JSON/JSONL records and
the response cache, which are compared field by field with only these fields left out,
because they measure the wall clock and cannot repeat:

- durations: ``latency_s`` (per call, per decision, and a cache column), ``timings_s``,
  ``wall_s``, ``stage2_latency_s``, ``frame_loop_ms``, ``speed_x_realtime``;
- a time of day: the cache's ``created_unix_s``.
"""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys
from pathlib import Path
from typing import Any

from readtheroom.formats import read_dataset

CLOCK_FIELDS = frozenset(
    {
        "latency_s",
        "timings_s",
        "wall_s",
        "stage2_latency_s",
        "frame_loop_ms",
        "speed_x_realtime",
        "created_unix_s",
    }
)
SRC = Path(__file__).resolve().parents[1] / "src"


def _without_clock(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _without_clock(v) for k, v in obj.items() if k not in CLOCK_FIELDS}
    if isinstance(obj, list):
        return [_without_clock(v) for v in obj]
    return obj


def _content(path: Path) -> Any:
    if path.suffix == ".json":
        return _without_clock(json.loads(path.read_text()))
    if path.suffix == ".jsonl":
        return [_without_clock(json.loads(line)) for line in path.read_text().splitlines()]
    if path.suffix == ".sqlite":
        db = sqlite3.connect(path)
        try:
            out = {}
            for (table,) in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'"):
                cur = db.execute(f"SELECT * FROM {table}")
                cols = [d[0] for d in cur.description]
                rows = [
                    {c: v for c, v in zip(cols, row, strict=True) if c not in CLOCK_FIELDS}
                    for row in cur.fetchall()
                ]
                out[table] = sorted(rows, key=lambda r: json.dumps(r, sort_keys=True))
            return out
        finally:
            db.close()
    return path.read_bytes()


def _run(args: list[str], hash_seed: str, out: Path) -> dict[str, Any]:
    env = {**os.environ, "PYTHONHASHSEED": hash_seed, "PYTHONPATH": str(SRC)}
    cmd = [sys.executable, "-m", "readtheroom.cli.main", *args, "--out", str(out)]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    files = {p.relative_to(out).as_posix(): _content(p) for p in out.rglob("*") if p.is_file()}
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
    differing = [name for name in first if first[name] != second[name]]
    assert differing == []
