"""Crash safety, measured (issue 16): kill -9 trials and racing writers.

    .venv/bin/python -m bench.bench_kill9 [--trials 10] [--seed 0] [--writers 100] [--cli-writers 3]

1. **kill -9**: `readtheroom run` over a small simulated dataset (several recordings,
   bags, the geometric detector, the heuristic VLM) runs once uninterrupted (the
   reference), then ``--trials`` times SIGKILLed at a random point (seeded, uniform over
   the time the reference spent writing, counted from its lock file appearing) and rerun
   to completion. Each rerun's run directory is compared with the reference by
   ``bench.run_compare`` (bytes, or records without the wall-clock fields and the
   provenance fields a resume changes; see there). Every run writes to the same path and
   is renamed afterwards, so paths written into the outputs agree.
2. **Racing writers**: ``--writers`` trials of two processes taking the same run
   directory's lock (``engine.outdir.locked``) at the same instant, each appending lines
   to one log while it holds the lock; then ``--cli-writers`` trials of two
   `readtheroom run` started together into one ``--out``. Counted: how many were refused
   (one line, exit 2), whether both ever held the lock at once (lines interleaved), and
   (for the CLI) whether the surviving run's outputs equal the reference.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench.common import machine
from bench.run_compare import CLOCK_FIELDS, PROVENANCE_FIELDS, differing, snapshot

SRC = Path(__file__).resolve().parents[1] / "src"
LOCK = ".readtheroom.lock"


def make_dataset(root: Path, episodes: int, seed: int) -> Path:
    from readtheroom.sim import simulate

    data = root / "cafe"
    simulate(data, days=2, episodes=episodes, seed=seed, jobs=2)
    return data


def run_argv(data: Path, out: Path) -> list[str]:
    return [
        *(sys.executable, "-m", "readtheroom.cli.main", "run", str(data)),
        *("--detector", "geometric", "--split", "all", "--no-progress", "--out", str(out)),
    ]


def env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(SRC), "PYTHONHASHSEED": "0"}


def start(data: Path, out: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        run_argv(data, out), env=env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def wait_for(path: Path, proc: subprocess.Popen[str], timeout_s: float = 600.0) -> float:
    """Seconds until ``path`` exists (or the process ended)."""
    t0 = time.perf_counter()
    while not path.exists() and proc.poll() is None:
        if time.perf_counter() - t0 > timeout_s:
            raise TimeoutError(path)
        time.sleep(0.01)
    return time.perf_counter() - t0


def reference(data: Path, work: Path) -> tuple[Path, float]:
    """The uninterrupted run and how long it spent writing (lock to exit)."""
    out = work / "run"
    proc = start(data, out)
    wait_for(out / LOCK, proc)
    t0 = time.perf_counter()
    _, err = proc.communicate()
    writing = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"reference run failed ({proc.returncode}): {err.strip()}")
    ref = work / "ref"
    out.rename(ref)
    return ref, writing


def kill_trial(data: Path, work: Path, kill_after_s: float, trial: int) -> dict[str, Any]:
    out = work / "run"
    proc = start(data, out)
    wait_for(out / LOCK, proc)
    time.sleep(kill_after_s)
    killed = proc.poll() is None
    if killed:
        proc.send_signal(signal.SIGKILL)
    proc.communicate()
    left = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    rerun = subprocess.run(run_argv(data, out), env=env(), capture_output=True, text=True)
    line = next((x for x in rerun.stdout.splitlines() if "recordings (" in x), "")
    resumed = int(line.split("(")[1].split()[0]) if "resumed" in line else 0
    done = work / f"trial{trial}"
    out.rename(done)
    return {
        "trial": trial,
        "kill_after_s": round(kill_after_s, 2),
        "killed": killed,
        "files_left": len(left),
        "rerun_exit": rerun.returncode,
        "rerun_error": rerun.stderr.strip().splitlines()[-1:] if rerun.returncode else [],
        "resumed_recordings": resumed,
        "folder": done,
    }


def compare(ref: dict[str, Any], ref_all: dict[str, Any], folder: Path) -> dict[str, Any]:
    got = snapshot(folder, CLOCK_FIELDS | PROVENANCE_FIELDS)
    got_all = snapshot(folder, CLOCK_FIELDS)
    return {
        "identical": differing(ref, got) == [],
        "differing": differing(ref, got),
        "provenance_differs": differing(ref_all, got_all),
    }


# -- racing writers -----------------------------------------------------------------

_WRITER = """
import sys, time, os
from pathlib import Path
from readtheroom.engine.outdir import locked
from readtheroom.errors import ConfigError
folder, me = Path(sys.argv[1]), sys.argv[2]
(folder.parent / f"{folder.name}.ready{me}").touch()
while not (folder.parent / f"{folder.name}.go").exists():  # both released together
    time.sleep(0.0005)
