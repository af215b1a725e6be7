"""Pose-estimator-like noise on projected keypoints.

What a 2D pose estimator does to a person's keypoints at 15 fps, scaled with the
apparent head size ``h`` (pixels), which is what sets its error in practice:

- per-keypoint jitter: white (under 1 % of h, 0.2 px at least) plus a short-memory part (AR(1),
  rho 0.75: estimators smooth over a few frames) and a slow drift (rho 0.995);
- one shared jitter per person (the detector's box wobbles, every keypoint follows);
- ears: 1.5 times the jitter of the eyes, more as the ear turns away (self-occlusion),
  confidence falling with it, dropouts (NaN, conf 0) that persist a few frames,
  and occasional spurious jumps of half a head for 1-3 frames;
- keypoints outside the image are missing; people beyond 6 m are missed now and then.

That is the ``paper`` profile. The ``hard`` profile (sim/profiles.py) takes its figures
from mediapipe on real footage instead: smaller jitter, confidence about 0.999 whatever
the view, almost no dropouts and no jumps, but mirrored back views, track births that
settle, people lost behind passers-by, hips hidden by tables.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from readtheroom.records import KP
from readtheroom.sim.body import FX_PX, Projected
from readtheroom.sim.profiles import PAPER, Profile
from readtheroom.sim.scenario import FPS, HEIGHT_PX, WIDTH_PX

FACE = [KP["nose"], KP["left_eye"], KP["right_eye"]]
EARS = [KP["left_ear"], KP["right_ear"]]
BODY = list(range(5, 17))
# Jitter scales per profile (sim/profiles.py); the shared part is the same in both.
SHARED_JITTER = 0.004
# left/right keypoint pairs of COCO-17, swapped when the estimator mirrors a skeleton
MIRROR = np.array([0, 2, 1, 4, 3, 6, 5, 8, 7, 10, 9, 12, 11, 14, 13, 16, 15])
HIPS = [KP["left_hip"], KP["right_hip"]]
PIXEL_FLOOR_PX = 0.03


@dataclass(frozen=True, slots=True)
class NoisyKeypoints:
    xy_px: np.ndarray  # (T, 17, 2), NaN where missing
    conf: np.ndarray  # (T, 17), 0 where missing
    present: np.ndarray  # (T,) bool: the person is detected in this frame
    bbox_xyxy_px: np.ndarray  # (T, 4)


def ar1(rng: np.random.Generator, shape: tuple[int, ...], rho: float) -> np.ndarray:
    """Unit-variance AR(1) series along axis 0."""
    burn = 60 if rho < 0.99 else 300
    e = rng.normal(size=(shape[0] + burn, *shape[1:]))
    y = lfilter([np.sqrt(1 - rho * rho)], [1.0, -rho], e, axis=0)
    return np.asarray(y[burn:])


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return np.asarray(1.0 / (1.0 + np.exp(-x)))


def _sticky(rng: np.random.Generator, p_start: np.ndarray, p_stay: float) -> np.ndarray:
    """Dropout mask: starts with probability ``p_start``, persists with ``p_stay``."""
    n = p_start.shape[0]
    u = rng.random(p_start.shape)
    out = np.zeros(p_start.shape, bool)
    prev = np.zeros(p_start.shape[1:], bool)
    for i in range(n):
        prev = np.where(prev, u[i] < p_stay, u[i] < p_start[i])
        out[i] = prev
    return out


def _spans(rng: np.random.Generator, p_start: np.ndarray, min_s: float, max_s: float) -> np.ndarray:
    """Frames inside spans that start with probability ``p_start`` (T,) and last
    ``min_s``-``max_s`` seconds."""
    n = len(p_start)
    out = np.zeros(n, bool)
    for i in np.flatnonzero(rng.random(n) < p_start):
        out[i : i + max(1, round(float(rng.uniform(min_s, max_s)) * FPS))] = True
    return out


def _estimator_quirks(
    pr: Projected,
    rng: np.random.Generator,
    prof: Profile,
    xy: np.ndarray,
    conf: np.ndarray,
    far_miss: np.ndarray,
    missing: np.ndarray,
    b: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What mediapipe does on real footage beyond jitter (sim/profiles.py, HARD)."""
    n = xy.shape[0]
    # confidence about 0.999 for every landmark, hidden or not: 1 - lognormal with the
    # measured median (0.999) and 5th percentile (0.985)
    conf = 1.0 - np.minimum(0.99, 0.001 * np.exp(1.65 * rng.normal(size=conf.shape)))
    # back views mirrored into front views for 0.2-1.5 s (the woman walking off in
    # backs_to_camera.mp4): every left/right pair swaps
    back = pr.face_facing < -0.3
    mirrored = _spans(rng, np.where(back, prof.mirror_per_s / FPS, 0.0), 0.2, 1.5) & back
    xy[mirrored] = xy[mirrored][:, MIRROR]
    conf[mirrored] = conf[mirrored][:, MIRROR]
    missing[mirrored] = missing[mirrored][:, MIRROR]
    # hips behind a table: reported, with low confidence and loosely placed
    if rng.random() < prof.hidden_hips and float(np.median(pr.world_m[:, HIPS[0], 2])) < 0.6:
        conf[:, HIPS] = rng.uniform(0.05, 0.4, (n, 2))
        xy[:, HIPS] += rng.normal(0, 0.08, (n, 2, 2)) * b
    # someone walks in front of the person: lost for 0.2-0.8 s, a new track after
    lost = _spans(rng, np.full(n, prof.lost_per_s / FPS), 0.2, 0.8)
    return xy, conf, far_miss | lost


