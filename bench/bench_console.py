"""The console's figures (issue 17): ``readtheroom --help`` start-up, ``run`` on a real
1280x720 clip against real time, and peak RSS of ``run`` on a 10-minute 1280x720 video.

    python -m bench.bench_console --help-repeats 5 --run-repeats 3 --long-min 10

Each command runs in a fresh interpreter that reports its own wall time, CPU time (all
threads) and peak RSS (VmHWM). The long video is the clip looped by remuxing its packets
(no re-encoding) into a temporary folder, never into the repository; ``--long-keypoints``
replays the clip's keypoints looped alike, so the long run measures the streaming engine
(decoding, the frame ring, clips, outputs) without the hour of pose it would otherwise
take on 2 shared cores; pose's own memory is in the short runs' figure.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench.common import machine

REPO = Path(__file__).resolve().parents[1]
CLIP = REPO.parent / "shared" / "realdata" / "two_girls_turns.mp4"

_CHILD = """
import json, os, resource, sys, time
t0 = time.perf_counter()
from readtheroom.cli.main import main
import readtheroom.engine.engine as engine
import readtheroom.engine.run as run
# the frame loop's CPU (all threads: decoding, pose, clips) from the first decoded frame
# asked for (pose may run ahead of the loop: its first frames count) to the end of the
# last frame: what must stay under 2 s per video second for real time on 2 cores
cpu = lambda: sum(os.times()[:2])
span = []  # CPU at the first frame asked, then at the end of the last frame
at = []  # the same moments' wall time since t0
process_frame = engine.Engine.process_frame
def timed(self, *a, **k):
    out = process_frame(self, *a, **k)
    span[1:] = [cpu()]
    at[1:] = [time.perf_counter() - t0]
    return out
engine.Engine.process_frame = timed
prefetched = run.prefetched
def started(items, *a, **k):
    def first_asked():
        span[:1] = [cpu()]
        at[:1] = [time.perf_counter() - t0]
        yield from items
    return prefetched(first_asked(), *a, **k)
run.prefetched = started
code = main({argv!r})
wall = time.perf_counter() - t0
use = resource.getrusage(resource.RUSAGE_SELF)
hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM:')][0].split()[1]
print('__BENCH__' + json.dumps({{'code': code, 'wall_s': wall,
    'cpu_s': use.ru_utime + use.ru_stime, 'peak_rss_mb': int(hwm) / 1024,
    'loop_cpu_s': span[-1] - span[0] if span else 0.0,
    'startup_cpu_s': span[0] if span else 0.0, 'startup_s': at[0] if at else 0.0,
    'teardown_cpu_s': use.ru_utime + use.ru_stime - span[-1] if span else 0.0,
    'teardown_s': wall - at[-1] if at else 0.0}}))
