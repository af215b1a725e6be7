"""One episode from plan to arrays: timeline, motion, projection, noise, annotations."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from readtheroom.formats.keypoints import KEYPOINT_COLUMNS
from readtheroom.records import COCO17
from readtheroom.sim.annotate import annotate
from readtheroom.sim.behaviour import PersonMotion, build_motion
from readtheroom.sim.body import Projected, project
from readtheroom.sim.noise import NoisyKeypoints, add_noise
from readtheroom.sim.profiles import profile
from readtheroom.sim.scenario import FPS, EpisodePlan
from readtheroom.sim.timeline import Timeline, simulate_timeline


@dataclass(frozen=True, slots=True)
class SimulatedEpisode:
    plan: EpisodePlan
    timeline: Timeline
    motions: tuple[PersonMotion, ...]
    projected: tuple[Projected, ...]
    keypoints: pd.DataFrame
    annotations: pd.DataFrame


def rngs(seed: int, n: int) -> list[np.random.Generator]:
    """Independent streams, so rendering never changes the keypoints of a seed."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]


def keypoint_table(
    plan: EpisodePlan, projected: tuple[Projected, ...], noisy: list[NoisyKeypoints]
) -> pd.DataFrame:
    parts = []
    for p, pr, nk in zip(plan.people, projected, noisy, strict=True):
        idx = np.flatnonzero(nk.present)
        if not len(idx):
            continue
        cols: dict[str, np.ndarray] = {
            "frame": idx.astype(np.int64),
            "t_s": idx / FPS,
            "track_id": np.full(len(idx), p.person_id, np.int64),
            "bbox_x1": nk.bbox_xyxy_px[idx, 0],
            "bbox_y1": nk.bbox_xyxy_px[idx, 1],
            "bbox_x2": nk.bbox_xyxy_px[idx, 2],
            "bbox_y2": nk.bbox_xyxy_px[idx, 3],
            "distance_m": pr.torso_depth_m[idx],
        }
        for k, name in enumerate(COCO17):
            cols[f"{name}_x"] = nk.xy_px[idx, k, 0]
            cols[f"{name}_y"] = nk.xy_px[idx, k, 1]
            cols[f"{name}_conf"] = nk.conf[idx, k]
        parts.append(pd.DataFrame(cols))
    if not parts:
        return pd.DataFrame({c: pd.Series(dtype="float32") for c in KEYPOINT_COLUMNS})
    df = pd.concat(parts, ignore_index=True)
    return df.sort_values(["frame", "track_id"], kind="stable").reset_index(drop=True)


def simulate_episode(plan: EpisodePlan) -> SimulatedEpisode:
    r_tl, r_motion, r_noise, r_annot = rngs(plan.seed, 4)
    prof = profile(plan.profile)
    tl = simulate_timeline(plan, r_tl)
    motions = []
    for p in plan.people:
        others = [
            tl.people_xy_m[q.person_id]
            for q in plan.people
            if q.person_id != p.person_id and q.role != "bystander"
        ]
        motions.append(build_motion(p, tl, others if p.role != "bystander" else [], r_motion, prof))
    projected = tuple(project(m, tl) for m in motions)
    noisy = [add_noise(pr, r_noise, prof) for pr in projected]
    table = keypoint_table(plan, projected, noisy)
    turns = {m.plan.person_id: m.t_gaze_turn_s for m in motions}
    ann = annotate(plan, tl, r_annot, turns)
    return SimulatedEpisode(plan, tl, tuple(motions), projected, table, ann)