def _settle_births(
    rng: np.random.Generator, xy: np.ndarray, present: np.ndarray, size_px: np.ndarray
) -> np.ndarray:
    """A new track's head starts off by a few percent of the torso and settles over
    about 0.5 s (mediapipe's first frame comes from its detector's coarse box)."""
    idx = np.flatnonzero(present)
    if not len(idx):
        return xy
    starts = idx[np.concatenate([[True], np.diff(idx) > 0.3 * FPS])]
    for s in starts:
        k = np.arange(s, min(len(xy), s + int(0.8 * FPS)))
        decay = np.exp(-(k - s) / (0.2 * FPS))[:, None, None]
        jump = rng.normal(0, 1.0, (1, 5, 2)) * size_px[s]
        xy[k, :5] += decay * jump
    return xy


def add_noise(pr: Projected, rng: np.random.Generator, prof: Profile = PAPER) -> NoisyKeypoints:
    xy = pr.xy_px.copy()
    n = xy.shape[0]
    h = 2.0 * pr.head_radius_px[:, None, None]  # apparent head width, px
    b = (FX_PX * 0.4 / np.maximum(pr.torso_depth_m, 0.2))[:, None, None]  # shoulder width
    ear_occ = np.clip((0.3 - pr.ear_facing) / 0.9, 0.0, 1.0)  # (T, 2): 0 visible, 1 hidden
    sigma = np.zeros((n, 17, 1))
    sigma[:, FACE] = prof.face_jitter * h
    sigma[:, EARS] = prof.ear_jitter * h * (1.0 + prof.occluded_ear_gain * ear_occ[:, :, None])
    sigma[:, BODY] = prof.body_jitter * b
    sigma[:, HIPS] *= prof.hip_jitter_gain
    # small people: the estimator's error does not shrink below about 0.2 px
    sigma = np.sqrt(sigma**2 + PIXEL_FLOOR_PX**2)
    # how well the estimator does on this person (clothes, light, blur) varies: mediapipe's
    # resting jitter is 1-2.5x from one real person to the next
    sigma = sigma * float(np.clip(np.exp(rng.normal(0.0, 0.35)), 0.6, 2.5))
    white = rng.normal(size=xy.shape)
    short = ar1(rng, xy.shape, 0.75)
    drift = ar1(rng, xy.shape, 0.995)
    shared = ar1(rng, (n, 1, 2), 0.8)
    xy += sigma * (0.8 * white + 1.0 * short) + 0.5 * sigma * drift + SHARED_JITTER * h * shared
    # spurious jumps: ears mostly, and mostly when self-occluded (the paper's "abrupt,
    # spurious changes"); eyes rarely
    p_jump = np.concatenate([0.0005 + 0.015 * ear_occ, np.full((n, 3), 0.0005)], 1)
    p_jump = p_jump * prof.jump_scale
    for cols, p, size in ((EARS, p_jump[:, :2], 0.4), (FACE, p_jump[:, 2:], 0.25)):
        starts = rng.random((n, len(cols))) < p
        for ti, ci in zip(*np.nonzero(starts), strict=True):
            span = int(rng.integers(1, 4))
            xy[ti : ti + span, cols[ci]] += rng.normal(0, size, 2) * h[ti, 0, 0]
    conf = np.empty((n, 17))
    face = pr.face_facing[:, None]
    conf[:, FACE] = 0.97 * _sigmoid((face + 0.25) * 7.0) + rng.normal(0, 0.02, (n, 3))
    conf[:, EARS] = 0.93 * _sigmoid(5.0 - 8.0 * ear_occ) + rng.normal(0, 0.04, (n, 2))
    conf[:, BODY] = 0.9 + rng.normal(0, 0.03, (n, len(BODY)))
    p_drop = np.zeros((n, 17))
    if prof.confidence_tracks_occlusion:
        # an ear behind the head is not reported; one in view almost always is
        p_drop[:, EARS] = 0.002 + np.clip(ear_occ - 0.5, 0, None) ** 2
        p_drop[:, FACE] = 0.003 + 0.2 * np.clip(-face, 0, 1)
    else:
        # mediapipe reports every landmark of a person it tracks, hidden ones guessed
        p_drop[:, EARS + FACE] = prof.head_dropout
    p_drop[:, BODY] = 0.004
    dropped = _sticky(rng, p_drop, 0.6)
    inside = (
        (xy[..., 0] >= 0)
        & (xy[..., 0] < WIDTH_PX)
        & (xy[..., 1] >= 0)
        & (xy[..., 1] < HEIGHT_PX)
        & (pr.depth_m > 0.15)
    )
    missing = dropped | ~inside
    conf = np.clip(conf, 0.01, 0.999)
    far_miss = (pr.torso_depth_m > 6.0) & (rng.random(n) < 0.15)
    if prof.name != PAPER.name:
        # after every draw of the paper profile, so that profile keeps its datasets
        xy, conf, far_miss = _estimator_quirks(pr, rng, prof, xy, conf, far_miss, missing, b)
    conf[missing] = 0.0
    xy[missing] = np.nan
    valid = ~missing
    present = (valid.sum(1) >= 5) & (pr.torso_depth_m > 0.3) & ~far_miss
    if prof.birth_offset > 0:
        xy = _settle_births(rng, xy, present, prof.birth_offset * b[:, 0, 0])
    bbox = np.full((n, 4), np.nan)
    if present.any():
        x = np.where(valid, xy[..., 0], np.nan)[present]
        y = np.where(valid, xy[..., 1], np.nan)[present]
        r = pr.head_radius_px[present]
        x1, x2 = np.nanmin(x, 1), np.nanmax(x, 1)
        y1, y2 = np.nanmin(y, 1) - 1.3 * r, np.nanmax(y, 1)
        pad = 0.05 * (x2 - x1) + 0.3 * r
        bbox[present] = np.stack(
            [
                np.clip(x1 - pad, 0, WIDTH_PX - 1),
                np.clip(y1 - pad, 0, HEIGHT_PX - 1),
                np.clip(x2 + pad, 0, WIDTH_PX - 1),
                np.clip(y2 + pad, 0, HEIGHT_PX - 1),
            ],
            -1,
        )
    return NoisyKeypoints(xy.astype(np.float32), conf.astype(np.float32), present, bbox)
