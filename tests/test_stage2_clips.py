"""Clip cutting: real H.264 through PyAV, box colours, +faststart, bystander blur."""

from __future__ import annotations

import dataclasses
import hashlib
import struct
from pathlib import Path

import av
import numpy as np
import pytest

from readtheroom.records import TriggerKind
from readtheroom.stage2 import clip_window, cut_clip
from readtheroom.stage2.testing.tracks import synthetic_event, synthetic_frames, synthetic_track
from videos import encode_clip

FPS = 15.0


def top_level_boxes(data: bytes) -> list[str]:
    boxes, i = [], 0
    while i + 8 <= len(data):
        size, kind = struct.unpack(">I4s", data[i : i + 8])
        if size == 1:
            size = struct.unpack(">Q", data[i + 8 : i + 16])[0]
        boxes.append(kind.decode("latin-1"))
        if size < 8:
            break
        i += size
    return boxes


def decode(path: str) -> tuple[av.codec.context.CodecContext, list[np.ndarray]]:
    with av.open(path) as f:
        stream = f.streams.video[0]
        frames = [fr.to_ndarray(format="rgb24") for fr in f.decode(stream)]
        return stream.codec_context, frames


def test_clip_window() -> None:
    gaze = synthetic_event(TriggerKind.GAZE, t_start_s=5.0, t_end_s=7.0)
    assert clip_window(gaze) == (3.0, 9.0)
    prox = synthetic_event(TriggerKind.PROXEMIC, t_start_s=5.0, t_end_s=7.0)
    assert clip_window(prox) == (5.0, 7.0)
    early = synthetic_event(TriggerKind.GAZE, t_start_s=0.5, t_end_s=2.5)
    assert clip_window(early) == (0.0, 4.5)


@pytest.mark.parametrize(
    ("kind", "rgb"), [(TriggerKind.GAZE, (0, 90, 255)), (TriggerKind.PROXEMIC, (255, 140, 0))]
)
def test_clip_is_h264_faststart_with_coloured_box(
    tmp_path: Path, kind: TriggerKind, rgb: tuple[int, int, int]
) -> None:
    event = synthetic_event(kind)
    track = synthetic_track("facing", n_frames=30, x_px=200.0)
    frames = synthetic_frames(30, size=(480, 640))
    green_at = [frames[20].t_s]
    clip = cut_clip(frames, event, track, tmp_path / "c.mp4", fps=FPS, green_t_s=green_at)
    data = Path(clip.path).read_bytes()
    assert clip.media_sha256 == hashlib.sha256(data).hexdigest()
    boxes = top_level_boxes(data)
    assert "moov" in boxes and "mdat" in boxes and boxes.index("moov") < boxes.index("mdat")
    ctx, decoded = decode(clip.path)
    assert ctx.name == "h264" and ctx.pix_fmt == "yuv420p" and len(decoded) == 30
    # the box's left edge is at x = 130 (200 - 70), from y = 60 to 360
    edge = (200, 131)  # (row, column) on the left edge, inside its 3-4 px thickness
    inside = (200, 200)
    for i, img in enumerate(decoded):
        expected = (0, 220, 0) if i == 20 else rgb
        assert np.abs(img[edge].astype(int) - expected).max() < 40, (i, img[edge])
        assert np.abs(img[inside].astype(int) - frames[i].rgb[inside]).max() < 12  # untouched
    assert clip.kind is kind and clip.t_start_s == 0.0 and clip.t_end_s == pytest.approx(2.0)


def test_no_focal_row_no_box_and_only_focal_person(tmp_path: Path) -> None:
    event = synthetic_event()
    track = synthetic_track("facing", n_frames=30).iloc[:10]  # the box disappears after frame 9
    other = synthetic_track("facing", n_frames=30, track_id=2, x_px=480.0)
    frames = synthetic_frames(30, size=(480, 640))
    clip = cut_clip(frames, event, track, tmp_path / "c.mp4", fps=FPS, others=other)
    _, decoded = decode(clip.path)
    assert np.abs(decoded[5][200, 131].astype(int) - (0, 90, 255)).max() < 40
    assert np.abs(decoded[20][200, 131].astype(int) - frames[20].rgb[200, 131]).max() < 12
    # the other person (box edge at x = 410) gets no box
    assert np.abs(decoded[5][200, 411].astype(int) - frames[5].rgb[200, 411]).max() < 12


def textured_frames(n: int) -> list:
    frames = synthetic_frames(n, size=(480, 640))
    rng = np.random.default_rng(0)
    noise = rng.integers(0, 255, size=(480, 640, 3), dtype=np.uint8)
    for f in frames:
        f.rgb[:] = noise  # detail a blur must destroy
    return frames


