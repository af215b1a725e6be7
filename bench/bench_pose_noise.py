"""What the pose estimator does on real footage, and the simulator beside it (issue 14).

    .venv/bin/python -m bench.bench_pose_noise --cache-dir /tmp/s1/kpcache \
        --out bench/pose_noise_real.json            # mediapipe on ../shared/realdata
    .venv/bin/python -m bench.bench_pose_noise --sim paper --sim hard   # + the simulator

Reads the keypoints ``readtheroom eval realdata`` cached (pose estimation runs only for
clips missing from the cache); no footage is written anywhere. Every statistic is taken
the way Stage I sees the keypoints: each track resampled onto the 15 fps grid
(``stage1.windows.resample_track``, the detector's own resampling), head keypoints
relative to the shoulder midpoint, in torso lengths (the track's median torso).

- ``jitter``: per 15 fps step, the median and 90th percentile of the frame-to-frame
  motion of nose, eyes and ears on a still frontal head (real: the clips' labelled
  ``facing_camera_still`` spans; simulated: the ground truth's head turning under 8
  deg/s toward the camera within 35 deg), and of the torso length (relative change).
- ``dropout``: share of a track's frames with a head keypoint missing (NaN or
  confidence 0), and share of grid points inside a track's span with no detection.
- ``flips``: head-yaw steps over 60 deg in one grid step (left and right swapped;
  ``stage1.features.MAX_YAW_STEP_DEG``; the yaw wrapped, since a back view's crosses
  180 deg) per 100 s of back view (|yaw| > 90 deg over most of the surrounding 2 s)
  and of the rest.
- ``confidence``: 5th / 50th / 95th percentiles for face, ears, shoulders and hips.
- ``turns``: per labelled turn (``turn_toward_camera``, ``turn_away``), the head-yaw
  estimate's amplitude (deg), peak angular speed (deg/s, over 0.2 s) and 10-90 % time.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from readtheroom.formats.keypoints import keypoint_arrays
from readtheroom.records import KP
from readtheroom.stage1.features import MAX_YAW_STEP_DEG, head_pixel_features, head_yaw_deg
from readtheroom.stage1.windows import resample_track

REALDATA = Path(__file__).resolve().parents[1].parent / "shared" / "realdata"
FPS = 15.0
MAX_GAP_S = 0.3
HEAD = ("nose", "left_eye", "right_eye", "left_ear", "right_ear")
CONF_GROUPS = {
    "face": ("nose", "left_eye", "right_eye"),
    "ears": ("left_ear", "right_ear"),
    "shoulders": ("left_shoulder", "right_shoulder"),
    "hips": ("left_hip", "right_hip"),
}
TURN_EVENTS = ("turn_toward_camera", "turn_away")


class Track:
    """One track on the 15 fps grid: keypoints (m, 17, 2), confidences (m, 17)."""

    def __init__(self, g: pd.DataFrame) -> None:
        g = g.sort_values("t_s", kind="stable")
        xy, conf = keypoint_arrays(g)
        conf = np.where(np.isnan(xy[..., 0]), 0.0, conf)
        values = np.concatenate([xy.reshape(len(g), -1), conf], axis=1)
        self.ks, v = resample_track(g["t_s"].to_numpy(float), values, FPS, MAX_GAP_S)
        self.t_s = self.ks / FPS
        self.xy = v[:, :34].reshape(-1, 17, 2)
        self.conf = v[:, 34:]
        self.native_fps = 1.0 / float(np.median(np.diff(g["t_s"].to_numpy(float))))
        px = head_pixel_features(self.xy)
        self.torso_px = float(np.nanmedian(px[:, 7])) if np.isfinite(px[:, 7]).any() else math.nan
        # the scale of each grid point: the torso over the surrounding second, so a
        # camera driving up to the person (the robot) does not read as jitter
        self.torso_local = (
            pd.Series(px[:, 7]).rolling(15, center=True, min_periods=3).median().to_numpy()
        )
        self.torso_rel = px[:, 7] / self.torso_local
        scaled = px[:, :7].copy()
        scaled[:, :6] /= self.torso_px
        self.yaw_deg = head_yaw_deg(scaled)
        self.n_samples = len(g)
        self.span_frames = round(float(g["t_s"].max() - g["t_s"].min()) * self.native_fps) + 1

    def head_rel(self) -> np.ndarray:
        """(m, 5, 2) head keypoints minus the shoulder midpoint, in torso lengths."""
        sm = 0.5 * (self.xy[:, KP["left_shoulder"]] + self.xy[:, KP["right_shoulder"]])
        return (self.xy[:, [KP[k] for k in HEAD]] - sm[:, None]) / self.torso_local[:, None, None]


def jitter_steps(track: Track, still: np.ndarray) -> np.ndarray:
    """(n, 6): per-step motion of the five head keypoints and the torso's relative length,
    for steps between two consecutive still grid points."""
    rel = track.head_rel()
    step = np.linalg.norm(np.diff(rel, axis=0), axis=-1)
    torso = np.abs(np.diff(track.torso_rel))[:, None]
    both = still[1:] & still[:-1] & (np.diff(track.ks) == 1)
    return np.concatenate([step, torso], axis=1)[both]


def summarise(steps: list[np.ndarray]) -> dict[str, Any]:
    s = np.concatenate(steps) if steps else np.zeros((0, 6))
    names = [*HEAD, "torso_length"]
    return {
        "steps": len(s),
        "median": {n: _r(np.nanmedian(s[:, i])) for i, n in enumerate(names)} if len(s) else {},
        "p90": {n: _r(np.nanpercentile(s[:, i], 90)) for i, n in enumerate(names)}
        if len(s)
        else {},
    }


def track_counts(track: Track) -> dict[str, float]:
    head = [KP[k] for k in HEAD]
    seen = np.isfinite(track.xy[:, 0, 0]) | np.isfinite(track.xy[:, 5, 0])
    missing = track.conf[:, head] <= 0.0
    yaw = track.yaw_deg
    # wrapped: a back view's yaw crosses +-180 deg without any motion
    jumps = np.abs((np.diff(yaw) + 180.0) % 360.0 - 180.0)
    flip = (jumps > MAX_YAW_STEP_DEG) & (np.diff(track.ks) == 1)
    # a back view (|yaw| over 90 deg for most of the surrounding 2 s) or not
    back = pd.Series(np.abs(yaw) > 90).rolling(31, center=True, min_periods=1).mean() > 0.5
    back = back.to_numpy()[1:]
    return {
        "grid_points": float(seen.sum()),
        "missing_head": float(missing[seen].sum()),
        "head_slots": float(missing[seen].size),
        "samples": float(track.n_samples),
        "span_frames": float(track.span_frames),
        "flips_back": float((flip & back).sum()),
        "flips_front": float((flip & ~back).sum()),
        "back_seconds": float(back.sum() / FPS),
        "seconds": float(seen.sum() / FPS),
    }


def confidence(tracks: list[Track]) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {}
    for group, names in CONF_GROUPS.items():
        c = np.concatenate([t.conf[:, [KP[n] for n in names]].ravel() for t in tracks])
        c = c[np.isfinite(c) & (c > 0)]
        out[group] = [_r(np.percentile(c, q), 3) for q in (5, 50, 95)] if len(c) else []
    return out


def turn_kinematics(tracks: list[Track], t0_s: float, t1_s: float) -> dict[str, float] | None:
    """Amplitude, peak speed and 10-90 % time of the head yaw around a labelled turn."""
    for tr in tracks:
        inside = (tr.t_s >= t0_s - 0.3) & (tr.t_s <= t1_s + 0.3)
        inside &= np.isfinite(tr.yaw_deg)
        if inside.sum() < 6:
            continue
        yaw = pd.Series(np.abs(tr.yaw_deg[inside])).rolling(3, center=True, min_periods=1)
        y = yaw.median().to_numpy()
        start, end = float(np.nanmean(y[:3])), float(np.nanmean(y[-3:]))
        lag = 3  # 0.2 s
        speed = np.abs(y[lag:] - y[:-lag]) / (lag / FPS)
        amp = start - end
        frac = (y - start) / (end - start) if abs(amp) > 1e-6 else np.zeros_like(y)
        i10 = int(np.argmax(frac >= 0.1))
        i90 = int(np.argmax(frac >= 0.9))
        return {
            "yaw_start_deg": _r(start, 1),
            "yaw_end_deg": _r(end, 1),
            "amplitude_deg": _r(abs(amp), 1),
            "peak_speed_dps": _r(float(np.nanmax(speed)), 1),
            "rise_10_90_s": _r(max(0, i90 - i10) / FPS, 2),
        }
    return None


def aggregate(counts: list[dict[str, float]]) -> dict[str, float]:
    tot = {k: sum(c[k] for c in counts) for k in counts[0]} if counts else {}
    if not tot:
        return {}
    return {
        "head_keypoint_missing_frac": _r(tot["missing_head"] / max(1.0, tot["head_slots"]), 5),
        "track_frames_missing_frac": _r(1 - tot["samples"] / max(1.0, tot["span_frames"]), 4),
        "flips_per_100s_back_view": _r(100 * tot["flips_back"] / max(1e-9, tot["back_seconds"]), 2),
        "flips_per_100s_front_view": _r(
            100 * tot["flips_front"] / max(1e-9, tot["seconds"] - tot["back_seconds"]), 2
        ),
        "back_view_seconds": _r(tot["back_seconds"], 1),
        "track_seconds": _r(tot["seconds"], 1),
    }


def measure_real(clips_dir: Path, cache_dir: Path | None, size: str) -> dict[str, Any]:
    from readtheroom.evaluation.realdata import labels_by_clip, person_tracks, read_labels
    from readtheroom.evaluation.realdata_keypoints import clip_keypoints

    labels = labels_by_clip(read_labels(clips_dir / "labels.csv"))
    steps: list[np.ndarray] = []
    counts: list[dict[str, float]] = []
    all_tracks: list[Track] = []
    turns: list[dict[str, Any]] = []
    per_clip: dict[str, Any] = {}
    for clip, rows in labels.items():
        df = _cached(clips_dir / clip, size, cache_dir)
        if df is None:
            df = clip_keypoints(clips_dir / clip, size, cache_dir)
        width = int(df.attrs.get("width_px", 0) or 0)
        tracks = {int(t): Track(g) for t, g in df.groupby("track_id") if len(g) >= 10}
        clip_steps: list[np.ndarray] = []
        for tr in tracks.values():
            counts.append(track_counts(tr))
            all_tracks.append(tr)
        for lab in rows:
            mine = [tracks[t] for t in person_tracks(df, lab.person, width) if t in tracks]
            if lab.event == "facing_camera_still":
                for tr in mine:
                    if tr.native_fps < FPS - 0.5:
                        continue  # interpolated steps would hide the estimator's jitter
                    still = (tr.t_s >= lab.t_start_s) & (tr.t_s <= lab.t_end_s)
                    still &= np.abs(tr.yaw_deg) < 35
                    clip_steps.append(jitter_steps(tr, still))
            if lab.event in TURN_EVENTS:
                k = turn_kinematics(mine, lab.t_start_s, lab.t_end_s)
                if k is not None:
                    turns.append({"clip": clip, "person": lab.person, "event": lab.event, **k})
        steps += clip_steps
        per_clip[clip] = aggregate([track_counts(t) for t in tracks.values()])
        if clip_steps:
            per_clip[clip]["jitter"] = summarise(clip_steps)
    return {
        "source": f"mediapipe on {clips_dir.name} at {size}",
        "jitter": summarise(steps),
        **aggregate(counts),
        "confidence": confidence(all_tracks),
        "turns": turns,
        "turns_toward_camera": turn_summary([k for k in turns if k["event"] == TURN_EVENTS[0]]),
        "per_clip": per_clip,
    }


def _cached(video: Path, size: str, cache_dir: Path | None) -> pd.DataFrame | None:
    """The cached keypoints of ``video`` even when its mtime changed since (a re-mounted
    footage folder): the same name, size and byte count."""
    from readtheroom.formats.keypoints import read_keypoints

    if cache_dir is None:
        return None
    found = sorted(
        cache_dir.glob(f"{video.stem}.{size}.mediapipe.{video.stat().st_size}-*.parquet")
    )
    return read_keypoints(found[-1]) if found else None


def measure_sim(profile: str, episodes: int = 40) -> dict[str, Any]:
    from readtheroom.sim import SimConfig, plan_dataset, simulate_episode

    sims = [simulate_episode(p) for p in plan_dataset(SimConfig(profile=profile))[:episodes]]
    return {
        "source": f"simulator, profile {profile}, first {episodes} episodes of seed 0",
        **measure_episodes(sims),
    }


def measure_episodes(sims: list[Any]) -> dict[str, Any]:
    """The same statistics on simulated episodes (``sim.SimulatedEpisode``)."""
    steps: list[np.ndarray] = []
    counts: list[dict[str, float]] = []
    all_tracks: list[Track] = []
    turns: list[dict[str, float]] = []
    for sim in sims:
        plan = sim.plan
        for p, mo, pr in zip(plan.people, sim.motions, sim.projected, strict=True):
            g = sim.keypoints[sim.keypoints["track_id"] == p.person_id]
            if p.role == "bystander" or len(g) < 10:
                continue
            tr = Track(g)
            counts.append(track_counts(tr))
            all_tracks.append(tr)
            steps.append(jitter_steps(tr, sim_still(mo, pr, tr.ks)))
            if math.isfinite(mo.t_gaze_turn_s):
                # measured like the real turns: from the noisy keypoints' yaw estimate
                t0 = mo.events.t_gaze_s
                k = turn_kinematics([tr], t0, 2 * mo.t_gaze_turn_s - t0)
                if k is not None:
                    turns.append(k)
    return {
        "jitter": summarise(steps),
        **aggregate(counts),
        "confidence": confidence(all_tracks),
        "gaze_shifts": turn_summary(turns),
    }


def turn_summary(turns: list[dict[str, Any]], min_deg: float = 15.0) -> dict[str, Any]:
    """10th / 50th / 90th percentiles of turns toward the camera of ``min_deg`` or more."""
    big = [k for k in turns if k["yaw_start_deg"] - k["yaw_end_deg"] >= min_deg]
    out: dict[str, Any] = {"turns": len(big), "of": len(turns)}
    for key in ("amplitude_deg", "peak_speed_dps", "rise_10_90_s"):
        v = [k[key] for k in big]
        out[key] = [_r(np.percentile(v, q), 2) for q in (10, 50, 90)] if v else []
    return out


def sim_still(motion: Any, projected: Any, ks: np.ndarray) -> np.ndarray:
    """Grid points where the simulated head is still and toward the camera (truth)."""
    rate = np.degrees(np.abs(np.gradient(np.unwrap(motion.head_yaw_rad)))) * FPS
    prate = np.degrees(np.abs(np.gradient(motion.head_pitch_rad))) * FPS
    frontal = projected.face_facing > math.cos(math.radians(35))
    still = (rate < 8) & (prate < 8) & frontal
    return np.asarray(still[np.clip(ks, 0, len(still) - 1)])


def _r(v: float, nd: int = 4) -> float:
    return round(float(v), nd)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--clips", type=Path, default=REALDATA)
    ap.add_argument("--cache-dir", type=Path, default=None)
    ap.add_argument("--size", default="native")
    ap.add_argument("--sim", action="append", default=[], help="also measure this profile")
    ap.add_argument("--no-real", action="store_true")
    ap.add_argument("--out", type=Path, default=None, help="write the real figures here (JSON)")
    args = ap.parse_args()
    result: dict[str, Any] = {}
    if not args.no_real:
        result["real"] = measure_real(args.clips, args.cache_dir, args.size)
        if args.out is not None:
            args.out.write_text(json.dumps(result["real"], indent=1) + "\n")
    for profile in args.sim:
        result[f"sim_{profile}"] = measure_sim(profile)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
