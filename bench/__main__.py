"""``python -m bench``: every benchmark, one after the other (several minutes)."""

from __future__ import annotations

import runpy
import sys

BENCHES = (
    "bench.bench_recordings",
    "bench.bench_sim",
    "bench.bench_perception",
    "bench.bench_stage1",
    "bench.bench_stage2",
    "bench.bench_engine",
    "bench.bench_decisions",
    "bench.bench_policy_seeds",
)

if __name__ == "__main__":
    for name in BENCHES:
        print(f"== {name}", flush=True)
        sys.argv = [name]
        runpy.run_module(name, run_name="__main__")
