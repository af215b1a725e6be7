"""``readtheroom demo``: what ``make demo`` runs, the main job on the embedded defaults.

Simulate a small café deployment, train the gaze-shift detector on its training days,
run the pipeline on its test days with the heuristic reasoner (no model, no network),
evaluate both stages, write the report, and print a summary table. Each step calls the
library as the command named in its header does, with that command's defaults; the
steps are resumable (a re-run reuses what the previous one finished).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

HELP = "simulate, train, run and evaluate on the embedded defaults"


@dataclass(frozen=True)
class DemoConfig:
    out: Path
    episodes: int = 40
    days: int = 5
    seed: int = 0
    strategy: str = "consistency"


def register(sub: Any) -> None:
    p = sub.add_parser("demo", help=HELP)
    p.add_argument("--out", type=Path, default=Path("demo_out"), help="output folder")
    p.add_argument("--episodes", type=int, default=40, help="episodes in the simulated café")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--strategy", default="consistency")
    p.set_defaults(func=run)


def run(args: Any) -> int:
    run_demo(
        DemoConfig(out=args.out, episodes=args.episodes, seed=args.seed, strategy=args.strategy)
    )
    return 0


@contextmanager
def _step(name: str, command: str, timings: dict[str, float]) -> Iterator[None]:
    print(f"\n== {name}: readtheroom {command}", flush=True)
    t0 = time.perf_counter()
    yield
    timings[name] = time.perf_counter() - t0


def _simulate(cfg: DemoConfig, data: Path) -> None:
    from readtheroom.sim import simulate

    ds = simulate(data, days=cfg.days, episodes=cfg.episodes, seed=cfg.seed, progress=True)
    n_test = len(ds.split("test"))
    print(
        f"{ds.root}: {len(ds.episodes)} episodes ({len(ds.episodes) - n_test} train, {n_test} test)"
    )


def _train(data: Path, model: Path) -> None:
    from readtheroom.atomic import write_json
    from readtheroom.cli.train import metrics_path
    from readtheroom.stage1 import train_detector

    result = train_detector(data, grid="small", folds=5, extra_negatives=3, seed=0)
    result.detector.save(
        model, extra={"val_f1": result.metrics["val_f1"], "metrics": result.metrics}
    )
    write_json(metrics_path(model), result.metrics)
    print(result)


def _run(cfg: DemoConfig, data: Path, model: Path, run_dir: Path) -> None:
    from readtheroom.engine.config import EngineConfig
    from readtheroom.engine.run import run_many
    from readtheroom.engine.sources import plan_items
    from readtheroom.errors import ReadTheRoomError

    config = EngineConfig(model_path=model, vlm="heuristic", strategy=cfg.strategy)
    items = plan_items(data, config, split="test", use_dataset_keypoints=True)
    meta = {
        "strategy": config.strategy,
        "vlm": config.vlm,
        "policy": config.policy,
        "gate": config.gate,
        "split": "test",
        "dataset": str(data.resolve()),
    }

    def report(name: str, message: str) -> None:
        print(f"readtheroom demo: {name}: error: {message} (skipped)", file=sys.stderr)

    batch = run_many(items, run_dir, on_error=report, meta=meta)
    summary = batch.to_dict()
    from readtheroom.cli.run import format_counts

    print(f"{summary['recordings']} recordings: calls {format_counts(summary['calls'])}")
    if batch.failures:
        raise ReadTheRoomError(f"demo step 'run': {len(batch.failures)} recording(s) failed")


def _eval_stage1(data: Path, model: Path, out: Path) -> None:
    from readtheroom.evaluation.stage1 import evaluate_stage1, write_stage1
    from readtheroom.formats import read_dataset
    from readtheroom.stage1 import GateConfig, GazeShiftDetector

    detector = GazeShiftDetector.load(model)
    dataset = read_dataset(data)
    config = GateConfig(fps=detector.fps, window_s=detector.window_s, threshold=0.5)
    result = evaluate_stage1(dataset, detector, config, "test", 1.0)
    write_stage1(result, out, dataset, detector, config)
    print(result)


def _eval_stage2(run_dir: Path) -> None:
    from readtheroom.atomic import write_json
    from readtheroom.evaluation.report import write_report
    from readtheroom.evaluation.rundir import load_run
    from readtheroom.evaluation.stage2 import (
        GroundTruth,
        score_run,
        stage2_metrics,
        summarize,
        truth_source,
    )
    from readtheroom.evaluation.verdicts import VERDICTS_DB, VerdictStore

    rd = load_run(run_dir)
    store = VerdictStore(rd.root) if (rd.root / VERDICTS_DB).is_file() else None
    truth = GroundTruth.for_run(rd, None)
    scores = score_run(rd, store, truth)
    write_report(rd, stage2_metrics(rd, store, truth))
    metrics = summarize(scores, truth_source(store, truth))
    write_json(rd.root / "metrics_stage2.json", metrics.to_dict())
    print(metrics)


def run_demo(cfg: DemoConfig, echo: Callable[[str], None] = print) -> dict[str, Any]:
    out = cfg.out
    data, model, run_dir = out / "cafe", out / "model.skops", out / "run"
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    sim = f"--out {data} --episodes {cfg.episodes} --days {cfg.days} --seed {cfg.seed}"
    with _step("simulate", f"simulate {sim}", timings):
        _simulate(cfg, data)
    if not model.is_file():
        with _step("train", f"train {data} --out {model}", timings):
            _train(data, model)
    command = f"run {data} --detector {model} --vlm heuristic --strategy {cfg.strategy}"
    with _step("run", f"{command} --out {run_dir} --no-progress", timings):
        _run(cfg, data, model, run_dir)
    stage1_out = run_dir / "stage1"
    with _step("eval stage1", f"eval stage1 {data} --detector {model} --out {stage1_out}", timings):
        _eval_stage1(data, model, stage1_out)
    with _step("eval stage2", f"eval stage2 {run_dir}", timings):
        _eval_stage2(run_dir)
    timings["total"] = time.perf_counter() - t0
    summary = _summary(out, model, run_dir, timings)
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