def test_bystander_faces_blurred_only_when_asked(tmp_path: Path) -> None:
    event = synthetic_event()
    focal = synthetic_track("facing", n_frames=15, x_px=200.0)
    other = synthetic_track("facing", n_frames=15, track_id=2, x_px=480.0)
    face_other = (slice(80, 100), slice(465, 495))  # around the other person's nose (480, 90)
    face_focal = (slice(80, 100), slice(185, 215))

    def detail(img: np.ndarray, region: tuple[slice, slice]) -> float:
        return float(img[region].astype(float).std())

    plain = cut_clip(textured_frames(15), event, focal, tmp_path / "a.mp4", fps=FPS, others=other)
    blurred = cut_clip(
        textured_frames(15),
        event,
        focal,
        tmp_path / "b.mp4",
        fps=FPS,
        others=other,
        blur_bystanders=True,
    )
    _, a = decode(plain.path)
    _, b = decode(blurred.path)
    assert detail(a[7], face_other) > 40  # noise survives encoding when not asked
    assert detail(b[7], face_other) < 0.3 * detail(a[7], face_other)
    assert detail(b[7], face_focal) > 0.8 * detail(a[7], face_focal)  # the focal face stays


def test_empty_window_is_an_error(tmp_path: Path) -> None:
    from readtheroom.errors import StageTwoError

    with pytest.raises(StageTwoError, match="no frames for event ev1"):
        cut_clip([], synthetic_event(), synthetic_track("facing"), tmp_path / "c.mp4", fps=FPS)
    assert not list(tmp_path.iterdir())


def test_large_frames_are_scaled_down_with_their_box(tmp_path: Path) -> None:
    event = synthetic_event(TriggerKind.PROXEMIC)
    track = synthetic_track("facing", n_frames=6, x_px=400.0)  # box x 330..470, y 60..360
    frames = synthetic_frames(6, size=(720, 1280))
    clip = cut_clip(frames, event, track, tmp_path / "c.mp4", fps=FPS, max_side_px=640)
    ctx, decoded = decode(clip.path)
    assert (ctx.width, ctx.height) == (640, 360)
    # the left edge moves to x = 165, the rows to 30..180
    assert np.abs(decoded[0][100, 166].astype(int) - (255, 140, 0)).max() < 40
    assert np.abs(decoded[0][100, 175].astype(int) - (255, 140, 0)).max() > 40


@pytest.mark.realdata
def test_clip_from_real_footage(realdata: Path, tmp_path: Path) -> None:
    from readtheroom.recordings import open_recording

    with open_recording(realdata / "two_girls_turns.mp4") as rec:
        fps = float(rec.fps)
        frames = [f for f in rec.frames(start_s=1.0, end_s=2.0) if f.t_s < 2.0]
    assert frames and frames[0].rgb.shape == (720, 1280, 3)
    event = synthetic_event(TriggerKind.PROXEMIC, t_start_s=1.0, t_end_s=3.0)
    n = len(frames)
    # fixed boxes around the left girl (focal) and the right girl (bystander, no keypoints)
    focal = synthetic_track("facing", n_frames=n, fps=fps, t0_s=frames[0].t_s, x_px=400.0)
    other = synthetic_track(
        "facing", n_frames=n, fps=fps, t0_s=frames[0].t_s, track_id=2, x_px=900.0
    )
    for c in other.columns:
        if c.endswith("_conf"):
            other[c] = 0.0  # no keypoints: the top of the box is blurred
    clip = cut_clip(
        frames, event, focal, tmp_path / "real.mp4", fps=fps, others=other, blur_bystanders=True
    )
    ctx, decoded = decode(clip.path)
    assert (ctx.name, ctx.pix_fmt, ctx.width, ctx.height) == ("h264", "yuv420p", 960, 540)
    assert len(decoded) == n
    s = 960 / 1280
    edge = (int(200 * s), int(330 * s) + 1)  # left edge of the focal box
    assert np.abs(decoded[0][edge].astype(int) - (255, 140, 0)).max() < 50
    assert top_level_boxes(Path(clip.path).read_bytes()).index("moov") < top_level_boxes(
        Path(clip.path).read_bytes()
    ).index("mdat")


def test_clip_job_holds_flags_and_contexts_one_way() -> None:
    """One rule for a clip's frames ([start, end) with a quarter-frame tolerance) and one
    for its flagged frames (the focal person's p_gaze at or above the threshold)."""
    import pandas as pd

    from readtheroom.records import PreambleEvent, TriggerKind
    from readtheroom.stage2.job import ClipJob, window_scores

    event = PreambleEvent("e", 1, TriggerKind.GAZE, 3.0, 5.0, 5.0, 0.9)
    job = ClipJob.for_event(event, 15.0)
    assert (job.start_s, job.end_s) == (1.0, 7.0)
    # frame times that differ from the grid in the last bits still fall on the same side
    assert job.holds(1.0 - 1e-12) and job.holds(7.0 - 1 / 15) and not job.holds(7.0 - 1e-12)
    t = [i / 15 for i in range(0, 120)]
    p = [0.9 if 4.0 <= x <= 4.5 else 0.2 for x in t]
    flagged = job.flagged(t, p, threshold=0.5)
    assert flagged and all(4.0 <= x <= 4.5 for x in flagged)
    assert len(flagged) == sum(4.0 <= x <= 4.5 for x in t)
    # an events file has no per-frame scores: the preamble window that fired is flagged
    assert set(job.flagged(t, window_scores(event, t), 0.5)) == {x for x in t if 3.0 <= x <= 5.0}
    plain = PreambleEvent("p", 1, TriggerKind.GAZE, 3.0, 5.0, 5.0, 0.0)
    assert (ClipJob.for_event(plain, 15.0, plain=True).start_s, job.end_s) == (3.0, 7.0)
    table = pd.DataFrame({"t_s": t, "track_id": [1] * len(t), "distance_m": [2.0] * len(t)})
    ctx = job.context(table, flagged)
    assert ctx.green_t_s == flagged and len(ctx.focal_track) == len(job.rows(table)) == 90


