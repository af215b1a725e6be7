"""End to end (issue 6): offline speed, mediapipe speed, memory vs length, real-time latency.

    .venv/bin/python -m bench.bench_engine [--repeats 3] [--long-min 10]

1. Offline, precomputed keypoints + heuristic reasoner: real-time factor of `run` on the
   test episodes of a small simulated café (median over repeats; target >= 20x).
2. Offline with the mediapipe pose backend on real footage scaled to 640x360
   (two_girls_turns.mp4; target >= 1x real time).
3. Peak RSS of `run` on a 1-minute and a 10-minute recording (an episode looped, people
   renumbered each loop), each in a fresh process (target < 1 GB and flat in length).
4. `--realtime`: seconds from the end of a clip's padding to the action (target <= 0.5 s).
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from fractions import Fraction
from pathlib import Path

from bench.common import machine, peak_rss_mb_of

REALDATA = Path(__file__).resolve().parents[2] / "shared" / "realdata"


def make_dataset(root: Path) -> tuple[Path, Path]:
    from readtheroom.sim import simulate
    from readtheroom.stage1 import train_detector

    data = root / "cafe"
    simulate(data, episodes=20, seed=0, jobs=2)
    model = root / "model.skops"
    if not model.is_file():
        train_detector(data, grid="tiny", folds=3).detector.save(model)
    return data, model


def offline_speed(data: Path, model: Path, root: Path, repeats: int) -> dict[str, float]:
    from readtheroom.engine import EngineConfig
    from readtheroom.engine.run import run_recording
    from readtheroom.formats import read_dataset

    ds = read_dataset(data)
    factors = []
    for r in range(repeats):
        duration = wall = 0.0
        for ep in ds.split("test"):
            cfg = EngineConfig(
                model_path=model, keypoints_path=ds.path(ep, "keypoints"), recording=ep.episode_id
            )
            res = run_recording(ds.path(ep, "bag"), cfg, root / f"speed{r}" / ep.episode_id)
            duration += res.duration_s
            wall += res.wall_s
        factors.append(duration / wall)
    return {"median_x": statistics.median(factors), "runs": factors, "recorded_s": duration}


def mediapipe_speed(data: Path, model: Path, root: Path, repeats: int) -> dict[str, float] | None:
    import av

    from readtheroom.engine import EngineConfig
    from readtheroom.engine.run import run_recording

    src = REALDATA / "two_girls_turns.mp4"
    if not src.is_file():
        return None
    small = root / "two_girls_640x360_15fps.mp4"
    with av.open(str(src)) as inp, av.open(str(small), "w") as out:
        stream_in = inp.streams.video[0]
        stream = out.add_stream("libx264", rate=15)
        stream.width, stream.height, stream.pix_fmt = 640, 360, "yuv420p"
        src_fps = float(stream_in.average_rate or 30)
        kept = 0
        for i, frame in enumerate(inp.decode(stream_in)):
            if i * 15.0 / src_fps < kept:  # resample to the robot camera's 15 fps
                continue
            rgb = frame.to_ndarray(width=640, height=360, format="rgb24")
            small_frame = av.VideoFrame.from_ndarray(rgb, format="rgb24")
            small_frame.pts = kept
            small_frame.time_base = Fraction(1, 15)
            kept += 1
            for packet in stream.encode(small_frame):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)
    cfg = EngineConfig(model_path=model, pose="mediapipe", recording="two_girls")
    factors = [run_recording(small, cfg, root / f"mp{r}").speed_x for r in range(repeats)]
    return {"median_x": statistics.median(factors), "runs": factors}


def looped(data: Path, root: Path, minutes: float) -> tuple[Path, Path]:
    """One test episode repeated for ``minutes``, people renumbered on every loop."""
    import pandas as pd

    from readtheroom.formats import read_dataset, read_keypoints, write_keypoints
    from readtheroom.recordings import BagWriter, open_recording

    ds = read_dataset(data)
    ep = max(ds.split("test"), key=lambda e: e.duration_s)
    with open_recording(ds.path(ep, "bag")) as rec:
        frames = list(rec.frames())
        fps = rec.fps
    kp = read_keypoints(ds.path(ep, "keypoints"))
    n = len(frames)
    loops = max(1, round(minutes * 60 * fps / n))
    bag = root / f"long_{minutes:g}min"
    parts = []
    if not bag.exists():
        with BagWriter(
            bag, storage="sqlite3", rgb_encoding="jpeg", depth_encoding="32FC1", compression="zstd"
        ) as w:
            for k in range(loops):
                for f in frames:
                    t = (k * n + f.index) / fps
                    w.write_frame(t, f.rgb, f.depth_m)
                    if f.twist is not None:
                        w.write_twist(t, f.twist)
    for k in range(loops):
        part = kp.copy()
        part["frame"] += k * n
        part["t_s"] = part["frame"] / fps
        part["track_id"] += 1000 * k
        parts.append(part)
    kp_path = root / f"long_{minutes:g}min.parquet"
    write_keypoints(kp_path, pd.concat(parts, ignore_index=True), {"fps": fps})
    return bag, kp_path


RSS_CODE = """
import json, sys
from pathlib import Path
from readtheroom.engine import EngineConfig
from readtheroom.engine.run import run_recording
cfg = EngineConfig(model_path=Path({model!r}), keypoints_path=Path({kp!r}), recording="long")
res = run_recording(Path({bag!r}), cfg, Path({out!r}))
print(json.dumps({{"duration_s": res.duration_s, "speed_x": res.speed_x}}))
"""


def memory(data: Path, model: Path, root: Path, long_min: float) -> dict[str, dict[str, float]]:
    out = {}
    for minutes in (1.0, long_min):
        bag, kp = looped(data, root, minutes)
        code = RSS_CODE.format(
            model=str(model), kp=str(kp), bag=str(bag), out=str(root / f"rss{minutes:g}")
        )
        rss, info = peak_rss_mb_of(code)
        out[f"{minutes:g}min"] = {"peak_rss_mb": rss, **info}
    return out


def realtime_latency(data: Path, model: Path, root: Path) -> dict[str, float]:
    from readtheroom.engine import EngineConfig
    from readtheroom.engine.run import run_recording
    from readtheroom.formats import read_dataset

    ds = read_dataset(data)
    delays: list[float] = []
    for ep in ds.split("test")[:3]:
        cfg = EngineConfig(
            model_path=model, keypoints_path=ds.path(ep, "keypoints"), recording=ep.episode_id
        )
        res = run_recording(ds.path(ep, "bag"), cfg, root / "rt" / ep.episode_id, realtime=True)
        if res.action_after_padding_s:
            delays.append(res.action_after_padding_s["max"])
            delays.append(res.action_after_padding_s["median"])
    return {"median_s": statistics.median(delays), "max_s": max(delays)} if delays else {}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--long-min", type=float, default=10.0)
    ap.add_argument("--work", type=Path, default=None, help="keep the generated data here")
    args = ap.parse_args()
    root = args.work or Path(tempfile.mkdtemp(prefix="bench_engine_"))
    root.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    data, model = make_dataset(root)
    results = {
        "machine": machine(),
        "offline_precomputed_heuristic": offline_speed(data, model, root, args.repeats),
        "offline_mediapipe_640x360": mediapipe_speed(data, model, root, args.repeats),
        "memory": memory(data, model, root, args.long_min),
        "realtime_action_after_padding": realtime_latency(data, model, root),
        "bench_wall_s": time.perf_counter() - t0,
    }
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
