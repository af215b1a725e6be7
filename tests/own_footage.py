"""A small folder of one's own videos, made with PyAV: two people drawn from a keypoint
track (one turns her head toward the camera at 3 s and away at 6 s while walking up to
1 m; one stands still far behind), and those keypoints, as a pose backend would give them,
in one Parquet file for the ``precomputed`` backend (every video shows the same scene)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from readtheroom.formats import write_keypoints
from readtheroom.records import COCO17
from stage1_synth import person_frames, turn
from videos import write_frames

FPS = 15
DURATION_S = 8.0
SIZE = (320, 180)  # px; stage1_synth draws at 640x360, halved here
TURN_S = (3.0, 6.0)  # p1 turns toward the camera, then away
ENTRY_S = 7.2  # p1 comes within 1.2 m (3 m - 0.25 m/s)


def scene() -> tuple[np.ndarray, dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    t = np.arange(0, DURATION_S, 1 / FPS)
    rng = np.random.default_rng(3)
    p1 = person_frames(
        t, turn(TURN_S[0], 0.5, -1.2, back_after=TURN_S[1] - TURN_S[0]),
        lambda t: np.maximum(3.0 - 0.25 * t, 1.0), 200, 0.3, rng,
    )  # fmt: skip
    p2 = person_frames(t, lambda t: np.zeros_like(t), lambda t: np.full_like(t, 5.0), 470, 0.3, rng)
    half = {tid: (xy / 2, conf, d) for tid, (xy, conf, d) in ((1, p1), (2, p2))}
    return t, half


def keypoints_table() -> pd.DataFrame:
    t, people = scene()
    parts = []
    for tid, (xy, conf, dist) in people.items():
        cols: dict[str, np.ndarray] = {
            "frame": np.arange(len(t), dtype=np.int64),
            "t_s": t,
            "track_id": np.full(len(t), tid, np.int64),
            "bbox_x1": np.nanmin(xy[..., 0], 1) - 12,
            "bbox_y1": np.nanmin(xy[..., 1], 1) - 14,
            "bbox_x2": np.nanmax(xy[..., 0], 1) + 12,
            "bbox_y2": np.nanmax(xy[..., 1], 1) + 28,  # the legs
            "distance_m": dist,
        }
        for k, name in enumerate(COCO17):
            cols[f"{name}_x"], cols[f"{name}_y"] = xy[:, k, 0], xy[:, k, 1]
            cols[f"{name}_conf"] = conf[:, k]
        parts.append(pd.DataFrame(cols))
    df = pd.concat(parts, ignore_index=True)
    return df.sort_values(["frame", "track_id"], kind="stable").reset_index(drop=True)


def _draw(xy: np.ndarray, img: np.ndarray) -> None:
    head = np.nanmean(xy[:5], 0)
    sh = xy[5:7].mean(0)
    hip = xy[11:13].mean(0)
    cv2.line(img, tuple(int(v) for v in sh), tuple(int(v) for v in hip), (40, 90, 200), 14)
    cv2.line(img, tuple(int(v) for v in hip), (int(hip[0]) - 6, int(hip[1]) + 26), (50, 50, 60), 6)
    cv2.line(img, tuple(int(v) for v in hip), (int(hip[0]) + 6, int(hip[1]) + 26), (50, 50, 60), 6)
    cv2.circle(img, tuple(int(v) for v in head), 11, (60, 40, 30), -1)
    nose = xy[0]
    if np.isfinite(nose).all():  # the face shows where the head points
        cv2.circle(img, tuple(int(v) for v in nose), 5, (225, 185, 160), -1)


def write_video(path: Path) -> Path:
    t, people = scene()
    path.parent.mkdir(parents=True, exist_ok=True)
    images = (_scene_frame(people, i) for i in range(len(t)))
    return write_frames(path, images, fps=FPS, size=SIZE, options={"preset": "ultrafast"})


def _scene_frame(
    people: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]], i: int
) -> np.ndarray:
    w, h = SIZE
    img = np.full((h, w, 3), (205, 195, 180), np.uint8)
    img[int(h * 0.75) :] = (150, 130, 110)  # the floor
    for _tid, (xy, _c, _d) in sorted(people.items(), reverse=True):
        _draw(xy[i], img)
    return img


def own_folder(
    root: Path, names: tuple[str, ...] = ("day1/a.mp4", "day1/b.mp4", "day2/c.mp4")
) -> Path:
    """``root/videos`` holding ``names`` (videos only), and ``root/pose.parquet``."""
    first = write_video(root / "videos" / names[0])
    for name in names[1:]:
        (root / "videos" / name).parent.mkdir(parents=True, exist_ok=True)
        (root / "videos" / name).write_bytes(first.read_bytes())
    write_keypoints(
        root / "pose.parquet",
        keypoints_table(),
        metadata={"fps": float(FPS), "width_px": SIZE[0], "height_px": SIZE[1]},
    )
    return root / "videos"


def run_beside(root: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[Path, Path]:
    """``readtheroom run`` over one own video into ``root/run``, the precomputed keypoints
    standing in for the pose backend (the run keeps them as its keypoints.parquet):
    (the video, the run directory)."""
    import readtheroom.engine.engine as engine_module
    from readtheroom.cli.main import main
    from readtheroom.perception import create_backend

    video = own_folder(root, ("a.mp4",)) / "a.mp4"
    pose = root / "pose.parquet"
    monkeypatch.setattr(
        engine_module, "_build_pose", lambda config, fps: create_backend("precomputed", path=pose)
    )
    run = root / "run"
    argv = ["run", str(video), "--detector", "geometric", "--out", str(run), "--no-progress"]
    assert main(argv) == 0 and (run / "keypoints.parquet").is_file()
    return video, run
