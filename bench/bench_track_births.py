"""Does a track's birth make a turn? (issue 14, session 7: the events at 1.93 s.)

    .venv/bin/python -m bench.bench_track_births --cache-dir /tmp/s1fa/kpcache \
        --out /tmp/s1fa/births [--frames]

Reads the keypoints and face-mesh sidecars ``readtheroom eval realdata`` cached (pose
runs only for clips missing from the cache) and measures, on every labelled clip:

- ``settle``: per track, the median and largest step per 15 fps frame of the keypoint
  torso length (relative), the ears' yaw estimate and the face mesh's angle from the
  camera, in the first ``settle_s`` of the track (``stage1.windows.settling``: the
  pose estimator re-initialising) and over the next 1.9 s. A birth transient is a
  signal that steps more in the first than in the second.
- ``rebirths``: every track cut at every 0.5 s (from 1 s in to 2 s before its end):
  0.4 s of its rows dropped (lost: more than ``max_gap_s``) and the rest either kept
  under its id (found again) or given a new one (re-identified). Events of the cut table
  within a window's length after the re-birth, with no event of the whole track within
  1 s, are events made by being born (:func:`rebirth_events`).
- ``later_births``: the two events at 1.93 s (two_girls_turns' left girl,
  seated_woman_companion) with the track's first rows dropped, as if it were born later
  (:func:`born_at`), and with the head-pose stream blanked over the settle like the
  keypoints.

- ``restarts`` (with ``--restart-every S``): real births. Pose and face mesh run again
  from every ``S`` seconds of each clip, for a window's length plus the settle
  (:func:`restart_events`), so mediapipe starts from nothing there, as it does on a
  new person; the first windows' events are compared with the whole clip's (a slice
  track is the whole clip's track whose nose is nearest over the slice).

``--rebirths-only DETECTOR [--head-pose none]`` runs the synthetic re-births alone, for
another detector (a model file of ``readtheroom train``) or on keypoints only.

Writes ``births.json``, per-frame traces of those two tracks over 0-3 s
(``<clip>.birth_trace.png``), and with ``--frames`` a strip of video frames
(``<clip>.frames.jpg``) in ``--out``, never in the repository.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from readtheroom.evaluation.realdata import labels_by_clip, read_labels
from readtheroom.evaluation.realdata_keypoints import clip_keypoints
from readtheroom.formats.keypoints import HEAD_POSE_COLUMNS, keypoint_arrays
from readtheroom.stage1 import GateConfig, load_detector
from readtheroom.stage1.features import head_pixel_features, head_yaw_deg, off_axis_deg
from readtheroom.stage1.gate import WindowScorer, detect_events
from readtheroom.stage1.windows import settling, track_windows

REALDATA = Path(__file__).resolve().parents[1].parent / "shared" / "realdata"
# The two tracks whose first complete window fires (main 913e143, both sizes).
FIRST_WINDOW_EVENTS = (("two_girls_turns.mp4", 1), ("seated_woman_companion.mp4", 1))
FRAME_TIMES_S = (0.0, 0.3, 0.6, 0.8, 1.0, 1.2, 1.5, 1.8, 2.0, 2.5)


@dataclass(frozen=True)
class RebirthEvent:
    track_id: int
    cut_s: float  # rows in (cut_s, cut_s + gap_s] dropped
    reborn_s: float
    new_id: bool  # re-identified under a new id (else found again under its own)
    t_trigger_s: float
    score: float


def _track_ids(kp: pd.DataFrame) -> list[int]:
    return [int(t) for t in np.unique(kp["track_id"].to_numpy(dtype=np.int64))]


def track_signals(track: pd.DataFrame) -> dict[str, np.ndarray]:
    """Per frame of one track (time order): torso length, |ear yaw|, face off-axis."""
    xy, conf = keypoint_arrays(track)
    px = head_pixel_features(xy, conf)
    head = px[:, :7].copy()
    head[:, :6] /= px[:, 7:8]
    if all(c in track.columns for c in HEAD_POSE_COLUMNS[:2]):
        off = off_axis_deg(track[HEAD_POSE_COLUMNS[0]], track[HEAD_POSE_COLUMNS[1]])
    else:
        off = np.full(len(track), np.nan)
    return {
        "t_s": track["t_s"].to_numpy(dtype=np.float64),
        "torso_px": px[:, 7],
        "ear_yaw_deg": np.abs(head_yaw_deg(head)),
        "off_axis_deg": off,
    }


def settle_steps(
    kp: pd.DataFrame, config: GateConfig, after_s: float = 1.9
) -> list[dict[str, Any]]:
    """Steps per 15 fps frame during each track's settle and over the ``after_s`` after it."""
    rows: list[dict[str, Any]] = []
    for tid in _track_ids(kp):
        track = kp[kp["track_id"] == tid]
        if len(track) < 30:
            continue
        s = track_signals(track.sort_values("t_s"))
        t = s["t_s"]
        per_step = np.diff(t) * config.fps
        early = settling(t, config.max_gap_s, config.settle_s)[1:]
        late = ~early & (t[1:] - t[0] < config.settle_s + after_s)
        steps = {
            "torso_rel": np.abs(np.diff(np.log(s["torso_px"]))) / per_step,
            "ear_yaw_deg": np.abs(np.diff(s["ear_yaw_deg"])) / per_step,
            "off_axis_deg": np.abs(np.diff(s["off_axis_deg"])) / per_step,
        }
        for name, a in steps.items():
            e, lt = a[early & np.isfinite(a)], a[late & np.isfinite(a)]
            if len(e) == 0 or len(lt) == 0:
                continue
            rows.append(
                {
                    "track_id": tid,
                    "signal": name,
                    "settle_median": float(np.median(e)),
                    "settle_max": float(e.max()),
                    "after_median": float(np.median(lt)),
                    "after_max": float(lt.max()),
                }
            )
    return rows


