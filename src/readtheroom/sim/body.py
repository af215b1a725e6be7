"""3D skeleton -> 2D COCO-17 keypoints through a pinhole camera like the ZED-2i.

The head carries anatomical landmarks at offsets from its centre (metres, head frame
forward/left/up): nose 10 cm forward, eyes 8 cm forward and 3.2 cm to each side, ears
7.5 cm to each side and 0.5 cm back. They are rotated by the head's world yaw, pitch and
roll, so the 2D geometry of a head turn (nose sliding between the eyes, one ear
vanishing behind the head) comes out of the projection rather than being drawn by hand.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from readtheroom.records import KP
from readtheroom.sim.behaviour import PersonMotion
from readtheroom.sim.scenario import HEIGHT_PX, WIDTH_PX
from readtheroom.sim.timeline import CAMERA_HEIGHT_M, Timeline

FX_PX = 265.0
FY_PX = 265.0
CX_PX = WIDTH_PX / 2
CY_PX = HEIGHT_PX / 2
CAMERA_TILT_RAD = np.deg2rad(12.0)  # up a little: standing heads in view, seated torsos too
HEAD_RADIUS_M = 0.095

# head frame offsets (forward, left, up)
_FACE = {
    "nose": (0.100, 0.0, -0.015),
    "left_eye": (0.080, 0.032, 0.025),
    "right_eye": (0.080, -0.032, 0.025),
    "left_ear": (-0.005, 0.075, 0.005),
    "right_ear": (-0.005, -0.075, 0.005),
}


@dataclass(frozen=True, slots=True)
class Projected:
    """One person's keypoints over an episode, before estimator noise."""

    xy_px: np.ndarray  # (T, 17, 2)
    depth_m: np.ndarray  # (T, 17) camera Z of each keypoint
    head_xy_px: np.ndarray  # (T, 2) head centre
    head_radius_px: np.ndarray  # (T,)
    head_depth_m: np.ndarray  # (T,)
    torso_depth_m: np.ndarray  # (T,) camera Z of the torso centre: the person's distance_m
    ear_facing: np.ndarray  # (T, 2) cos between each ear's outward normal and the camera
    face_facing: np.ndarray  # (T,) cos between the face direction and the camera
    world_m: np.ndarray  # (T, 17, 3)


def skeleton(m: PersonMotion) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """World joints (T, 17, 3), head centre (T, 3) and the head axes."""
    n = len(m.body_yaw_rad)
    s = m.plan.look.height_m / 1.7
    f = np.stack([np.cos(m.body_yaw_rad), np.sin(m.body_yaw_rad), np.zeros(n)], -1)
    lft = np.stack([-np.sin(m.body_yaw_rad), np.cos(m.body_yaw_rad), np.zeros(n)], -1)
    up = np.array([0.0, 0.0, 1.0])
    base = np.concatenate([m.xy_m, np.zeros((n, 1))], -1)

    def at(fwd: np.ndarray | float, left: np.ndarray | float, z: np.ndarray | float) -> np.ndarray:
        fw = np.asarray(fwd, float).reshape(-1, 1) if np.ndim(fwd) else fwd
        le = np.asarray(left, float).reshape(-1, 1) if np.ndim(left) else left
        zz = np.asarray(z, float).reshape(-1, 1) if np.ndim(z) else z
        return np.asarray(base + fw * f + le * lft + zz * up)

    j = np.zeros((n, 17, 3))
    lean = m.lean_rad
    if m.plan.seated:
        # the same trunk as standing: hips on the seat, head centre near 1.16 m (behaviour)
        hip_z = 0.47 * s
        torso_len, neck = 0.29 * 1.7 * s, 0.115 * 1.7 * s
        j[:, KP["left_knee"]] = at(0.45 * s, 0.11 * s, 0.50 * s)
        j[:, KP["right_knee"]] = at(0.45 * s, -0.11 * s, 0.50 * s)
        j[:, KP["left_ankle"]] = at(0.47 * s, 0.12 * s, 0.08)
        j[:, KP["right_ankle"]] = at(0.47 * s, -0.12 * s, 0.08)
    else:
        hip_z = 0.53 * 1.7 * s
        torso_len, neck = 0.29 * 1.7 * s, 0.115 * 1.7 * s
        stride = 0.16 * np.sin(m.gait_phase) * (m.gait_phase > 0)
        j[:, KP["left_knee"]] = at(0.5 * stride, 0.1 * s, 0.50 * s)
        j[:, KP["right_knee"]] = at(-0.5 * stride, -0.1 * s, 0.50 * s)
        j[:, KP["left_ankle"]] = at(stride, 0.1 * s, 0.08)
        j[:, KP["right_ankle"]] = at(-stride, -0.1 * s, 0.08)
    j[:, KP["left_hip"]] = at(0.0, 0.10 * s, hip_z)
    j[:, KP["right_hip"]] = at(0.0, -0.10 * s, hip_z)
    sh_f = torso_len * np.sin(lean)
    sh_z = hip_z + torso_len * np.cos(lean)
    j[:, KP["left_shoulder"]] = at(sh_f, 0.19 * s, sh_z)
    j[:, KP["right_shoulder"]] = at(sh_f, -0.19 * s, sh_z)
    head_c = at(sh_f + neck * np.sin(lean) + 0.02, 0.0, sh_z + neck * np.cos(lean))
    for a, (sh, el, wr, out) in enumerate(
        (
            ("left_shoulder", "left_elbow", "left_wrist", 1.0),
            ("right_shoulder", "right_elbow", "right_wrist", -1.0),
        )
    ):
        for k, name in ((0, el), (1, wr)):
            o = m.arms[:, a, k]
            j[:, KP[name]] = (
                j[:, KP[sh]]
                + (o[:, 0:1] * s) * f
                + (out * o[:, 1:2] * s) * lft
                + (o[:, 2:3] * s) * up
            )
    # head axes from world yaw, pitch (up positive) and roll
    cy, sy = np.cos(m.head_yaw_rad), np.sin(m.head_yaw_rad)
    cp, sp = np.cos(m.head_pitch_rad), np.sin(m.head_pitch_rad)
    hf = np.stack([cp * cy, cp * sy, sp], -1)
    hl = np.stack([-sy, cy, np.zeros(n)], -1)
    hu = np.stack([-sp * cy, -sp * sy, cp], -1)
    cr, sr = np.cos(m.head_roll_rad)[:, None], np.sin(m.head_roll_rad)[:, None]
    hl, hu = hl * cr + hu * sr, hu * cr - hl * sr
    for name, (a_f, a_l, a_u) in _FACE.items():
        j[:, KP[name]] = head_c + a_f * hf + a_l * hl + a_u * hu
    return j, head_c, {"forward": hf, "left": hl, "up": hu}