#: Cuts one clip in a child process and prints its media_sha256 and frames_sha256;
#: argv: one-cpu|all-cpus, noise|flat, the clip's path.
_CUT_IN_CHILD = (
    "import os, sys\n"
    "import numpy as np\n"
    "from readtheroom.stage2 import cut_clip\n"
    "from readtheroom.stage2.testing.tracks import synthetic_event, synthetic_frames, "
    "synthetic_track\n"
    "if sys.argv[1] == 'one-cpu': os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})\n"
    "frames = synthetic_frames(60, size=(240, 320))\n"
    "rng = np.random.default_rng(0)\n"
    "for i, f in enumerate(frames):\n"
    "    f.rgb[:] = rng.integers(0, 255, f.rgb.shape) if sys.argv[2] == 'noise' else 100 + i\n"
    "clip = cut_clip(frames, synthetic_event(), synthetic_track('facing', n_frames=60, "
    "x_px=100.0), sys.argv[3], fps=15.0)\n"
    "print(clip.media_sha256, clip.frames_sha256)\n"
)


def cut_in_child(
    out: Path, cpus: str, frames: str, env: dict[str, str] | None = None
) -> tuple[str, str]:
    import os
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-c", _CUT_IN_CHILD, cpus, frames, str(out)],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, **(env or {})},
    )
    media, pictures = proc.stdout.split()
    return media, pictures


def test_a_clip_is_the_same_bytes_on_one_cpu_and_on_two(tmp_path: Path) -> None:
    # A clip cut on a one-CPU worker should be the file a two-CPU machine cut (x264's
    # default thread count follows the CPUs).
    import os

    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("needs two CPUs to compare with one")
    one, two = (cut_in_child(tmp_path / f"{c}.mp4", c, "noise") for c in ("one-cpu", "all-cpus"))
    assert one == two and len(one[0]) == 64


def test_a_clips_frames_sha256_is_the_same_whatever_memory_the_process_freed(
    tmp_path: Path,
) -> None:
    # The flaky `reason` test: the same flat frames cut twice in one pytest worker came
    # out as other bytes, so the replay found no answer. x264's macroblock tree reads
    # memory it never wrote; glibc filling every allocation with 0xfe (MALLOC_PERTURB_=1,
    # from the heap rather than fresh zeroed pages) makes it choose otherwise. What the
    # clip shows, its cache key, does not change.
    dirty = {"MALLOC_PERTURB_": "1", "MALLOC_MMAP_THRESHOLD_": str(32 * 2**20)}
    _, clean = cut_in_child(tmp_path / "clean.mp4", "all-cpus", "flat", {"MALLOC_PERTURB_": "0"})
    _, after_dirt = cut_in_child(tmp_path / "dirty.mp4", "all-cpus", "flat", dirty)
    assert after_dirt == clean and len(clean) == 64


def test_frames_sha256_names_the_pictures_not_the_file(tmp_path: Path) -> None:
    event = synthetic_event()
    frames = synthetic_frames(20, size=(240, 320))
    plain = encode_clip(tmp_path / "a.mp4", frames, event, fps=FPS)
    tagged = encode_clip(tmp_path / "b.mp4", frames, event, fps=FPS, metadata={"comment": "x"})
    assert Path(plain.path).read_bytes() != Path(tagged.path).read_bytes()
    assert plain.media_sha256 != tagged.media_sha256
    assert plain.frames_sha256 == tagged.frames_sha256 and len(plain.frames_sha256) == 64
    # one pixel, one frame fewer, another quality: other pictures
    touched = [*frames[:-1], dataclasses.replace(frames[-1], rgb=frames[-1].rgb.copy())]
    touched[-1].rgb[10, 10] = 0
    others = [
        encode_clip(tmp_path / "c.mp4", touched, event, fps=FPS),
        encode_clip(tmp_path / "d.mp4", frames[:-1], event, fps=FPS),
        encode_clip(tmp_path / "e.mp4", frames, event, fps=FPS, crf=30),
    ]
    assert len({plain.frames_sha256, *(c.frames_sha256 for c in others)}) == 4
