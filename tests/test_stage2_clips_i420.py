"""Clips annotated in I420: the box and the blur on the planes, one frames_sha256 whichever
way (RGB or I420, batch or live) the same pictures arrive."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from readtheroom.records import Frame, TriggerKind
from readtheroom.stage2 import cut_clip
from readtheroom.stage2.clips import (
    BLUE,
    GREEN,
    ORANGE,
    ClipEncoder,
    blur_region_i420,
    draw_box,
    draw_box_i420,
    face_box,
    i420_planes,
    rgb_to_i420,
    ycbcr,
)
from readtheroom.stage2.testing.tracks import synthetic_event, synthetic_frames, synthetic_track

FPS = 15.0


def textured(h: int, w: int, seed: int = 0) -> np.ndarray:
    """Smooth colour plus noise: chroma worth subsampling, detail a blur must destroy."""
    y, x = np.mgrid[0:h, 0:w]
    base = np.stack([x * 255 // w, y * 255 // h, (x + y) * 255 // (w + h)], axis=-1)
    noise = np.random.default_rng(seed).integers(-30, 31, base.shape)
    return np.asarray((base + noise).clip(0, 255), np.uint8)


@pytest.mark.parametrize("rgb", [BLUE, ORANGE, GREEN])
@pytest.mark.parametrize("corner", [(130.0, 60.0), (131.0, 61.0), (130.4, 61.7)])
def test_a_box_drawn_on_i420_is_where_and_what_colour_the_rgb_box_was(
    rgb: tuple[int, int, int], corner: tuple[float, float]
) -> None:
    img = textured(360, 480)
    row = {"bbox_x1": corner[0], "bbox_y1": corner[1], "bbox_x2": 271.0, "bbox_y2": 302.0}
    on_rgb = img.copy()
    draw_box(on_rgb, row, rgb)
    want = rgb_to_i420(on_rgb)
    got = rgb_to_i420(img)
    picture = [p.copy() for p in i420_planes(got)]
    draw_box_i420(got, row, rgb)
    (wy, wu, wv), (gy, gu, gv) = i420_planes(want), i420_planes(got)
    # luma is per pixel either way: the same lines, the same value within rounding
    assert np.abs(wy.astype(int) - gy.astype(int)).max() <= 1
    # chroma: the share of each 2x2 block the RGB lines cover
    line = np.zeros(img.shape[:2], np.uint8)
    draw_box(line, row, (1, 1, 1))
    cover = line.reshape(180, 2, 240, 2).mean(axis=(1, 3))
    _, cb, cr = ycbcr(rgb)
    boxed = (gu == cb) & (gv == cr)
    painted = (gu != picture[1]) | (gv != picture[2])
    assert (cover >= 0.5).sum() > 1000  # the lines are there
    assert boxed[cover >= 0.5].all()  # the colour wherever the RGB box covers most of a block
    assert not painted[cover == 0].any()  # and nowhere it does not touch
    assert painted[(cover > 0) & (cover < 0.5)].sum() <= 4  # at most its four corners
    # blocks wholly on the lines: the colour the RGB box gets through 4:2:0
    full = cover == 1.0
    assert np.abs(wu[full].astype(int) - gu[full]).max() <= 1
    assert np.abs(wv[full].astype(int) - gv[full]).max() <= 1


def test_blurring_on_i420_changes_the_face_region_only() -> None:
    img = rgb_to_i420(textured(240, 320, seed=1))
    before = [p.copy() for p in i420_planes(img)]
    box = (101, 41, 151, 91)  # odd corners: the chroma box must still cover them
    blur_region_i420(img, box)
    after = i420_planes(img)
    x1, y1, x2, y2 = box
    inside = np.zeros((240, 320), bool)
    inside[y1:y2, x1:x2] = True
    half = np.zeros((120, 160), bool)
    half[y1 // 2 : (y2 + 1) // 2, x1 // 2 : (x2 + 1) // 2] = True
    for was, now, region in zip(before, after, (inside, half, half), strict=True):
        changed = was != now
        assert not changed[~region].any()  # nothing outside the face
        assert changed[region].mean() > 0.5  # the face's colour is blurred too

    def detail(y: np.ndarray) -> float:  # the mean step between neighbours: the noise
        return float(np.abs(np.diff(y[y1:y2, x1:x2].astype(int), axis=1)).mean())

    assert detail(before[0]) > 5 * detail(after[0])  # the face's detail is gone


def _rows(track: pd.DataFrame) -> list[dict[str, float]]:
    return [dict(r) for r in track.to_dict("records")]


def test_frames_sha256_is_the_same_for_rgb_frames_and_their_i420(tmp_path: Path) -> None:
    event = synthetic_event(TriggerKind.PROXEMIC)
    frames = [
        Frame(index=f.index, t_s=f.t_s, rgb=textured(240, 320, seed=f.index))
        for f in synthetic_frames(8, size=(240, 320))
    ]
    focal = _rows(synthetic_track("facing", n_frames=8, x_px=100.0))
    other = _rows(synthetic_track("facing", n_frames=8, track_id=2, x_px=230.0))
    assert face_box(other[0], 320, 240) is not None  # the bystander's face is in the picture
    clips = []
    for name in ("rgb", "i420"):
        enc = ClipEncoder(tmp_path / f"{name}.mp4", event, fps=FPS, blur_bystanders=True)
        for i, frame in enumerate(frames):
            flagged = i == 3
            if name == "rgb":
                enc.add(frame, focal[i], [other[i]], flagged)
            else:
                i420 = rgb_to_i420(frame.rgb)
                enc.add_i420(frame.index, frame.t_s, i420, focal[i], [other[i]], flagged)
                assert np.array_equal(i420, rgb_to_i420(frame.rgb))  # the ring's copy untouched
        clips.append(enc.close())
    assert clips[0].frames_sha256 == clips[1].frames_sha256
    # and the pictures matter: without the box, another hash
    enc = ClipEncoder(tmp_path / "plain.mp4", event, fps=FPS, blur_bystanders=True)
    for i, frame in enumerate(frames):
        enc.add_i420(frame.index, frame.t_s, rgb_to_i420(frame.rgb), None, [other[i]], i == 3)
    assert enc.close().frames_sha256 != clips[0].frames_sha256


def test_an_i420_picture_larger_than_the_clip_is_scaled_down_with_its_box(
    tmp_path: Path,
) -> None:
    import av

    event = synthetic_event(TriggerKind.PROXEMIC)
    row = {"bbox_x1": 330.0, "bbox_y1": 60.0, "bbox_x2": 470.0, "bbox_y2": 360.0}
    enc = ClipEncoder(tmp_path / "c.mp4", event, fps=FPS, max_side_px=640)
    big = rgb_to_i420(synthetic_frames(1, size=(720, 1280))[0].rgb)
    enc.add_i420(0, 0.0, big, row)
    clip = enc.close()
    with av.open(clip.path) as f:
        (img,) = [fr.to_ndarray(format="rgb24") for fr in f.decode(video=0)]
    assert img.shape == (360, 640, 3)
    assert np.abs(img[100, 166].astype(int) - ORANGE).max() < 40  # the left edge at x = 165
    assert np.abs(img[100, 175].astype(int) - ORANGE).max() > 40


def test_a_live_clip_and_a_cut_clip_of_the_same_frames_show_the_same_pictures(
    tmp_path: Path,
) -> None:
    from readtheroom.engine.live_clip import LiveClip
    from readtheroom.engine.ring import PackedFrame, pack
    from readtheroom.formats.keypoints import observations_from_table

    n = 10
    event = synthetic_event(TriggerKind.GAZE)
    frames = [
        Frame(index=f.index, t_s=f.t_s, rgb=textured(240, 320, seed=f.index))
        for f in synthetic_frames(n, size=(240, 320))
    ]
    focal = synthetic_track("facing", n_frames=n, x_px=100.0)
    other = synthetic_track("facing", n_frames=n, track_id=2, x_px=230.0)
    both = pd.concat([focal, other], ignore_index=True).sort_values(["frame", "track_id"])
    people = observations_from_table(both)
    assert [p.t_s for p in people] == [f.t_s for f in frames]
    live = LiveClip(
        tmp_path / "live.mp4", event, 0.0, n / FPS, FPS, threshold=0.5, blur_bystanders=True
    )
    for frame, seen in zip(frames, people, strict=True):
        packed = pack(frame)
        assert isinstance(packed, PackedFrame)
        live.feed(packed, seen, 1.0 if frame.index == 4 else 0.0)
    live_clip = live.finish().result(timeout=60)
    batch = cut_clip(
        frames,
        event,
        focal,
        tmp_path / "batch.mp4",
        fps=FPS,
        green_t_s=[frames[4].t_s],
        others=other,
        blur_bystanders=True,
        preset="ultrafast",  # the live clip's preset (the settings are in the hash)
    )
    assert live_clip.frames_sha256 == batch.frames_sha256


@pytest.mark.parametrize("size", [(240, 320), (186, 250)])  # 250: U and V rows of 125 bytes
def test_x264_encodes_the_very_planes_annotated_and_hashed(
    tmp_path: Path, size: tuple[int, int]
) -> None:
    # x264 reads the annotated array itself (no copy into an AVFrame): lossless, the
    # decoded planes are the planes the box was drawn on, rows and chroma strides alike
    import av

    h, w = size
    event = synthetic_event(TriggerKind.GAZE)
    row = {"bbox_x1": 41.0, "bbox_y1": 31.0, "bbox_x2": 151.0, "bbox_y2": 141.0}
    ring = [rgb_to_i420(textured(h, w, seed=i)) for i in range(4)]
    enc = ClipEncoder(tmp_path / "c.mp4", event, fps=FPS, crf=0, preset="ultrafast")
    for i, i420 in enumerate(ring):
        enc.add_i420(i, i / FPS, i420, row, flagged=i == 2)
    clip = enc.close()
    want = [i420.copy() for i420 in ring]
    for i, i420 in enumerate(want):
        draw_box_i420(i420, row, GREEN if i == 2 else BLUE)
    with av.open(clip.path) as f:
        got = [fr.to_ndarray(format="yuv420p") for fr in f.decode(video=0)]
    assert len(got) == len(want)
    for g, wnt, raw in zip(got, want, ring, strict=True):
        assert not np.array_equal(wnt, raw)  # the box is in the picture
        assert np.array_equal(g, wnt)


def test_frames_sha256_covers_every_plane_to_the_last_byte(tmp_path: Path) -> None:
    event = synthetic_event(TriggerKind.GAZE)
    pictures = [rgb_to_i420(textured(120, 160, seed=i)) for i in range(3)]

    def key(frames: list[np.ndarray]) -> str:
        enc = ClipEncoder(tmp_path / "k.mp4", event, fps=FPS, preset="ultrafast")
        for i, i420 in enumerate(frames):
            enc.add_i420(i, i / FPS, i420, None)
        return enc.close().frames_sha256

    plain = key(pictures)
    assert key([p.copy() for p in pictures]) == plain
    for plane in range(3):  # the last byte of Y, U and V of the middle picture
        touched = [p.copy() for p in pictures]
        last = i420_planes(touched[1])[plane]
        last[-1, -1] ^= 1
        assert key(touched) != plain
