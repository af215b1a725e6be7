"""The paper's Stage I figures: baseline comparison bars, the histogram of distances at
gaze-shift preambles (appendix "Proxemics"), the velocity signals of one detected glance.
Matplotlib with the Agg backend; every PNG is written atomically."""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from readtheroom.atomic import write_bytes
from readtheroom.formats.keypoints import keypoint_arrays, read_keypoints
from readtheroom.formats.manifest import Dataset, EpisodeEntry
from readtheroom.records import PreambleEvent, TriggerKind
from readtheroom.stage1.config import GateConfig
from readtheroom.stage1.detectors import Detector
from readtheroom.stage1.features import HEAD_FEATURE_NAMES, N_HEAD, head_pixel_features
from readtheroom.stage1.windows import resample_track

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from readtheroom.evaluation.stage1 import Stage1Result


def _figure(w: float = 7.0, h: float = 4.0) -> Figure:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    return Figure(figsize=(w, h), dpi=120)


def _save(fig: Figure, path: str | os.PathLike[str]) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    write_bytes(path, buf.getvalue())
    return Path(path)


def plot_baselines(metrics: dict[str, Any], path: str | os.PathLike[str]) -> Path:
    """Stage I against the distance-only baseline (paper Fig. "baseline"), plus calls."""
    fig = _figure(9.0, 4.0)
    ax, ax2 = fig.subplots(1, 2, gridspec_kw={"width_ratios": [3, 1.4]})
    keys = ("candidates", "true_candidates", "main_selected", "correct_timing")
    labels = ("candidates", "true\ncandidates", "main\nselected", "correct\ntiming")
    x = np.arange(len(keys))
    for off, name, colour in ((-0.2, "gate", "tab:blue"), (0.2, "distance_only", "tab:orange")):
        vals = [metrics[name][k] for k in keys]
        bars = ax.bar(
            x + off, vals, 0.4, label="Stage I" if name == "gate" else "distance-only", color=colour
        )
        ax.bar_label(bars, fontsize=8)
    gt = metrics["ground_truth_interactants"]
    ax.axhline(gt, color="grey", ls="--", lw=1)
    ax.text(
        len(keys) - 0.5,
        gt,
        f"ground-truth interactants ({gt})",
        ha="right",
        va="bottom",
        fontsize=8,
    )
    ax.set_xticks(x, labels)
    ax.set_ylabel("people / episodes")
    ax.legend(fontsize=8, loc="lower right")
    ax.set_ylim(
        0, max(gt, *(metrics[n][k] for n in ("gate", "distance_only") for k in keys)) * 1.15
    )
    ax.set_title(f"Stage I vs distance-only ({metrics['episodes']} test episodes)", fontsize=10)
    calls = [
        metrics["gate"]["calls"]["total"],
        metrics["distance_only"]["calls"]["total"],
        metrics["every_2s"]["calls"]["total"],
    ]
    bars = ax2.bar(
        ["Stage I", "distance\nonly", "every\n2 s"],
        calls,
        color=["tab:blue", "tab:orange", "tab:grey"],
    )
    ax2.bar_label(bars, fontsize=8)
    ax2.set_title("VLM calls", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def plot_preamble_distances(distances_m: list[float], path: str | os.PathLike[str]) -> Path:
    """Histogram of the mean robot distance over each annotated gaze-shift preamble."""
    fig = _figure(6.0, 3.6)
    ax = fig.subplots()
    d = np.asarray(distances_m, dtype=np.float64)
    ax.hist(d, bins=[0.25 * i for i in range(21)], color="tab:blue", edgecolor="white")
    ax.axvline(1.2, color="tab:red", ls="--", lw=1, label="1.2 m (personal zone)")
    if len(d):
        ax.axvline(float(np.median(d)), color="black", lw=1, label=f"median {np.median(d):.2f} m")
    ax.set_xlabel("average distance to the robot (m)")
    ax.set_ylabel("number of people")
    ax.set_title(f"Distance at gaze-shift preambles (n = {len(d)})", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def _velocities(
    dataset: Dataset, episode: EpisodeEntry, event: PreambleEvent, cfg: GateConfig
) -> tuple[np.ndarray, np.ndarray] | None:
    """Grid frames and per-frame velocities of the seven features, 2 s around an event."""
    kp = read_keypoints(dataset.path(episode, "keypoints"))
    kp = kp[kp["track_id"] == event.track_id]
    xy, conf = keypoint_arrays(kp)
    px = head_pixel_features(xy, conf, cfg.min_conf)
    ks, grid = resample_track(kp["t_s"].to_numpy(dtype=np.float64), px, cfg.fps, cfg.max_gap_s)
    t = ks / cfg.fps
    m = (t >= event.t_start_s - 2.0) & (t <= event.t_end_s + 2.0)
    if m.sum() < 3 or np.isnan(grid[m, N_HEAD]).all():
        return None
    seg = grid[m]
    feats = seg[:, :N_HEAD].copy()
    feats[:, :6] /= float(np.nanmedian(seg[:, N_HEAD]))
    return ks[m][1:], np.diff(feats, axis=0)


def plot_glance(
    result: Stage1Result,
    dataset: Dataset,
    detector: Detector,
    config: GateConfig | None,
    path: str | os.PathLike[str],
) -> Path | None:
    """Velocity signals around the best-scored gaze event of a true interactant."""
    cfg = config or GateConfig(fps=detector.fps, window_s=detector.window_s)
    by_ep = {e.episode_id: e for e in dataset.episodes}
    candidates = [
        ev
        for ev in result.events.get("gate", [])
        if ev.kind is TriggerKind.GAZE
        and ev.recording in by_ep
        and any(p.person_id == ev.track_id and p.interactant for p in by_ep[ev.recording].people)
    ]
    # Of the ten best-scored glances, show the one with the fewest missing samples.
    best: tuple[float, float, PreambleEvent, np.ndarray, np.ndarray] | None = None
    for ev in sorted(candidates, key=lambda e: -e.score)[:10]:
        signal = _velocities(dataset, by_ep[ev.recording], ev, cfg)
        if signal is None:
            continue
        frames, vel = signal
        complete = float(np.isfinite(vel).mean())
        if best is None or (complete, ev.score) > best[:2]:
            best = (complete, ev.score, ev, frames, vel)
    if best is None:
        return None
    _, _, event, frames, vel = best
    fig = _figure(8.0, 4.0)
    ax = fig.subplots()
    styles = {
        "left_ear_nose_x": ("tab:green", "--"),
        "left_ear_nose_y": ("tab:green", "-"),
        "right_ear_nose_x": ("tab:red", "--"),
        "right_ear_nose_y": ("tab:red", "-"),
        "eye_separation": ("tab:blue", "-"),
        "ear_separation": ("tab:brown", "-"),
        "ear_symmetry": ("gold", "-"),
    }
    for i, name in enumerate(HEAD_FEATURE_NAMES):
        colour, ls = styles[name]
        ax.plot(frames, vel[:, i], color=colour, ls=ls, lw=1.2, label=name.replace("_", " "))
    k0, k1 = event.t_start_s * cfg.fps, event.t_end_s * cfg.fps
    ax.axvspan(
        k0, k1, color="tab:green", alpha=0.12, label=f"detected window (p = {event.score:.2f})"
    )
    ax.axhline(0, color="grey", lw=0.6)
    ax.set_xlabel(f"frame ({cfg.fps:g} fps grid)")
    ax.set_ylabel("velocity (torso lengths / frame)")
    ax.set_title(
        f"Velocity signals of a detected glance: {event.recording}, person {event.track_id}",
        fontsize=10,
    )
    ax.legend(fontsize=7, ncol=2, loc="upper left")
    fig.tight_layout()
    return _save(fig, path)