def rebirth_events(
    kp: pd.DataFrame,
    detector: WindowScorer,
    config: GateConfig,
    gap_s: float = 0.4,
    step_s: float = 0.5,
) -> tuple[int, list[RebirthEvent]]:
    """(cuts made, events at a re-birth that the whole track has no event within 1 s of)."""
    whole = [(e.track_id, e.t_trigger_s) for e in detect_events(kp, detector, config)]
    new_base = int(kp["track_id"].max()) + 1000
    cuts = 0
    found: list[RebirthEvent] = []
    for tid in _track_ids(kp):
        track = kp[kp["track_id"] == tid]
        t0, t1 = float(track["t_s"].min()), float(track["t_s"].max())
        for cut in np.arange(t0 + 1.0, t1 - config.window_s, step_s):
            own = (kp["track_id"] == tid).to_numpy()
            t = kp["t_s"].to_numpy()
            df = kp[~(own & (t > cut) & (t <= cut + gap_s))].copy()
            for new_id in (False, True):
                cut_df = df
                if new_id:
                    cut_df = df.copy()
                    later = (cut_df["track_id"] == tid) & (cut_df["t_s"] > cut)
                    cut_df.loc[later, "track_id"] = new_base + tid
                cuts += 1
                reborn = float(cut + gap_s)
                for e in detect_events(cut_df, detector, config):
                    orig = tid if e.track_id == new_base + tid else e.track_id
                    if not reborn <= e.t_trigger_s <= reborn + config.window_s + 0.1:
                        continue
                    if any(w == orig and abs(wt - e.t_trigger_s) <= 1.0 for w, wt in whole):
                        continue
                    found.append(
                        RebirthEvent(orig, float(cut), reborn, new_id, e.t_trigger_s, e.score)
                    )
    return cuts, found


def _nearest_track(whole: pd.DataFrame, part: pd.DataFrame) -> int | None:
    """The track of ``whole`` whose nose is nearest to ``part``'s over their shared frames."""
    both = part[["frame", "nose_x", "nose_y"]].merge(
        whole[["frame", "track_id", "nose_x", "nose_y"]], on="frame", suffixes=("", "_w")
    )
    if len(both) == 0:
        return None
    both["d"] = np.hypot(both["nose_x"] - both["nose_x_w"], both["nose_y"] - both["nose_y_w"])
    per_track = both.groupby("track_id")["d"].median()
    return int(per_track.index.to_numpy(dtype=np.int64)[int(np.argmin(per_track.to_numpy()))])


def restart_events(
    video: Path,
    whole: pd.DataFrame,
    detector: WindowScorer,
    config: GateConfig,
    every_s: float,
) -> list[dict[str, Any]]:
    """Pose (and face mesh) run afresh from every ``every_s`` s of ``video`` (native size)
    for a window plus the settle; per restart, the slice's events and whether the whole
    clip has an event of the same track within 1 s of each."""
    from readtheroom.evaluation.realdata_keypoints import ResizedVideo
    from readtheroom.perception import extract_keypoints

    source = ResizedVideo(video, None)
    whole_events = [(e.track_id, e.t_trigger_s) for e in detect_events(whole, detector, config)]
    span = config.window_s + config.settle_s
    out: list[dict[str, Any]] = []
    for t0 in np.arange(0.5, source.duration_s - span, every_s):
        part = extract_keypoints(
            source, "mediapipe", start_s=float(t0), end_s=float(t0 + span), head_pose="facemesh"
        )
        if len(part) == 0:
            out.append({"start_s": float(t0), "events": []})
            continue
        events = []
        for e in detect_events(part, detector, config):
            tid = _nearest_track(whole, part[part["track_id"] == e.track_id])
            matched = any(w == tid and abs(wt - e.t_trigger_s) <= 1.0 for w, wt in whole_events)
            events.append(
                {
                    "track_id": tid,
                    "t_trigger_s": e.t_trigger_s,
                    "score": e.score,
                    "in_whole": matched,
                }
            )
        out.append({"start_s": float(t0), "events": events})
    return out


