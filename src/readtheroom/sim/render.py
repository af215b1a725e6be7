"""RGB and depth images of an episode: simple figures in a café, drawn with cv2.

People are drawn from their noise-free projected skeletons (a pose estimator run on
these images makes its own errors), far to near, so nearer people occlude farther
ones. The head is a hair-coloured disc with a skin-coloured face shifted toward where
the face points, eyes, nose and ears drawn at their keypoints. The background is a
360-degree panorama of a café, scrolled by the robot's heading; its depth is the
analytic depth of the floor, a wall ring at 6.5 m and the ceiling at 4.5 m, seen through the
tilted camera. Depth is rendered at 1/``scale`` resolution with the people at their
true camera Z (the torso at exactly its ``distance_m``).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from readtheroom.records import KP
from readtheroom.sim.body import CAMERA_TILT_RAD, CY_PX, FX_PX, FY_PX, Projected
from readtheroom.sim.episode import SimulatedEpisode
from readtheroom.sim.scenario import HEIGHT_PX, WIDTH_PX
from readtheroom.sim.timeline import CAMERA_HEIGHT_M

WALL_M = 6.5
CEILING_M = 4.5
PANORAMA_W = round(2 * math.pi * FX_PX)
_LIMBS = (
    ("left_hip", "left_knee", 0.14, "trousers"),
    ("left_knee", "left_ankle", 0.12, "trousers"),
    ("right_hip", "right_knee", 0.14, "trousers"),
    ("right_knee", "right_ankle", 0.12, "trousers"),
)
_ARMS = (
    ("left_shoulder", "left_elbow", 0.09, "shirt"),
    ("left_elbow", "left_wrist", 0.075, "skin"),
    ("right_shoulder", "right_elbow", 0.09, "shirt"),
    ("right_elbow", "right_wrist", 0.075, "skin"),
)


def _row_depth(height: int, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Per image row: camera Z of what the row sees (floor, wall or ceiling), and which."""
    v = (np.arange(height) + 0.5) * scale
    yc = (v - CY_PX) / FY_PX
    ct, st = math.cos(CAMERA_TILT_RAD), math.sin(CAMERA_TILT_RAD)
    up = st - yc * ct  # upward component of the ray with Z = 1
    horiz = ct + yc * st
    wall = WALL_M / horiz
    with np.errstate(divide="ignore"):
        floor = np.where(up < 0, CAMERA_HEIGHT_M / -up, np.inf)
        ceil = np.where(up > 0, (CEILING_M - CAMERA_HEIGHT_M) / up, np.inf)
    z = np.minimum(np.minimum(wall, floor), ceil)
    kind = np.where(z == floor, 0, np.where(z == wall, 1, 2))
    return z.astype(np.float32), kind


