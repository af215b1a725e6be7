"""Simulator benchmark: the full default dataset (106 episodes) with bags and
keypoints-only, wall time on 2 worker processes and size on disk.

    .venv/bin/python -m bench.bench_sim                 # both, default repeats
    .venv/bin/python -m bench.bench_sim --repeats 1 --kp-repeats 3
    .venv/bin/python -m bench.bench_sim --realism       # head-keypoint noise vs mediapipe

``--realism`` compares frame-to-frame head-keypoint motion (relative to the shoulder
midpoint, divided by the shoulder width) of the simulator's ground truth with
mediapipe Pose on the real clips in ../shared/realdata (needs the mediapipe extra).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from bench.common import machine

REALDATA = Path(__file__).resolve().parents[1].parent / "shared" / "realdata"
HEAD = [0, 1, 2, 3, 4]  # nose, eyes, ears in COCO-17
BLAZEPOSE_TO_COCO = (0, 2, 5, 7, 8, 11, 12, 13, 14, 15, 16, 23, 24, 25, 26, 27, 28)


def _size_bytes(root: Path) -> int:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file())


def _cpu_s() -> float:
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def run_once(keypoints_only: bool, jobs: int) -> tuple[float, float, int]:
    """(wall s, CPU s of this process and its workers, bytes on disk) of one run."""
    from readtheroom.sim import simulate

    tmp = Path(tempfile.mkdtemp(prefix="bench_sim_"))
    try:
        c0, t0 = _cpu_s(), time.perf_counter()
        simulate(tmp / "cafe", keypoints_only=keypoints_only, jobs=jobs)
        wall, cpu = time.perf_counter() - t0, _cpu_s() - c0
        return wall, cpu, _size_bytes(tmp / "cafe")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _steps(xy: np.ndarray, shoulder_w: np.ndarray) -> np.ndarray:
    rel = xy - 0.5 * (xy[:, 5:6] + xy[:, 6:7])
    return np.asarray(np.linalg.norm(np.diff(rel, axis=0), axis=-1) / shoulder_w[1:, None])


def _mediapipe_clip(path: Path, crop: tuple[int, int] | None) -> np.ndarray:
    import cv2
    import mediapipe as mp

    cap = cv2.VideoCapture(str(path))
    fps = cap.get(cv2.CAP_PROP_FPS)
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f)
    out = []
    with mp.solutions.pose.Pose(model_complexity=1) as pose:
        for k in range(int(len(frames) / fps * 15)):  # resample to the robot's 15 fps
            f = frames[min(len(frames) - 1, round(k / 15 * fps))]
            if crop:
                f = f[:, crop[0] : crop[1]]
            h, w = f.shape[:2]
            r = pose.process(cv2.cvtColor(f, cv2.COLOR_BGR2RGB))
            if r.pose_landmarks is None:
                out.append(np.full((17, 2), np.nan))
                continue
            lm = r.pose_landmarks.landmark
            out.append(np.array([[lm[i].x * w, lm[i].y * h] for i in BLAZEPOSE_TO_COCO]))
    return np.array(out)


def realism() -> dict[str, Any]:
    from readtheroom.formats.keypoints import keypoint_arrays
    from readtheroom.sim import SimConfig, plan_dataset, simulate_episode

    rows: dict[str, Any] = {}
    clips = {
        "real woman_frontal (rest)": ("woman_frontal.mp4", None, None),
        "real left girl 0-2.5 s (rest)": ("two_girls_turns.mp4", (0, 640), (0.0, 2.5)),
        "real left girl 2.6-3.6 s (turn)": ("two_girls_turns.mp4", (0, 640), (2.6, 3.6)),
        "real right girl 3.4-4.5 s (turn)": ("two_girls_turns.mp4", (640, 1280), (3.4, 4.5)),
    }
    cache: dict[tuple[str, Any], np.ndarray] = {}
    for name, (clip, crop, span) in clips.items():
        key = (clip, crop)
        if key not in cache:
            cache[key] = _mediapipe_clip(REALDATA / clip, crop)
        xy = cache[key]
        sw = np.full(len(xy), np.nanmedian(np.linalg.norm(xy[:, 5] - xy[:, 6], axis=-1)))
        s = _steps(xy, sw)
        if span:
            t = np.arange(1, len(xy)) / 15.0
            s = s[(t >= span[0]) & (t < span[1])]
        rows[name] = s
    rest, turn = [], []
    for plan in plan_dataset(SimConfig())[:40]:
        sim = simulate_episode(plan)
        for p, mo, pr in zip(plan.people, sim.motions, sim.projected, strict=True):
            kp = sim.keypoints[sim.keypoints["track_id"] == p.person_id]
            if p.role == "bystander" or len(kp) < 10:
                continue
            xy, _ = keypoint_arrays(kp)
            fr = kp["frame"].to_numpy()
            sw = np.linalg.norm(pr.xy_px[fr, 5] - pr.xy_px[fr, 6], axis=-1)
            ok = np.diff(fr) == 1
            s = _steps(xy, sw)[ok]
            f2 = fr[1:][ok]
            rate = np.degrees(np.abs(np.gradient(np.unwrap(mo.head_yaw_rad)))) * 15
            prate = np.degrees(np.abs(np.gradient(mo.head_pitch_rad))) * 15
            still = (
                (rate[f2] < 8) & (prate[f2] < 8) & (pr.face_facing[f2] > 0.8) & (sw[1:][ok] > 80)
            )
            rest.append(s[still])
            if np.isfinite(mo.events.t_gaze_s):
                w = (f2 / 15 >= mo.events.t_gaze_s) & (f2 / 15 < mo.events.t_gaze_s + 1.0)
                turn.append(s[w])
    rows["sim frontal, still head, shoulders > 80 px"] = np.concatenate(rest)
    rows["sim first 1 s of gaze shifts"] = np.concatenate(turn)
    return {
        name: {
            "median": [round(float(v), 4) for v in np.nanmedian(s[:, HEAD], 0)],
            "p90": [round(float(v), 4) for v in np.nanpercentile(s[:, HEAD], 90, 0)],
            "frames": len(s),
        }
        for name, s in rows.items()
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=2, help="runs of the full dataset with bags")
    ap.add_argument("--kp-repeats", type=int, default=3, help="runs of the keypoints-only one")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--realism", action="store_true", help="only the mediapipe comparison")
    args = ap.parse_args()
    if args.realism:
        print(json.dumps(realism(), indent=1))
        return
    result: dict[str, Any] = {"machine": machine(), "jobs": args.jobs}
    # The CPU seconds matter on a shared machine: wall time on 2 idle cores is about
    # CPU / 2 (episodes are independent; the pool keeps both workers busy).
    result["load_average_at_start"] = round(os.getloadavg()[0], 1)
    kp = [run_once(True, args.jobs) for _ in range(args.kp_repeats)]
    result["keypoints_only_wall_s"] = round(statistics.median(r[0] for r in kp), 1)
    result["keypoints_only_cpu_s"] = round(statistics.median(r[1] for r in kp), 1)
    result["keypoints_only_mb"] = round(kp[0][2] / 1e6, 1)
    if args.repeats:
        full = [run_once(False, args.jobs) for _ in range(args.repeats)]
        result["with_bags_wall_s"] = round(statistics.median(r[0] for r in full), 1)
        result["with_bags_cpu_s"] = round(statistics.median(r[1] for r in full), 1)
        result["with_bags_runs"] = [(round(r[0], 1), round(r[1], 1)) for r in full]
        result["with_bags_gb"] = round(full[0][2] / 1e9, 3)
    result["load_average_at_end"] = round(os.getloadavg()[0], 1)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