def born_at(kp: pd.DataFrame, track_id: int, t_s: float) -> pd.DataFrame:
    """``kp`` with the track's rows before ``t_s`` dropped (the track born then)."""
    return kp[~((kp["track_id"] == track_id) & (kp["t_s"] < t_s - 1e-6))]


def stream_settled(kp: pd.DataFrame, track_id: int, config: GateConfig) -> pd.DataFrame:
    """``kp`` with the head-pose stream blanked over the track's settle, like the keypoints."""
    out = kp.copy()
    own = out["track_id"] == track_id
    rows = own & (out["t_s"] < out.loc[own, "t_s"].min() + config.settle_s - 1e-6)
    out.loc[rows, list(HEAD_POSE_COLUMNS)] = np.nan
    return out


def _events(kp: pd.DataFrame, track_id: int, det: WindowScorer, cfg: GateConfig) -> list[Any]:
    return [
        [round(e.t_trigger_s, 3), round(e.score, 3)]
        for e in detect_events(kp, det, cfg)
        if e.track_id == track_id and e.t_trigger_s < 3.5
    ]


def plot_birth_trace(
    kp: pd.DataFrame, track_id: int, det: WindowScorer, cfg: GateConfig, title: str, path: Path
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    track = kp[kp["track_id"] == track_id].sort_values("t_s")
    s = track_signals(track)
    tw = next(w for w in track_windows(kp, cfg) if w.track_id == track_id)
    score = det.score_windows(tw.X)
    t0 = float(s["t_s"][0])
    fig = Figure(figsize=(6.4, 3.6), dpi=80)
    ax, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    for a in (ax, ax2):
        a.axvspan(t0, t0 + cfg.settle_s, color="0.85", lw=0)
        a.tick_params(labelsize=7)
    yaw = track[HEAD_POSE_COLUMNS[0]].to_numpy()
    pitch = track[HEAD_POSE_COLUMNS[1]].to_numpy()
    ax.plot(s["t_s"], s["off_axis_deg"], lw=1.4, label="face mesh: angle from camera")
    ax.plot(s["t_s"], pitch, lw=0.8, label="face mesh: pitch (> 0 chin down)")
    ax.plot(s["t_s"], yaw, lw=0.8, label="face mesh: yaw")
    ax.plot(s["t_s"], s["ear_yaw_deg"], lw=0.8, ls=":", label="ears: |yaw|")
    ax.set_ylabel("deg", fontsize=8)
    ax.legend(fontsize=6, frameon=False, loc="upper right")
    ax.set_title(title, fontsize=8)
    ax2.plot(s["t_s"], s["torso_px"] / np.median(s["torso_px"]), lw=0.8, label="torso / median")
    ax2.plot(tw.t_s, score, lw=1.2, label="geometric score")
    ax2.axhline(0.5, color="k", lw=0.5, ls="--")
    ax2.legend(fontsize=6, frameon=False, loc="upper right")
    ax2.set_xlim(t0, t0 + 3.0)
    ax2.set_xlabel("time (s); grey: the keypoints' settle (masked)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)


def head_box(kp: pd.DataFrame, track_id: int) -> tuple[int, int, int]:
    """A fixed square ``(x0, y0, side)`` around a track's head: its median nose, one
    median torso length wide (the same box in every frame of a strip)."""
    s = track_signals(kp[kp["track_id"] == track_id])
    nose_x = float(kp.loc[kp["track_id"] == track_id, "nose_x"].median())
    nose_y = float(kp.loc[kp["track_id"] == track_id, "nose_y"].median())
    side = round(float(np.nanmedian(s["torso_px"])))
    return round(nose_x - side / 2), round(nose_y - 0.45 * side), side


def frame_strip(
    video: Path,
    path: Path,
    times_s: tuple[float, ...],
    box: tuple[int, int, int] | None = None,
    height_px: int = 220,
) -> None:
    """Frames of ``video`` at ``times_s`` (cut to ``box``), side by side, time-stamped."""
    import cv2

    from readtheroom.perception.head_pose import cut_square

    cap = cv2.VideoCapture(str(video))
    fps = cap.get(cv2.CAP_PROP_FPS)
    tiles = []
    for t in times_s:
        cap.set(cv2.CAP_PROP_POS_FRAMES, round(t * fps))
        ok, frame = cap.read()
        if not ok:
            continue
        if box is not None:
            frame = cut_square(np.asarray(frame, dtype=np.uint8), *box)
        w = round(frame.shape[1] * height_px / frame.shape[0])
        tile = cv2.resize(frame, (w, height_px), interpolation=cv2.INTER_AREA)
        cv2.putText(tile, f"{t:.1f} s", (6, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 255, 255), 2)
        tiles.append(tile)
    cap.release()
    half = (len(tiles) + 1) // 2
    rows = [np.hstack(tiles[:half]), np.hstack(tiles[half:])]
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0))) for r in rows]
    cv2.imwrite(str(path), np.vstack(rows), [cv2.IMWRITE_JPEG_QUALITY, 80])


