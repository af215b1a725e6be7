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
from readtheroom.records import Action


def main() -> None:
    costs, sensor, trans = Costs(), SensorModel.symmetric(0.8), TransitionModel()
    solve_s, _ = median_time(lambda: solve_pomdp(costs, sensor, trans), repeats=7)
    solve_fine_s, _ = median_time(lambda: solve_pomdp(costs, sensor, trans, n_grid=2001), repeats=5)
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
        "step_us": steps,
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
