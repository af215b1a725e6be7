"""Shared benchmark helpers: medians over repeats, peak memory in a child process."""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any


def median_time(
    fn: Callable[[], object], repeats: int = 5, warmup: int = 1
) -> tuple[float, list[float]]:
    """Median wall time of ``fn`` over ``repeats`` runs (after ``warmup`` runs)."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


_HWM = (
    "\nimport sys as _s\n"
    "print('__VMHWM_KB__', [l for l in open('/proc/self/status') if l.startswith('VmHWM:')]"
    "[0].split()[1], file=_s.stderr)\n"
)


def peak_rss_mb_of(code: str, env: dict[str, str] | None = None) -> tuple[float, Any]:
    """Run ``code`` in a fresh interpreter; return its peak RSS in MB and the JSON it
    printed last (the code should ``print(json.dumps(...))``).

    The peak is the child's own high-water mark (``VmHWM``), read by the child itself:
    ``ru_maxrss`` of children would also count the parent's size at fork and earlier
    children."""
    full = {**os.environ, **(env or {})}
    proc = subprocess.run(
        [sys.executable, "-c", code + _HWM], capture_output=True, text=True, check=True, env=full
    )
    hwm_kb = next(
        int(line.split()[1]) for line in proc.stderr.splitlines() if line.startswith("__VMHWM_KB__")
    )
    last = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else "null"
    return hwm_kb / 1024.0, json.loads(last)


def machine() -> str:
    return f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def single_core() -> None:
    """Pin BLAS/OpenMP pools to one thread (call before importing numpy-heavy code)."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