def all_rebirths(
    clips: Path, cache_dir: Path | None, size: str, det: WindowScorer, head_pose: str | None
) -> dict[str, Any]:
    """:func:`rebirth_events` on every labelled clip, with totals."""
    cfg = GateConfig()
    per_clip: dict[str, Any] = {}
    total_cuts, total_found = 0, 0
    for clip in labels_by_clip(read_labels(clips / "labels.csv")):
        kp = clip_keypoints(clips / clip, size, cache_dir, head_pose=head_pose)
        cuts, found = rebirth_events(kp, det, cfg)
        total_cuts += cuts
        total_found += len(found)
        per_clip[clip] = {"cuts": cuts, "events": [e.__dict__ for e in found]}
    return {"rebirths": per_clip, "rebirths_total": {"cuts": total_cuts, "events": total_found}}


def measure(
    clips: Path, cache_dir: Path | None, size: str, out: Path, frames: bool
) -> dict[str, Any]:
    cfg = GateConfig()
    det = load_detector("geometric")
    labels = labels_by_clip(read_labels(clips / "labels.csv"))
    result: dict[str, Any] = {"size": size, "settle": {}, "later_births": {}}
    for clip in labels:
        kp = clip_keypoints(clips / clip, size, cache_dir, head_pose="facemesh")
        result["settle"][clip] = settle_steps(kp, cfg)
    result.update(all_rebirths(clips, cache_dir, size, det, "facemesh"))
    for clip, tid in FIRST_WINDOW_EVENTS:
        kp = clip_keypoints(clips / clip, size, cache_dir, head_pose="facemesh")
        result["later_births"][clip] = {
            "as_is": _events(kp, tid, det, cfg),
            "stream_settled": _events(stream_settled(kp, tid, cfg), tid, det, cfg),
            **{
                f"born_{t:.1f}_s": _events(born_at(kp, tid, t), tid, det, cfg)
                for t in (0.2, 0.4, 0.6, 0.8)
            },
        }
        stem = Path(clip).stem
        title = f"{clip} ({size}), track {tid}: the first 3 s"
        plot_birth_trace(kp, tid, det, cfg, title, out / f"{stem}.{size}.birth_trace.png")
        if frames:
            box = head_box(kp, tid)
            frame_strip(clips / clip, out / f"{stem}.frames.jpg", FRAME_TIMES_S, box)
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--clips", type=Path, default=REALDATA)
    ap.add_argument("--cache-dir", type=Path, default=None)
    ap.add_argument("--size", default="native")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--frames", action="store_true", help="also write frame strips (JPEG)")
    ap.add_argument(
        "--restart-every",
        type=float,
        default=0.0,
        help="only measure real births: pose from every S s of each clip (slow)",
    )
    ap.add_argument(
        "--rebirths-only",
        metavar="DETECTOR",
        default=None,
        help="only the synthetic re-births, with this detector (geometric or a model file)",
    )
    ap.add_argument("--head-pose", choices=("facemesh", "none"), default="facemesh")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if args.rebirths_only is not None:
        head = None if args.head_pose == "none" else args.head_pose
        det = load_detector(args.rebirths_only)
        res = all_rebirths(args.clips, args.cache_dir, args.size, det, head)
        print(json.dumps(res, indent=1))
        return
    if args.restart_every > 0:
        cfg, det = GateConfig(), load_detector("geometric")
        restarts = {}
        for clip in labels_by_clip(read_labels(args.clips / "labels.csv")):
            whole = clip_keypoints(
                args.clips / clip, "native", args.cache_dir, head_pose="facemesh"
            )
            restarts[clip] = restart_events(args.clips / clip, whole, det, cfg, args.restart_every)
            print(clip, json.dumps(restarts[clip]), flush=True)
        (args.out / "births.restarts.json").write_text(json.dumps(restarts, indent=1) + "\n")
        return
    result = measure(args.clips, args.cache_dir, args.size, args.out, args.frames)
    (args.out / f"births.{args.size}.json").write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps({k: result[k] for k in ("rebirths_total", "later_births")}, indent=1))


if __name__ == "__main__":
    main()