try:
    with locked(folder):
        with open(folder / "log.txt", "a") as fh:
            for i in range(40):
                fh.write(f"{os.getpid()} {i}\\n")
                fh.flush()
                time.sleep(0.005)
except ConfigError as err:
    print(str(err), file=sys.stderr)
    sys.exit(2)
"""


def lock_race(work: Path, trials: int) -> dict[str, int]:
    """Two processes take one folder's lock at the same instant, ``trials`` times (both
    are started and have imported everything; then one file releases them together)."""
    refused = both_held = one_line = 0
    for trial in range(trials):
        folder = work / f"race{trial}"
        procs = [
            subprocess.Popen(
                [sys.executable, "-c", _WRITER, str(folder), str(i)],
                env=env(),
                stderr=subprocess.PIPE,
                text=True,
            )
            for i in range(2)
        ]
        while not all((work / f"{folder.name}.ready{i}").exists() for i in range(2)):
            time.sleep(0.005)
        (work / f"{folder.name}.go").touch()
        results = [(p.wait(), (p.stderr.read() if p.stderr else "")) for p in procs]
        codes = [c for c, _ in results]
        refused += codes.count(2)
        one_line += sum(1 for c, e in results if c == 2 and len(e.strip().splitlines()) == 1)
        log = folder / "log.txt"
        pids = [line.split()[0] for line in log.read_text().splitlines()] if log.exists() else []
        if any(a != b for a, b in itertools.pairwise(pids)):
            both_held += 1  # lines interleaved: both held the lock at once
        shutil.rmtree(folder, ignore_errors=True)
        for name in (".ready0", ".ready1", ".go"):
            (work / f"{folder.name}{name}").unlink(missing_ok=True)
    return {
        "trials": trials,
        "refused": refused,
        "refused_one_line": one_line,
        "both_held": both_held,
    }


def cli_race(data: Path, work: Path, ref: dict[str, Any], trials: int) -> dict[str, int]:
    """Two `readtheroom run` started together into one --out, ``trials`` times."""
    refused = one_line = both_ran = identical = 0
    for trial in range(trials):
        out = work / "run"
        procs = [start(data, out) for _ in range(2)]
        results = [(p.wait(), p.communicate()[1]) for p in procs]
        codes = [c for c, _ in results]
        refused += codes.count(2)
        one_line += sum(1 for c, e in results if c == 2 and len(e.strip().splitlines()) == 1)
        both_ran += codes.count(0) == 2
        got = snapshot(out, CLOCK_FIELDS | PROVENANCE_FIELDS)
        identical += differing(ref, got) == []
        out.rename(work / f"cli_race{trial}")
    return {
        "trials": trials,
        "refused": refused,
        "refused_one_line": one_line,
        "both_ran": both_ran,
        "identical_to_reference": identical,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=4, help="recordings in the dataset")
    parser.add_argument("--writers", type=int, default=100, help="lock race trials")
    parser.add_argument("--cli-writers", type=int, default=3, help="racing `run` pairs")
    parser.add_argument("--keep", type=Path, help="keep the run directories here")
    args = parser.parse_args()

    work = args.keep or Path(tempfile.mkdtemp(prefix="bench-kill9-"))
    work.mkdir(parents=True, exist_ok=True)
    data = make_dataset(work, args.episodes, args.seed)
    n_recordings = len(json.loads((data / "dataset.json").read_text())["episodes"])
    ref_dir, writing_s = reference(data, work)
    ref = snapshot(ref_dir, CLOCK_FIELDS | PROVENANCE_FIELDS)
    ref_all = snapshot(ref_dir, CLOCK_FIELDS)
    print(f"machine: {machine()}")
    print(f"dataset: {n_recordings} recordings; reference run wrote for {writing_s:.1f} s")

    rng = random.Random(args.seed)
    rows = []
    for trial in range(args.trials):
        row = kill_trial(data, work, rng.uniform(0.0, writing_s), trial)
        row.update(compare(ref, ref_all, row.pop("folder")))
        rows.append(row)
        print(json.dumps(row, default=str), flush=True)
    killed = sum(r["killed"] for r in rows)
    resumed = sum(r["killed"] and r["rerun_exit"] == 0 for r in rows)
    identical = sum(r["identical"] for r in rows)
    print(
        f"kill -9: {len(rows)} trials, {killed} killed mid-run, {resumed} reruns completed "
        f"(exit 0), {sum(r['resumed_recordings'] > 0 for r in rows)} resumed finished "
        f"recordings, {identical} identical to the uninterrupted run; provenance fields "
        f"differed in {sum(bool(r['provenance_differs']) for r in rows)}"
    )
    if args.writers:
        print("lock race:", json.dumps(lock_race(work, args.writers)), flush=True)
    if args.cli_writers:
        print("run race:", json.dumps(cli_race(data, work, ref, args.cli_writers)), flush=True)
    if args.keep is None:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
