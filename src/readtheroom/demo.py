"""``make demo``: the main job on the embedded defaults, end to end.

Simulate a small café deployment, train the gaze-shift detector on its training days,
run the pipeline on its test days with the heuristic reasoner (no model, no network),
evaluate both stages, write the report, and print a summary table. Each step is the
same CLI command a user would type; the steps are resumable (a re-run reuses what the
previous one finished).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from readtheroom.errors import ReadTheRoomError


@dataclass(frozen=True)
class DemoConfig:
    out: Path
    episodes: int = 40
    days: int = 5
    seed: int = 0
    strategy: str = "consistency"


def _step(name: str, argv: list[str], timings: dict[str, float]) -> None:
    from readtheroom.cli.main import main

    print(f"\n== {name}: readtheroom {' '.join(argv)}", flush=True)
    t0 = time.perf_counter()
    code = main(argv)
    timings[name] = time.perf_counter() - t0
    if code != 0:
        raise ReadTheRoomError(f"demo step {name!r} failed with exit code {code}")


def run_demo(cfg: DemoConfig, echo: Callable[[str], None] = print) -> dict[str, Any]:
    out = cfg.out
    data, model, run = out / "cafe", out / "model.skops", out / "run"
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    _step(
        "simulate",
        [
            "simulate",
            "--out",
            str(data),
            "--episodes",
            str(cfg.episodes),
            "--days",
            str(cfg.days),
            "--seed",
            str(cfg.seed),
        ],
        timings,
    )
    if not model.is_file():
        _step("train", ["train", str(data), "--out", str(model)], timings)
    _step(
        "run",
        [
            "run",
            str(data),
            "--model",
            str(model),
            "--vlm",
            "heuristic",
            "--strategy",
            cfg.strategy,
            "--out",
            str(run),
            "--no-progress",
        ],
        timings,
    )
    _step(
        "eval stage1",
        ["eval", "stage1", str(data), "--model", str(model), "--out", str(run / "stage1")],
        timings,
    )
    _step("eval stage2", ["eval", "stage2", str(run)], timings)
    timings["total"] = time.perf_counter() - t0
    summary = _summary(out, model, run, timings)
    echo(format_summary(summary))
    return summary


def _load(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text()) if path.is_file() else {}


def _summary(out: Path, model: Path, run: Path, timings: dict[str, float]) -> dict[str, Any]:
    return {
        "classifier": _load(model.with_suffix(".metrics.json")),
        "stage1": _load(run / "stage1" / "metrics.json"),
        "run": _load(run / "summary.json"),
        "stage2": _load(run / "metrics_stage2.json"),
        "timings_s": timings,
        "report": str(run / "report.html"),
    }


def _fmt(x: Any, pct: bool = False) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.0%}" if pct else f"{x:.2f}"
    return str(x)


def format_summary(s: dict[str, Any]) -> str:
    clf = s["stage1"].get("classifier", {}) or s["classifier"]
    st1 = s["stage1"]
    gate, dist = st1.get("gate", {}), st1.get("distance_only", {})
    every = st1.get("every_2s", {}).get("calls", {}).get("total")
    gt = st1.get("ground_truth_interactants")
    run = s["run"]
    rows = [
        ("episodes evaluated (test days)", _fmt(st1.get("episodes"))),
        (
            "gaze detector test F1 / AUC",
            f"{_fmt(clf.get('test_f1'))} / {_fmt(clf.get('test_auc'))}",
        ),
        (
            "VLM calls: gate / every person every 2 s",
            f"{_fmt(gate.get('calls', {}).get('total'))} / {_fmt(every)}",
        ),
        (
            "correct preamble timing: gate / distance-only",
            f"{_fmt(gate.get('correct_timing'))} / {_fmt(dist.get('correct_timing'))} of {_fmt(gt)}",
        ),
        (
            "decisions (approach / leave / probe)",
            " / ".join(
                _fmt(run.get("decisions", {}).get(a, 0)) for a in ("approach", "leave", "probe")
            ),
        ),
    ]
    for group in s["stage2"].get("groups", []):
        if group.get("kind") == "all":
            rows.append(
                (
                    f"Stage II {group.get('strategy')}: intent accuracy",
                    _fmt(group.get("intent_accuracy"), True),
                )
            )
            rows.append(
                (
                    f"Stage II {group.get('strategy')}: action accuracy",
                    _fmt(group.get("action_accuracy"), True),
                )
            )
    rows.append(("wall time", f"{s['timings_s'].get('total', 0.0):.0f} s"))
    width = max(len(k) for k, _ in rows)
    lines = ["", "readtheroom demo summary", "-" * (width + 20)]
    lines += [f"{k.ljust(width)}  {v}" for k, v in rows]
    lines += ["-" * (width + 20), f"report: {s['report']}"]
    return "\n".join(lines)
