"""Where a ``run``'s CPU goes, per thread (issue 17): MediaPipe's graph threads, FFmpeg's
decoder, the clip encoders, the frame loop, the perceiving thread, the face-mesh pool.

    python -m bench.bench_threads [--clip PATH] [-- RUN FLAGS, e.g. --body-fps 3]

py-spy does not run on the shared machine, so the command runs in this process while a
sampler reads ``/proc/self/task/*/stat`` every 0.2 s; each OS thread is named by its
Python thread where it has one (``threading.get_native_id``), short-lived ones (the
clip threads) by their last sample. CPU counts from the first decoded frame asked for
(pose may run ahead of the loop) to the end of the command, the outputs included.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

from bench.bench_console import CLIP

_TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")


class ThreadCpu:
    """CPU seconds per thread of this process, sampled on a daemon thread."""

    def __init__(self, every_s: float = 0.2) -> None:
        self.every_s = every_s
        self.cpu_s: dict[int, tuple[str, float]] = {}  # OS thread id -> (name, CPU so far)
        self.names: dict[int, str] = {}  # OS thread id -> Python thread name
        self.start_s: dict[int, float] = {}
        threading.Thread(target=self._loop, name="bench-sampler", daemon=True).start()

    def sample(self) -> None:
        for t in threading.enumerate():
            if t.native_id is not None:
                self.names[t.native_id] = t.name
        for task in Path("/proc/self/task").iterdir():
            try:
                stat = (task / "stat").read_text()
            except OSError:
                continue  # the thread ended between listing and reading
            comm = stat[stat.index("(") + 1 : stat.rindex(")")]
            fields = stat[stat.rindex(")") + 2 :].split()
            self.cpu_s[int(task.name)] = (comm, (int(fields[11]) + int(fields[12])) * _TICK_S)

    def mark_start(self) -> None:
        self.sample()
        self.start_s = {tid: cpu for tid, (_, cpu) in self.cpu_s.items()}

    def by_name(self) -> Counter[str]:
        """CPU since :meth:`mark_start`, summed over threads of one name (numbers cut)."""
        self.sample()
        out: Counter[str] = Counter()
        for tid, (comm, cpu) in self.cpu_s.items():
            name = self.names.get(tid, comm).rstrip("0123456789_")
            name = "clip-* (LiveClip: unpack, ClipEncoder)" if name.startswith("clip-") else name
            out[name] += cpu - self.start_s.get(tid, 0.0)
        return out

    def _loop(self) -> None:
        while True:
            self.sample()
            time.sleep(self.every_s)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--clip", type=Path, default=CLIP)
    ap.add_argument("run_args", nargs="*", help="extra `run` flags (after --)")
    args = ap.parse_args()

    import readtheroom.engine.run as run
    from readtheroom.cli.main import main as cli
    from readtheroom.recordings import open_recording

    cpu = ThreadCpu()
    prefetched = run.prefetched

    def started(items: Any, *a: Any, **k: Any) -> Any:
        def first_asked() -> Any:
            cpu.mark_start()
            yield from items

        return prefetched(first_asked(), *a, **k)

    run.prefetched = started
    with tempfile.TemporaryDirectory(prefix="readtheroom-bench-threads-") as tmp:
        argv = ["run", str(args.clip), "--detector", "geometric", "--vlm", "heuristic"]
        cli([*argv, "--out", tmp, "--no-progress", *args.run_args])
        totals = cpu.by_name()
    with open_recording(args.clip) as rec:
        video_s = rec.duration_s
    load = "/".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"{args.clip.name} {' '.join(args.run_args)}: {sum(totals.values()):.2f} CPU-s from "
          f"the first decoded frame = {sum(totals.values()) / video_s:.2f} per video second; "
          f"load {load}")  # fmt: skip
    for name, seconds in totals.most_common():
        print(f"  {seconds:7.2f} s  {seconds / video_s:5.2f} per video s  {name}")


if __name__ == "__main__":
    main()
