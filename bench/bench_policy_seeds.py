"""``eval policies`` over several simulated deployments, and the design choices behind the
defaults (clip kinds, c_probe, evidence weight, VoI horizon), each measured the same way.

.venv/bin/python -m bench.bench_policy_seeds [--seeds 0 1 2 3] [--work DIR]

Per seed: simulate the default café (keypoints only), train the Stage I model, build the
per-person streams once (Stage I + the heuristic Stage II on every tick), then replay:

- the nine policy x gate rows with the defaults (test split);
- the same without clip kinds (every plain clip one ``tick`` sensor: session 1's model);
- the VoI gates with look-ahead 2 and 3;
- the model with the evidence weight its train log loss picks;
- ``c_probe`` in {0.05, 0.02, 0.01, 0.005} on the train split (how the default was chosen).

Then, over all seeds together: calls and errors summed, and the ECE of every seed's
calibrated test answers pooled (with the ECE a calibrated predictor shows on as many
people). Prints one JSON document; docs/decisions.md has the tables.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import binomtest

from readtheroom.decisions import (
    Costs,
    ece_floor,
    expected_calibration_error,
    leave_one_group_out,
)
from readtheroom.decisions.voi import TICK
from readtheroom.evaluation.policies import (
    Fitted,
    PersonStream,
    answer_groups,
    answers_of,
    calibration_report,
    evaluate_streams,
    fit_on_train,
    run_person,
)
from readtheroom.records import Action


def _streams(work: Path, seed: int) -> tuple[list[PersonStream], Any, list[PersonStream]]:
    from readtheroom.evaluation.streams import build_streams
    from readtheroom.formats import read_dataset
    from readtheroom.sim import simulate
    from readtheroom.stage1 import GateConfig, train_detector
    from readtheroom.stage2 import Reasoner, create_backend

    ds_dir = work / f"sim{seed}"
    simulate(ds_dir, keypoints_only=True, seed=seed, jobs=2)
    detector = train_detector(ds_dir).detector
    ds = read_dataset(ds_dir)
    reasoner = Reasoner(create_backend("heuristic"), strategy="consistency", seed=0)
    cfg = GateConfig(fps=ds.fps)
    train, sequences = build_streams(ds, ds.split("train"), detector, reasoner, cfg)
    test, _ = build_streams(ds, ds.split("test"), detector, reasoner, cfg)
    return train, sequences, test


def _no_kinds(streams: list[PersonStream]) -> list[PersonStream]:
    """Every plain clip as one ``tick`` sensor (follow-up clips not told apart)."""
    return [
        replace(s, ticks=tuple(replace(t, kind=TICK) if t.preamble is None else t for t in s.ticks))
        for s in streams
    ]


def _short(rows: list[Any]) -> dict[str, list[int]]:
    return {f"{r.policy}/{r.gate}": [r.vlm_calls, r.errors] for r in rows}


def one_seed(work: Path, seed: int) -> dict[str, Any]:
    train, sequences, test = _streams(work, seed)
    fitted = fit_on_train(train, sequences)
    costs = Costs()
    cal = calibration_report(fitted, test, train=train)
    rows = evaluate_streams(test, fitted, costs)
    plain = fit_on_train(_no_kinds(train), sequences)
    w = float(fitted.calibration["evidence_weight_by_log_loss"])
    m = fitted.model
    tempered = Fitted(
        replace(
            m,
            evidence_weight=w,
            sensor=m.sensor.tempered(w),
            kind_sensors={k: v.tempered(w) for k, v in m.kind_sensors.items()},
        )
    )
    voi = ("voi", "both")
    paired = {combo: _discordant(test, fitted, costs, combo) for combo in PAIRED}
    p_test, y_test = answers_of(test)
    held_out = (
        fitted.model.calibrator.calibrate(p_test),
        y_test,
        [f"seed {seed}/{g}" for g in answer_groups(test, by="person")],
    )
    every = [*train, *test]
    p_all, y_all = answers_of(every)
    every_day_out = (
        leave_one_group_out(p_all, y_all, answer_groups(every)).q,
        y_all,
        [f"seed {seed}/{g}" for g in answer_groups(every, by="person")],
    )
    return {
        "_held_out": held_out,
        "_every_day_out": every_day_out,
        "_paired": paired,
        "seed": seed,
        "test_people": len(test),
        "test_interactants": sum(s.interact for s in test),
        "calibrator": cal["calibrator"],
        "ece_raw": cal["ece_raw"],
        "ece_calibrated": cal["ece_calibrated"],
        "cv_ece_by_day": cal["cv_ece"][cal["calibrator"]],
        "ece_floor_at_test_size": cal["ece_floor_at_test_size"],
        "leave_one_day_out": cal["leave_one_day_out"],
        "train_interact_rate": cal["train_interact_rate"],
        "test_interact_rate": cal["test_interact_rate"],
        "rows": [asdict(r) for r in rows],
        "calls_errors": _short(rows),
        "without_clip_kinds": _short(evaluate_streams(_no_kinds(test), plain, costs)),
        "horizon_2": _short(evaluate_streams(test, fitted, costs, gates=voi, horizon=2)),
        "horizon_3": _short(evaluate_streams(test, fitted, costs, gates=voi, horizon=3)),
        "evidence_weight": w,
        "evidence_weight_fitted": _short(evaluate_streams(test, tempered, costs)),
        "c_probe_on_train": {
            f"{c:g}": _short(
                evaluate_streams(
                    train, fitted, replace(costs, c_probe=c), ("threshold", "pomdp"), voi
                )
            )
            for c in (0.05, 0.02, 0.01, 0.005)
        },
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    ap.add_argument("--work", type=Path, default=None, help="keep the datasets here")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        out = [one_seed(work, s) for s in args.seeds]
    paired = [s.pop("_paired") for s in out]
    pooled = {
        "calls_errors": _summed([s["calls_errors"] for s in out]),
        "against_the_paper": {
            "/".join(combo): _mcnemar(
                sum(p[combo][0] for p in paired), sum(p[combo][1] for p in paired)
            )
            for combo in PAIRED
        },
        "test_people": sum(s["test_people"] for s in out),
        # each seed's own calibrator on its test days; each day by a calibrator without it
        "calibration_test_days": _pooled([s.pop("_held_out") for s in out]),
        "calibration_every_day_held_out": _pooled([s.pop("_every_day_out") for s in out]),
    }
    print(json.dumps({"seeds": out, "pooled": pooled}, indent=1))


#: Combinations compared with the paper's pipeline person by person.
PAIRED: tuple[tuple[str, str], ...] = (("pomdp", "voi"), ("threshold", "voi"), ("prompt", "voi"))


def _discordant(
    test: list[PersonStream], fitted: Fitted, costs: Costs, combo: tuple[str, str]
) -> tuple[int, int]:
    """(people only ``combo`` decides right, people only the paper's pipeline does)."""
    wins = losses = 0
    for s in test:
        paper = run_person(s, "prompt", "preamble", fitted, costs)
        ours = run_person(s, *combo, fitted, costs)
        right_paper = (paper.action is Action.APPROACH) == s.interact
        right_ours = (ours.action is Action.APPROACH) == s.interact
        wins += right_ours and not right_paper
        losses += right_paper and not right_ours
    return wins, losses


def _mcnemar(wins: int, losses: int) -> dict[str, Any]:
    """Exact two-sided McNemar test on the discordant people."""
    n = wins + losses
    p = float(binomtest(wins, n, 0.5).pvalue) if n else 1.0
    return {"only_this_right": wins, "only_the_paper_right": losses, "p_value": p}


def _summed(tables: list[dict[str, list[int]]]) -> dict[str, list[int]]:
    """[calls, errors] of each policy/gate summed over the seeds' test splits."""
    return {k: [sum(t[k][0] for t in tables), sum(t[k][1] for t in tables)] for k in tables[0]}


def _pooled(parts: list[tuple[Any, Any, list[str]]]) -> dict[str, Any]:
    """ECE of every seed's held-out ``(q, y, people)`` together: one figure with as many
    held-out people as all the seeds hold, and the floor at that size."""
    q = np.concatenate([p[0] for p in parts])
    y = np.concatenate([p[1] for p in parts])
    people = np.concatenate([np.asarray(p[2], dtype=object) for p in parts])
    floor = ece_floor(q, y, people, len(set(people.tolist())))
    return {
        "clips": int(q.size),
        "people": floor.n_groups,
        "ece_calibrated": expected_calibration_error(q, y),
        "ece_floor": {"median": floor.median, "p05": floor.p05, "p95": floor.p95},
    }


if __name__ == "__main__":
    main()
