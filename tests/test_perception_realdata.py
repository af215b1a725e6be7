"""The mediapipe backend on real footage (../shared/realdata, see its README).

Frames are downscaled to 640x360 (the robot camera's working size) to keep the tests
fast; each clip is processed once per session.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from readtheroom.formats.keypoints import keypoint_arrays
from readtheroom.perception import create_backend, extract_keypoints
from readtheroom.recordings import open_recording
from readtheroom.records import KP, Frame

pytestmark = [pytest.mark.realdata, pytest.mark.slow]

HEAD = [KP[n] for n in ("nose", "left_eye", "right_eye", "left_ear", "right_ear")]


class Downscaled:
    """A recording's frames at 640x360, optionally every ``stride``-th, optionally with a
    grey rectangle painted over some frames (a person walking out of view behind it)."""

    def __init__(
        self,
        path: Path,
        stride: int = 1,
        cover: tuple[range, tuple[int, int, int, int]] | None = None,
    ) -> None:
        self.path = path
        self.stride = stride
        self.cover = cover
        with open_recording(path) as rec:
            self.fps = rec.fps / stride
            self.duration_s = rec.duration_s

    def frames(self, start_s: float | None = None, end_s: float | None = None) -> Iterator[Frame]:
        with open_recording(self.path) as rec:
            for frame in rec.frames(start_s=start_s, end_s=end_s):
                if frame.index % self.stride:
                    continue
                rgb = cv2.resize(frame.rgb, (640, 360), interpolation=cv2.INTER_AREA)
                if self.cover is not None and frame.index in self.cover[0]:
                    x1, y1, x2, y2 = self.cover[1]
                    rgb[y1:y2, x1:x2] = 127
                yield Frame(index=frame.index, t_s=frame.t_s, rgb=rgb)


@pytest.fixture(scope="session")
def girls(realdata: Path) -> pd.DataFrame:
    return extract_keypoints(Downscaled(realdata / "two_girls_turns.mp4"), "mediapipe")


@pytest.fixture(scope="session")
def woman(realdata: Path) -> pd.DataFrame:
    # Every 2nd frame: 15 fps, the rate the paper's features use.
    return extract_keypoints(Downscaled(realdata / "woman_frontal.mp4", stride=2), "mediapipe")


def _tracks(df: pd.DataFrame, min_frames: int) -> dict[int, pd.DataFrame]:
    return {int(t): g for t, g in df.groupby("track_id") if len(g) >= min_frames}


def yaw_proxy(g: pd.DataFrame) -> np.ndarray:
    """Nose offset from the ear midpoint, in ear separations: ~0 frontal, grows with yaw."""
    xy, _ = keypoint_arrays(g)
    nose, le, re = xy[:, KP["nose"], 0], xy[:, KP["left_ear"], 0], xy[:, KP["right_ear"], 0]
    return np.asarray((nose - (le + re) / 2) / np.abs(le - re))


def _between(g: pd.DataFrame, values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    t = g["t_s"].to_numpy()
    return values[(t >= lo) & (t <= hi)]


def test_two_girls_two_stable_tracks(girls: pd.DataFrame) -> None:
    n_frames = girls.attrs["frames"]
    assert n_frames > 200
    tracks = _tracks(girls, min_frames=1)
    assert len(tracks) == 2, f"expected 2 track ids, got {sorted(tracks)}"
    for g in tracks.values():
        assert len(g) >= 0.9 * n_frames  # each girl followed through the clip, one id


def test_head_keypoints_present_on_most_frames(girls: pd.DataFrame) -> None:
    _, conf = keypoint_arrays(girls)
    present = (conf[:, HEAD] >= 0.5).mean(axis=0)
    assert (present >= 0.8).all(), dict(zip(("nose", "eyes", "ears"), present, strict=False))


def test_left_girl_head_turn_moves_yaw_proxy(girls: pd.DataFrame) -> None:
    tracks = _tracks(girls, min_frames=100)
    left = min(tracks.values(), key=lambda g: float(g["nose_x"].median()))
    yaw = yaw_proxy(left)
    frontal = _between(left, yaw, 0.0, 2.0)  # README: frontal 0-2.5 s (+-0.5 s)
    turned = _between(left, yaw, 3.25, 5.4)  # README: turned 2.75-5.9 s (+-0.5 s)
    assert np.nanmedian(np.abs(frontal)) < 0.15
    shift = abs(np.nanmedian(turned) - np.nanmedian(frontal))
    assert shift > 0.3, f"yaw proxy moved only {shift:.2f} ear separations during the turn"
    assert shift > 3 * np.nanstd(frontal)


def test_woman_one_track_no_large_yaw_change(woman: pd.DataFrame) -> None:
    tracks = _tracks(woman, min_frames=10)
    assert len(tracks) == 1, f"expected 1 track, got {sorted(tracks)}"
    (g,) = tracks.values()
    assert len(g) >= 0.9 * woman.attrs["frames"]
    yaw = yaw_proxy(g)
    # A 1 s rolling median removes keypoint jitter; a real turn would hold ~0.5+.
    smooth = pd.Series(yaw).rolling(15, center=True, min_periods=5).median().to_numpy()
    assert np.nanmax(np.abs(smooth - np.nanmedian(yaw))) < 0.25


def test_keypoints_fall_inside_their_box(girls: pd.DataFrame, woman: pd.DataFrame) -> None:
    for df in (girls, woman):
        xy, conf = keypoint_arrays(df)
        box = df[["bbox_x1", "bbox_y1", "bbox_x2", "bbox_y2"]].to_numpy()[:, None, :]
        seen = conf > 0
        assert seen.sum() > 0.5 * seen.size
        inside = (
            (xy[..., 0] >= box[..., 0] - 1e-3)
            & (xy[..., 0] <= box[..., 2] + 1e-3)
            & (xy[..., 1] >= box[..., 1] - 1e-3)
            & (xy[..., 1] <= box[..., 3] + 1e-3)
        )
        assert inside[seen].all()
        assert (np.isnan(xy[~seen]).all()) and (conf[~seen] == 0).all()


def test_ids_survive_a_short_occlusion(realdata: Path, girls: pd.DataFrame) -> None:
    """Paint the right girl out for 10 frames (1/3 s): she must come back with her id."""
    first = girls[girls["frame"] == 45]
    right = first.loc[first["nose_x"].idxmax()]
    hidden = range(50, 60)
    # The cover is her box over the hidden frames, not at frame 45: she leans right
    # meanwhile, and the few pixels of her left outside a frame-45 box kept BlazePose on
    # her for one frame more (bench/RESULTS.md, issue 17 session 9 (lead)).
    her = girls[(girls["track_id"] == right["track_id"]) & girls["frame"].isin(hidden)]
    box = (
        int(her["bbox_x1"].min()),
        int(her["bbox_y1"].min()),
        int(her["bbox_x2"].max()) + 1,
        int(her["bbox_y2"].max()) + 1,
    )
    src = Downscaled(realdata / "two_girls_turns.mp4", cover=(hidden, box))
    df = extract_keypoints(src, "mediapipe", end_s=3.0)
    rid = int(df[df["frame"] == 45].sort_values("nose_x")["track_id"].iloc[-1])
    # BlazePose's tracker may carry a vanished person one frame (its landmark smoothing),
    # no longer.
    during = df[df["frame"].isin(hidden[1:])]
    assert rid not in set(during["track_id"]), "the covered girl was still reported"
    after = df[df["frame"] >= 75]
    assert set(after["track_id"]) == set(df[df["frame"] == 45]["track_id"])
    assert (after.groupby("frame").size() == 2).all()
    assert rid in set(after[after["nose_x"] > 320]["track_id"])


def test_nobody_in_view_is_empty_not_an_error() -> None:
    backend = create_backend("mediapipe")
    try:
        for i in range(3):
            grey = np.full((360, 640, 3), 127, dtype=np.uint8)
            out = backend.process(Frame(index=i, t_s=i / 15, rgb=grey))
            assert out.people == () and out.frame_index == i
    finally:
        backend.close()


def test_distance_from_a_half_size_depth_image(realdata: Path) -> None:
    """Depth at half the RGB size (as the ZED records it): left half 2 m, right half 3 m."""
    depth = np.full((180, 320), 2.0, np.float32)
    depth[:, 160:] = 3.0
    depth[::7, ::5] = np.nan  # holes the reader leaves for missing readings
    src = Downscaled(realdata / "two_girls_turns.mp4")
    backend = create_backend("mediapipe")
    try:
        for frame in src.frames(end_s=0.2):
            out = backend.process(Frame(frame.index, frame.t_s, frame.rgb, depth_m=depth))
    finally:
        backend.close()
    left, right = sorted(out.people, key=lambda p: p.keypoints_xy_px[KP["nose"], 0])
    assert left.distance_m == pytest.approx(2.0) and right.distance_m == pytest.approx(3.0)
