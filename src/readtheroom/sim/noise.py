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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from readtheroom.records import KP
from readtheroom.sim.body import FX_PX, Projected
from readtheroom.sim.scenario import HEIGHT_PX, WIDTH_PX

FACE = [KP["nose"], KP["left_eye"], KP["right_eye"]]
EARS = [KP["left_ear"], KP["right_ear"]]
BODY = list(range(5, 17))
# Jitter scales, fractions of the apparent head width (body: of the shoulder width),
# calibrated against mediapipe Pose on the real clips (docs/simulator.md).
FACE_JITTER = 0.0025
EAR_JITTER = 0.0035
BODY_JITTER = 0.003
SHARED_JITTER = 0.004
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


def add_noise(pr: Projected, rng: np.random.Generator) -> NoisyKeypoints:
    xy = pr.xy_px.copy()
    n = xy.shape[0]
    h = 2.0 * pr.head_radius_px[:, None, None]  # apparent head width, px
    b = (FX_PX * 0.4 / np.maximum(pr.torso_depth_m, 0.2))[:, None, None]  # shoulder width
    ear_occ = np.clip((0.3 - pr.ear_facing) / 0.9, 0.0, 1.0)  # (T, 2): 0 visible, 1 hidden
    sigma = np.zeros((n, 17, 1))
    sigma[:, FACE] = FACE_JITTER * h
    sigma[:, EARS] = EAR_JITTER * h * (1.0 + 1.5 * ear_occ[:, :, None])
    sigma[:, BODY] = BODY_JITTER * b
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
    # an ear behind the head is not reported; one in view almost always is
    p_drop[:, EARS] = 0.002 + np.clip(ear_occ - 0.5, 0, None) ** 2
    p_drop[:, FACE] = 0.003 + 0.2 * np.clip(-face, 0, 1)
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
    conf[missing] = 0.0
    xy[missing] = np.nan
    valid = ~missing
    far_miss = (pr.torso_depth_m > 6.0) & (rng.random(n) < 0.15)
    present = (valid.sum(1) >= 5) & (pr.torso_depth_m > 0.3) & ~far_miss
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
