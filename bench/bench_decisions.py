"""Decisions: per-step cost of belief update + gate + policy, and the POMDP solve time.

.venv/bin/python -m bench.bench_decisions
"""

from __future__ import annotations

import json

import numpy as np

from bench.common import machine, median_time
from readtheroom.decisions import (
    GATES,
    POLICIES,
    BeliefFilter,
    Costs,
    SensorModel,
    TransitionModel,
    solve_pomdp,
)
from readtheroom.decisions.pomdp import solve_regime_pomdp
from readtheroom.decisions.voi import clip_kind
from readtheroom.evaluation.policies import (
    PersonStream,
    Tick,
    evaluate_streams,
    fit_on_train,
    format_table,
)
from readtheroom.records import Action, Intent, PreambleEvent, ReasoningResult, TriggerKind


def synthetic_people(n: int, seed: int) -> list[PersonStream]:
    """People (30 % interactants) over six 2 s ticks. A gaze preamble fires in a tick with
    probability 0.5 for an interactant, 0.25 otherwise. Each answer is K = 5 votes, each
    right with probability 0.7 on a preamble's clip and 0.6 on a plain tick; the action
    prompt says Approach at >= 3/5 Interact votes, Leave at <= 1/5, else Probe."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        inter = bool(rng.random() < 0.3)
        ticks = []
        for k in range(1, 7):
            t = 2.0 * k
            fired = rng.random() < (0.5 if inter else 0.25)
            pre = (
                PreambleEvent(f"s{i}-{k}", i, TriggerKind.GAZE, t - 2, t, t, 0.9) if fired else None
            )
            acc = 0.7 if pre else 0.6
            p = float((rng.random(5) < (acc if inter else 1 - acc)).mean())
            action = Action.APPROACH if p >= 0.6 else Action.LEAVE if p <= 0.2 else Action.PROBE
            res = ReasoningResult(
                f"s{i}-{k}", "synthetic", (), (), "", "", Intent.INCONCLUSIVE, 0.0, action, "",
                False, p_interact=p,
            )  # fmt: skip
            ticks.append(Tick(t, pre, res, t, clip_kind(pre)))
        out.append(PersonStream("synthetic", i, inter, 0.0, tuple(ticks)))
    return out


def main() -> None:
    costs, sensor, trans = Costs(), SensorModel.symmetric(0.8), TransitionModel()
    solve_s, _ = median_time(lambda: solve_pomdp(costs, sensor, trans), repeats=7)
    solve_fine_s, _ = median_time(lambda: solve_pomdp(costs, sensor, trans, n_grid=2001), repeats=5)
    regime_s, _ = median_time(
        lambda: solve_regime_pomdp(
            costs, SensorModel.symmetric(0.7), sensor, (0.3, 0.25), 4.0, trans, p_depart=0.2
        ),
        repeats=7,
    )
    policies = {
        n: POLICIES.create(n, costs=costs, sensor=sensor, transitions=trans)
        for n in POLICIES.names()
    }
    gates = {n: GATES.create(n, costs=costs, sensor=sensor) for n in GATES.names()}
    rng = np.random.default_rng(0)
    qs = rng.uniform(0.05, 0.95, 1000)
    steps = {}
    for pname, pol in policies.items():
        for gname, gate in gates.items():

            def run(pol=pol, gate=gate) -> None:  # type: ignore[no-untyped-def]
                f = BeliefFilter(0.3, trans)
                for i, q in enumerate(qs):
                    t = 2.0 * i
                    if gate.should_call(f.p_interact, None, t):
                        f.update(float(q), t)
                    else:
                        f.predict(t, Action.PROBE)
                    pol.decide(f.p_interact, None)

            med, _ = median_time(run, repeats=5)
            steps[f"{pname}/{gname}"] = med / len(qs) * 1e6
    out = {
        "machine": machine(),
        "pomdp_solve_ms_grid201": solve_s * 1e3,
        "pomdp_solve_ms_grid2001": solve_fine_s * 1e3,
        "regime_pomdp_solve_ms_grid201": regime_s * 1e3,
        "step_us": steps,
    }
    print(json.dumps(out, indent=2))
    fitted = fit_on_train(synthetic_people(300, seed=0))
    print("synthetic streams, 300 test people:")
    print(format_table(evaluate_streams(synthetic_people(300, seed=1), fitted, Costs())))


if __name__ == "__main__":
    main()