sys.stdout.flush()
import gc
gc.freeze()  # and exit as the readtheroom program does (cli.main.console)
"""


def run_cli(argv: list[str]) -> dict[str, Any]:
    """One ``readtheroom`` command in a fresh interpreter: exit code, wall (imports
    included), CPU and peak RSS; plus the wall the parent saw (interpreter start-up)."""
    env = {**os.environ, "PYTHONPATH": str(REPO / "src")}
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD.format(argv=argv)], capture_output=True, text=True, env=env
    )
    outer = time.perf_counter() - t0
    line = next((x for x in proc.stdout.splitlines() if x.startswith("__BENCH__")), None)
    if line is None:
        raise RuntimeError(f"readtheroom {' '.join(argv)} failed: {proc.stderr.strip()[-400:]}")
    return {**json.loads(line.removeprefix("__BENCH__")), "process_wall_s": outer}


def _load() -> str:
    return "/".join(f"{x:.1f}" for x in os.getloadavg())


def bench_help(repeats: int) -> None:
    rows = []
    for _ in range(repeats):
        # SystemExit(0) from --help ends the child before its report: time it from outside
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "readtheroom.cli.main", "--help"],
            capture_output=True,
            check=True,
            env={**os.environ, "PYTHONPATH": str(REPO / "src")},
        )
        rows.append(time.perf_counter() - t0)
    use = os.times()
    print(
        f"readtheroom --help: median {statistics.median(rows):.3f} s wall "
        f"({', '.join(f'{r:.3f}' for r in rows)}); children's CPU {use.children_user + use.children_system:.2f} s "
        f"for {repeats} runs; load {_load()}",
        flush=True,
    )


def bench_run(clip: Path, repeats: int, tmp: Path, extra: list[str]) -> None:
    rows = []
    for i in range(repeats):
        out = tmp / f"run{i}"
        argv = ["run", str(clip), "--detector", "geometric", "--vlm", "heuristic"]
        r = run_cli([*argv, "--out", str(out), "--no-progress", *extra])
        summary = json.loads((out / "summary.json").read_text())
        r["speed_x"] = summary["speed_x_realtime"]
        r["duration_s"] = summary["duration_s"]
        r["load"] = _load()
        rows.append(r)
        print(
            f"  run {i}: exit {r['code']}, {r['wall_s']:.1f} s wall ({r['process_wall_s']:.1f} s "
            f"process), {r['cpu_s']:.1f} s CPU ({r['loop_cpu_s']:.1f} s in the frame loop), "
            f"frame loop {r['speed_x']:.2f}x real time, peak RSS {r['peak_rss_mb']:.0f} MB, "
            f"load {r['load']}; to the first frame {r['startup_cpu_s']:.2f} CPU-s / "
            f"{r['startup_s']:.2f} s, after the last {r['teardown_cpu_s']:.2f} CPU-s / "
            f"{r['teardown_s']:.2f} s, interpreter start and exit "
            f"{r['process_wall_s'] - r['wall_s']:.2f} s",
            flush=True,
        )
    duration = rows[0]["duration_s"]
    keys = ("wall_s", "cpu_s", "loop_cpu_s", "speed_x")
    med = {k: statistics.median(r[k] for r in rows) for k in keys}
    print(
        f"run {clip.name} ({duration:.1f} s) {' '.join(extra)}: median {med['wall_s']:.1f} s wall "
        f"= {duration / med['wall_s']:.2f}x real time for the whole command, frame loop "
        f"{med['speed_x']:.2f}x; {med['cpu_s']:.1f} s CPU, {med['loop_cpu_s']:.1f} s of it in "
        f"the frame loop = {med['loop_cpu_s'] / duration:.2f} CPU-s per video second (real "
        f"time on 2 idle cores needs < 2); peak RSS {max(r['peak_rss_mb'] for r in rows):.0f} MB",
        flush=True,
    )
    out = {k: statistics.median(r[k] for r in rows) for k in ("startup_cpu_s", "startup_s")}
    out |= {k: statistics.median(r[k] for r in rows) for k in ("teardown_cpu_s", "teardown_s")}
    ends = statistics.median(r["process_wall_s"] - r["wall_s"] for r in rows)
    print(
        f"  medians: process start to the first frame {out['startup_cpu_s']:.2f} CPU-s / "
        f"{out['startup_s']:.2f} s; last frame to main's return (outputs, report) "
        f"{out['teardown_cpu_s']:.2f} CPU-s / {out['teardown_s']:.2f} s; interpreter start "
        f"and exit {ends:.2f} s",
        flush=True,
    )


def loop_video(clip: Path, minutes: float, out: Path) -> tuple[Path, int, int, float]:
    """``clip`` repeated to ``minutes`` by remuxing its packets with shifted timestamps;
    the file, the loops, frames and seconds per loop."""
    import av

    with av.open(str(clip)) as src:
        stream = src.streams.video[0]
        packets = [p for p in src.demux(stream) if p.pts is not None]
        time_base = stream.time_base
    step = max(p.pts + (p.duration or 0) for p in packets) - min(p.pts for p in packets)
    seconds = float(step * time_base)
    loops = max(1, round(minutes * 60 / seconds))
    with av.open(str(clip)) as src, av.open(str(out), "w") as dst:
        in_stream = src.streams.video[0]
        out_stream = dst.add_stream_from_template(in_stream)
        for k in range(loops):
            src.seek(0)
            for p in src.demux(in_stream):
                if p.pts is None:
                    continue
                p.pts += k * step
                p.dts = None if p.dts is None else p.dts + k * step
                p.stream = out_stream
                dst.mux(p)
    return out, loops, len(packets), seconds


def loop_keypoints(keypoints: Path, frames: int, duration_s: float, loops: int, out: Path) -> Path:
    import pandas as pd

    from readtheroom.formats import read_keypoints, write_keypoints

    one = read_keypoints(keypoints)
    parts = []
    for k in range(loops):
        part = one.copy()
        part["frame"] += k * frames
        part["t_s"] += k * duration_s
        parts.append(part)
    table = pd.concat(parts, ignore_index=True)
    table.attrs = dict(one.attrs)
    write_keypoints(out, table)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--clip", type=Path, default=CLIP)
    ap.add_argument("--help-repeats", type=int, default=5)
    ap.add_argument("--run-repeats", type=int, default=3)
    ap.add_argument("--long-min", type=float, default=0.0, help="0: no long run")
    ap.add_argument("--long-keypoints", action="store_true", help="replay looped keypoints")
    ap.add_argument("--run-args", default="", help="extra `run` flags, e.g. '--pose-fps 0'")
    args = ap.parse_args()
    print(f"machine: {machine()}; load {_load()}", flush=True)
    with tempfile.TemporaryDirectory(prefix="readtheroom-bench-console-") as name:
        tmp = Path(name)
        if args.help_repeats:
            bench_help(args.help_repeats)
        if args.run_repeats:
            bench_run(args.clip, args.run_repeats, tmp, args.run_args.split())
        if args.long_min:
            from readtheroom.recordings import open_recording

            long, loops, frames, seconds = loop_video(args.clip, args.long_min, tmp / "long.mp4")
            with open_recording(long) as rec:
                print(f"long video: {rec.duration_s / 60:.1f} min, {rec.frame_count} frames, "
                      f"{rec.width_px}x{rec.height_px}", flush=True)  # fmt: skip
            extra = args.run_args.split()
            if args.long_keypoints:
                short = tmp / "short"
                argv = ["run", str(args.clip), "--detector", "geometric", "--out", str(short)]
                run_cli([*argv, "--no-progress", *extra])  # the clip's own keypoints, kept
                kp = loop_keypoints(
                    short / "keypoints.parquet", frames, seconds, loops, tmp / "kp.parquet"
                )
                extra += ["--keypoints", str(kp)]
            bench_run(long, 1, tmp / "long_run", extra)


if __name__ == "__main__":
    main()