def camera_frame(tl: Timeline, pts: np.ndarray) -> np.ndarray:
    """World points (T, ..., 3) -> camera coordinates (X right, Y down, Z forward)."""
    th = tl.robot_yaw_rad
    n = len(th)
    shape = (n,) + (1,) * (pts.ndim - 2) + (3,)
    f = np.stack([np.cos(th), np.sin(th), np.zeros(n)], -1)
    u = np.tile([0.0, 0.0, 1.0], (n, 1))
    r = np.stack([np.sin(th), -np.cos(th), np.zeros(n)], -1)
    ct, st = np.cos(CAMERA_TILT_RAD), np.sin(CAMERA_TILT_RAD)
    f2, u2 = f * ct + u * st, u * ct - f * st
    c = np.concatenate([tl.robot_xy_m, np.full((n, 1), CAMERA_HEIGHT_M)], -1)
    d = pts - c.reshape(shape)
    x = (d * r.reshape(shape)).sum(-1)
    y = -(d * u2.reshape(shape)).sum(-1)
    z = (d * f2.reshape(shape)).sum(-1)
    return np.stack([x, y, z], -1)


def pixels(cam: np.ndarray) -> np.ndarray:
    z = np.maximum(cam[..., 2], 1e-3)
    return np.stack([FX_PX * cam[..., 0] / z + CX_PX, FY_PX * cam[..., 1] / z + CY_PX], -1)


def project(m: PersonMotion, tl: Timeline) -> Projected:
    world, head_c, axes = skeleton(m)
    cam = camera_frame(tl, world)
    xy = pixels(cam)
    head_cam = camera_frame(tl, head_c[:, None, :])[:, 0]
    head_xy = pixels(head_cam)
    head_z = head_cam[:, 2]
    torso = world[:, [KP["left_shoulder"], KP["right_shoulder"], KP["left_hip"], KP["right_hip"]]]
    torso_z = camera_frame(tl, torso.mean(1, keepdims=True))[:, 0, 2]
    cam_pos = np.concatenate([tl.robot_xy_m, np.full((len(head_z), 1), CAMERA_HEIGHT_M)], -1)
    to_cam = cam_pos - head_c
    to_cam /= np.linalg.norm(to_cam, axis=-1, keepdims=True)
    ear = np.stack([(axes["left"] * to_cam).sum(-1), (-axes["left"] * to_cam).sum(-1)], -1)
    face = (axes["forward"] * to_cam).sum(-1)
    return Projected(
        xy_px=xy,
        depth_m=cam[..., 2],
        head_xy_px=head_xy,
        head_radius_px=FX_PX * HEAD_RADIUS_M / np.maximum(head_z, 1e-3),
        head_depth_m=head_z,
        torso_depth_m=torso_z,
        ear_facing=ear,
        face_facing=face,
        world_m=world,
    )