def panorama(rng: np.random.Generator) -> np.ndarray:
    """A café all around: floor tiles, a wall with windows, counter, posters, plants."""
    _, kind = _row_depth(HEIGHT_PX, 1.0)
    img = np.zeros((HEIGHT_PX, PANORAMA_W, 3), np.uint8)
    wall_rgb = np.array(rng.integers(150, 225, 3), np.uint8)
    img[kind == 1] = wall_rgb
    img[kind == 2] = (225, 222, 215)
    floor_rows = np.flatnonzero(kind == 0)
    tile = np.array(rng.integers(90, 160, 3), np.uint8)
    img[kind == 0] = tile
    if len(floor_rows):
        top = int(floor_rows[0])
        for k in range(0, PANORAMA_W, 48):
            cv2.line(img, (k, top), (k, HEIGHT_PX), tuple(int(c) - 12 for c in tile), 1)
    wall_rows = np.flatnonzero(kind == 1)
    w0, w1 = int(wall_rows[0]), int(wall_rows[-1])
    x = 0
    while x < PANORAMA_W - 60:
        w = int(rng.integers(50, 160))
        thing = rng.choice(
            ("window", "poster", "counter", "plant", "gap"), p=(0.25, 0.2, 0.25, 0.1, 0.2)
        )
        if thing == "window":
            cv2.rectangle(img, (x, w0 + 5), (x + w, w0 + (w1 - w0) // 2), (185, 215, 235), -1)
            cv2.rectangle(img, (x, w0 + 5), (x + w, w0 + (w1 - w0) // 2), (90, 90, 90), 2)
        elif thing == "poster":
            c = tuple(int(v) for v in rng.integers(40, 230, 3))
            cv2.rectangle(img, (x + 10, w0 + 25), (x + 10 + w // 2, w0 + 25 + w // 2), c, -1)
        elif thing == "counter":
            c = tuple(int(v) for v in rng.integers(60, 140, 3))
            cv2.rectangle(img, (x, w1 - 28), (x + w, w1), c, -1)
            cv2.rectangle(img, (x, w1 - 31), (x + w, w1 - 28), (200, 200, 200), -1)
        elif thing == "plant":
            cv2.rectangle(img, (x + 10, w1 - 14), (x + 28, w1), (120, 70, 40), -1)
            cv2.circle(img, (x + 19, w1 - 24), 14, (50, 120, 50), -1)
        x += w + int(rng.integers(10, 60))
    return img


class Renderer:
    """Draws the frames of one simulated episode."""

    def __init__(self, sim: SimulatedEpisode, rng: np.random.Generator, depth_scale: int) -> None:
        self.sim = sim
        self.scale = depth_scale
        pano = cv2.convertScaleAbs(panorama(rng), alpha=float(rng.uniform(0.85, 1.1)))
        # wrap-around copy, so any heading is one contiguous slice
        self.pano = np.concatenate([pano, pano[:, :WIDTH_PX]], axis=1)
        self.dh, self.dw = HEIGHT_PX // depth_scale, WIDTH_PX // depth_scale
        z, _ = _row_depth(self.dh, float(depth_scale))
        self.bg_depth = np.repeat(z[:, None], self.dw, axis=1)
        self.colours = {
            p.person_id: {
                "skin": p.look.skin_rgb,
                "hair": p.look.hair_rgb,
                "shirt": p.look.shirt_rgb,
                "trousers": p.look.trousers_rgb,
            }
            for p in sim.plan.people
        }

    def rgb(self, i: int) -> np.ndarray:
        th = float(self.sim.timeline.robot_yaw_rad[i])
        u0 = round(-th * FX_PX) % PANORAMA_W
        img = np.ascontiguousarray(self.pano[:, u0 : u0 + WIDTH_PX])
        for pr, pid in self._order(i):
            self._person(img, None, pr, i, self.colours[pid])
        return img

    def depth(self, i: int) -> np.ndarray:
        d = self.bg_depth.copy()
        for pr, pid in self._order(i):
            self._person(None, d, pr, i, self.colours[pid])
        return d

    def _order(self, i: int) -> list[tuple[Projected, int]]:
        people = [
            (pr, p.person_id)
            for pr, p in zip(self.sim.projected, self.sim.plan.people, strict=True)
            if pr.torso_depth_m[i] > 0.3
        ]
        return sorted(people, key=lambda x: -float(x[0].torso_depth_m[i]))

    def _person(
        self,
        img: np.ndarray | None,
        dep: np.ndarray | None,
        pr: Projected,
        i: int,
        col: dict[str, tuple[int, int, int]],
    ) -> None:
        xy = pr.xy_px[i]
        z = pr.depth_m[i]
        s = 1.0 if dep is None else 1.0 / self.scale
        target = img if img is not None else dep
        assert target is not None

        def pt(name: str) -> tuple[int, int]:
            p = xy[KP[name]] * s
            return round(float(p[0])), round(float(p[1]))

        def colour(kind: str, depth_m: float) -> tuple[float, ...]:
            return tuple(float(c) for c in col[kind]) if img is not None else (depth_m,)

        def limb(a: str, b: str, width_m: float, kind: str) -> None:
            za, zb = float(z[KP[a]]), float(z[KP[b]])
            if min(za, zb) < 0.15:
                return
            zm = 0.5 * (za + zb)
            th = max(1, round(FX_PX * width_m / zm * s))
            cv2.line(
                target, pt(a), pt(b), colour(kind, zm), th, cv2.LINE_AA if img is not None else 8
            )

        zt = float(pr.torso_depth_m[i])
        ls, rs, lh, rh = (
            xy[KP[n]] * s for n in ("left_shoulder", "right_shoulder", "left_hip", "right_hip")
        )
        mid = 0.25 * (ls + rs + lh + rh)
        poly = np.round(np.array([mid + 1.12 * (p - mid) for p in (ls, rs, rh, lh)]))
        # painter's order within the person: the far arm goes behind the torso
        parts = sorted(
            [(0.5 * float(z[KP[a]] + z[KP[b]]), (a, b, w, k)) for a, b, w, k in _LIMBS + _ARMS]
            + [(zt, None)],
            key=lambda x: -x[0],
        )
        for _, part in parts:
            if part is not None:
                limb(*part)
            elif min(z[KP["left_shoulder"]], z[KP["right_hip"]]) > 0.15:
                cv2.fillPoly(target, [poly.astype(np.int32)], colour("shirt", zt))
        zh = float(pr.head_depth_m[i])
        if zh < 0.15:
            return
        r = float(pr.head_radius_px[i]) * s
        hc = pr.head_xy_px[i] * s
        c = (round(float(hc[0])), round(float(hc[1])))
        ri = max(1, round(r))
        if img is None:
            cv2.circle(target, c, ri, (zh,), -1)
            return
        for k, ear in ((0, "left_ear"), (1, "right_ear")):
            if pr.ear_facing[i, k] > -0.25:
                cv2.circle(target, pt(ear), max(1, int(0.22 * r)), colour("skin", zh), -1)
        cv2.circle(target, c, ri, colour("hair", zh), -1, cv2.LINE_AA)
        face = float(pr.face_facing[i])
        if face > -0.3:
            feat = (xy[KP["nose"]] + xy[KP["left_eye"]] + xy[KP["right_eye"]]) / 3.0
            fc = hc + 0.75 * (feat - hc)
            rf = max(1, round(r * (0.62 + 0.22 * max(0.0, face))))
            fcp = (round(float(fc[0])), round(float(fc[1])))
            cv2.circle(target, fcp, rf, colour("skin", zh), -1, cv2.LINE_AA)
            if face > 0.05:
                er = max(1, round(0.13 * r))
                for eye in ("left_eye", "right_eye"):
                    cv2.circle(target, pt(eye), er, (35, 30, 30), -1)
                nose = tuple(int(0.8 * v) for v in col["skin"])
                cv2.circle(target, pt("nose"), max(1, int(0.12 * r)), nose, -1)
