"""Cutting an event's clip: draw the focal person's box, blur bystanders' faces on
request, encode H.264 (yuv420p, +faststart) with PyAV's bundled libx264.

The clip's ``frames_sha256`` hashes the yuv420p pictures handed to x264 (a SHA-256 of its
settings and each picture's BLAKE3, :func:`picture_digest`), not the file: it is the
response cache's media key.

Frames are annotated in I420 (Y, then U and V at half size): the engine's ring already
holds them so, and x264 takes them as they are; an RGB frame is converted once, with the
same cv2 conversion as the ring's. A box drawn on RGB then subsampled cost a round trip
(I420 -> RGB -> yuv420p, ~9 ms a 960x540 frame) for a few lines.

H.264 in MP4 with the moov atom first is what Gemini, vLLM and browsers all read;
OpenCV's mp4v is refused by browsers and misread by Qwen-VL. The box is blue for a gaze
event, orange for a proxemic one, green on frames the gaze detector flagged, and only the
focal person gets one (set-of-marks prompting: one referent per video).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import logging
import os
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from fractions import Fraction
from pathlib import Path
from typing import Any, cast

import av
import blake3
import cv2
import numpy as np
import pandas as pd

from readtheroom.errors import StageTwoError
from readtheroom.records import KP, Clip, Frame, ImageArray, PreambleEvent, TriggerKind

log = logging.getLogger(__name__)

# RGB colours of the box.
BLUE = (0, 90, 255)
ORANGE = (255, 140, 0)
GREEN = (0, 220, 0)
BOX_RGB = {TriggerKind.GAZE: BLUE, TriggerKind.PROXEMIC: ORANGE}
_HEAD = [KP[n] for n in ("nose", "left_eye", "right_eye", "left_ear", "right_ear")]


#: Clips are scaled down to this long side: VLMs see about that much anyway (Gemini's
#: default media resolution), and a smaller clip encodes faster.
CLIP_MAX_SIDE_PX = 960


def _rows_by_time(rows: pd.DataFrame | None) -> tuple[np.ndarray, list[pd.DataFrame]]:
    """Rows grouped by frame time, for nearest-time lookup (index offsets do not matter)."""
    if rows is None or len(rows) == 0:
        return np.zeros(0), []
    groups = list(rows.groupby("t_s", sort=True))
    return np.array([t for t, _ in groups], dtype=np.float64), [g for _, g in groups]


def _at(
    times: np.ndarray, groups: list[pd.DataFrame], t_s: float, tol_s: float
) -> pd.DataFrame | None:
    if len(times) == 0:
        return None
    i = int(np.searchsorted(times, t_s))
    best = min((j for j in (i - 1, i) if 0 <= j < len(times)), key=lambda j: abs(times[j] - t_s))
    return groups[best] if abs(times[best] - t_s) <= tol_s else None


def face_box(
    row: Mapping[str, Any], width_px: int, height_px: int, scale: float = 1.0
) -> tuple[int, int, int, int] | None:
    """A square around the head keypoints (or the top of the bbox when none are seen), in
    the pixels of an image ``scale`` times the keypoints' frame."""
    pts = [
        (float(row[f"{name}_x"]), float(row[f"{name}_y"]))
        for name, idx in KP.items()
        if idx in _HEAD and float(row[f"{name}_conf"]) > 0.2 and np.isfinite(row[f"{name}_x"])
    ]
    x1, y1, x2, y2 = (float(row[c]) for c in ("bbox_x1", "bbox_y1", "bbox_x2", "bbox_y2"))
    if not all(np.isfinite(v) for v in (x1, y1, x2, y2)):
        return None
    if pts:
        xs, ys = zip(*pts, strict=True)
        cx, cy = float(np.mean(xs)), float(np.mean(ys))
        half = max(max(xs) - min(xs), max(ys) - min(ys), 0.18 * (x2 - x1)) * 0.9 + 4.0
    else:
        cx, cy = (x1 + x2) / 2.0, y1 + 0.12 * (y2 - y1)
        half = 0.25 * (x2 - x1) + 4.0
    cx, cy, half = cx * scale, cy * scale, half * scale
    box = (int(cx - half), int(cy - half), int(cx + half), int(cy + half))
    bx1, by1 = max(0, box[0]), max(0, box[1])
    bx2, by2 = min(width_px, box[2]), min(height_px, box[3])
    return (bx1, by1, bx2, by2) if bx2 > bx1 and by2 > by1 else None


def i420_planes(i420: ImageArray) -> tuple[ImageArray, ImageArray, ImageArray]:
    """Views of an I420 picture's Y, U and V planes (``1.5 H x W`` uint8, contiguous)."""
    h, w = i420.shape[0] * 2 // 3, i420.shape[1]
    flat = i420.reshape(-1)  # a view: U and V straddle rows when H / 2 is odd
    if not np.shares_memory(flat, i420):
        raise ValueError("i420_planes needs a contiguous picture (views are drawn on)")
    n = h * w
    u = flat[n : n + n // 4].reshape(h // 2, w // 2)
    v = flat[n + n // 4 :].reshape(h // 2, w // 2)
    return i420[:h], u, v


def rgb_to_i420(rgb: ImageArray) -> ImageArray:
    """An even-sized RGB picture as I420 (BT.601 limited range, like swscale's yuv420p)."""
    return np.asarray(cv2.cvtColor(rgb, cv2.COLOR_RGB2YUV_I420), np.uint8)


@functools.cache
def ycbcr(rgb: tuple[int, int, int]) -> tuple[int, int, int]:
    """An RGB colour's Y', Cb, Cr by the conversion the pictures get (so a box on I420 is
    the colour a box drawn on RGB would be)."""
    i420 = rgb_to_i420(np.full((2, 2, 3), rgb, np.uint8))
    y, u, v = i420_planes(i420)
    return int(y[0, 0]), int(u[0, 0]), int(v[0, 0])


def blur_region(img: ImageArray, box: tuple[int, int, int, int]) -> None:
    """Pixelate then blur ``box`` in place: unrecognisable, still reads as a face."""
    x1, y1, x2, y2 = box
    roi = img[y1:y2, x1:x2]
    h, w = roi.shape[:2]
    small = cv2.resize(roi, (max(1, w // 12), max(1, h // 12)), interpolation=cv2.INTER_AREA)
    coarse = cv2.resize(small, (w, h), interpolation=cv2.INTER_NEAREST)
    k = max(3, (min(w, h) // 4) | 1)
    img[y1:y2, x1:x2] = cv2.GaussianBlur(coarse, (k, k), 0)


def _box_corners(
    row: Mapping[str, Any], scale: float
) -> tuple[tuple[int, int], tuple[int, int]] | None:
    """A keypoints row's box in the picture's pixels (None: no box on this row)."""
    x1, y1, x2, y2 = (float(row[c]) * scale for c in ("bbox_x1", "bbox_y1", "bbox_x2", "bbox_y2"))
    if not all(np.isfinite(v) for v in (x1, y1, x2, y2)):
        return None
    return (int(x1), int(y1)), (int(x2), int(y2))


def _line_px(height_px: int, width_px: int) -> int:
    """The box's line width: thin lines blur away in 4:2:0."""
    return max(3, round(min(height_px, width_px) / 120))


def draw_box(
    img: ImageArray, row: Mapping[str, Any], rgb: tuple[int, int, int], scale: float = 1.0
) -> None:
    """The focal box on an RGB picture (the reference :func:`draw_box_i420` matches)."""
    corners = _box_corners(row, scale)
    if corners is not None:
        cv2.rectangle(img, *corners, rgb, _line_px(*img.shape[:2]))


def blur_region_i420(i420: ImageArray, box: tuple[int, int, int, int]) -> None:
    """:func:`blur_region` on each plane of an I420 picture (``box`` in Y's pixels)."""
    y, u, v = i420_planes(i420)
    blur_region(y, box)
    x1, y1, x2, y2 = box
    half = (x1 // 2, y1 // 2, max(x1 // 2 + 1, (x2 + 1) // 2), max(y1 // 2 + 1, (y2 + 1) // 2))
    blur_region(u, half)
    blur_region(v, half)


def draw_box_i420(
    i420: ImageArray, row: Mapping[str, Any], rgb: tuple[int, int, int], scale: float = 1.0
) -> None:
    """:func:`draw_box` on an I420 picture: the lines on Y at full resolution, on U and V
    at half (where 4:2:0 would have put the RGB box's colour)."""
    corners = _box_corners(row, scale)
    if corners is None:
        return
    y, u, v = i420_planes(i420)
    thickness = _line_px(*y.shape)
    luma, cb, cr = ycbcr(rgb)
    cv2.rectangle(y, *corners, luma, thickness)
    (x1, y1), (x2, y2) = corners
    half_corners = ((x1 // 2, y1 // 2), (x2 // 2, y2 // 2))
    half = max(1, round(thickness / 2))
    cv2.rectangle(u, *half_corners, cb, half)
    cv2.rectangle(v, *half_corners, cr, half)


def picture_digest(i420: ImageArray) -> bytes:
    """What ``frames_sha256`` takes of one picture: the BLAKE3 of its I420 planes, one
    after another, without line padding (memory nobody wrote). Without SHA extensions in
    the CPU, SHA-256 of a 960x540 picture cost ~3 ms, hashlib's BLAKE2b ~2 ms, BLAKE3
    (one thread, its SIMD code) ~0.3 ms (bench/RESULTS.md, session 9); the clip's digest
    stays SHA-256 over these."""
    if not i420.flags.c_contiguous:
        raise ValueError("picture_digest needs a contiguous I420 picture")
    return blake3.blake3(i420.data).digest()


def _even(img: ImageArray) -> ImageArray:
    """yuv420p needs even width and height: drop a last odd row / column."""
    h, w = img.shape[:2]
    return img[: h - h % 2, : w - w % 2]


class ClipEncoder:
    """An event's clip encoded frame by frame, as the frames arrive.

    The streaming engine feeds it while the clip's padding is still being recorded, so the
    clip is ready the moment its last frame is in; :func:`cut_clip` is the batch form.
    Written to a temporary file beside ``out_path`` and renamed on :meth:`close`.

    Each frame is annotated in I420 here (one thread) and hashed as it goes to x264, from
    the one buffer x264 reads: ``Clip.frames_sha256`` is SHA-256 over the encoder
    settings (size and rate included), each picture's :func:`picture_digest` and the
    frame count, so it names what the clip shows whatever bytes x264 makes of it.
    """

    def __init__(
        self,
        out_path: str | os.PathLike[str],
        event: PreambleEvent,
        *,
        fps: float,
        blur_bystanders: bool = False,
        max_side_px: int | None = CLIP_MAX_SIDE_PX,
        crf: int = 23,
        preset: str = "veryfast",
    ) -> None:
        self.out = Path(out_path)
        self.out.parent.mkdir(parents=True, exist_ok=True)
        self.event, self.fps = event, fps
        self.blur_bystanders, self.max_side_px = blur_bystanders, max_side_px
        self.crf, self.preset = crf, preset
        self.colour = BOX_RGB[event.kind]
        self.rate = Fraction(fps).limit_denominator(1001)
        fd, tmp_name = tempfile.mkstemp(
            prefix=f".{self.out.name}.", suffix=".mp4", dir=self.out.parent
        )
        os.close(fd)
        self.tmp = Path(tmp_name)
        self.container = av.open(
            str(self.tmp), "w", format="mp4", options={"movflags": "+faststart"}
        )
        self.stream: av.VideoStream | None = None
        self.first_t: float | None = None
        self.last_t = 0.0
        self.n = 0
        self._frames = hashlib.sha256()

    def add(
        self,
        frame: Frame,
        focal: Mapping[str, Any] | None,
        others: Iterable[Mapping[str, Any]] = (),
        flagged: bool = False,
    ) -> None:
        """Annotate and encode one RGB frame: the focal person's row (or None when not
        seen; keypoints-Parquet column names, e.g. ``bbox_x1`` and ``nose_x``), everyone
        else's rows (faces blurred on request), green when ``flagged``. Scaled down to
        ``max_side_px`` first, then converted to I420 once (:meth:`add_i420`)."""
        img = frame.rgb
        scale = self._scale_for(max(img.shape[:2]))
        if scale < 1.0:
            size = (round(img.shape[1] * scale), round(img.shape[0] * scale))
            img = np.asarray(cv2.resize(img, size, interpolation=cv2.INTER_AREA), np.uint8)
        i420 = rgb_to_i420(np.ascontiguousarray(_even(img)))
        self._add(frame.index, frame.t_s, i420, scale, focal, others, flagged)

    def add_i420(
        self,
        index: int,
        t_s: float,
        i420: ImageArray,
        focal: Mapping[str, Any] | None,
        others: Iterable[Mapping[str, Any]] = (),
        flagged: bool = False,
    ) -> None:
        """:meth:`add` for a picture already in I420 (the engine's ring), left untouched
        (annotated on a copy). Larger than ``max_side_px``, its planes are scaled down."""
        h, w = i420.shape[0] * 2 // 3, i420.shape[1]
        scale = self._scale_for(max(h, w))
        if scale < 1.0:
            size = (round(w * scale) // 2 * 2, round(h * scale) // 2 * 2)
            small = np.empty((size[1] * 3 // 2, size[0]), np.uint8)
            for src, dst, div in zip(i420_planes(i420), i420_planes(small), (1, 2, 2), strict=True):
                dst[:] = cv2.resize(
                    src, (size[0] // div, size[1] // div), interpolation=cv2.INTER_AREA
                )
            i420 = small
        else:
            i420 = np.array(i420, dtype=np.uint8, copy=True, order="C")
        self._add(index, t_s, i420, scale, focal, others, flagged)

    def _scale_for(self, side_px: int) -> float:
        """How much a picture whose long side is ``side_px`` is scaled down (1: not)."""
        mx = self.max_side_px
        return 1.0 if not mx or side_px <= mx else mx / side_px

    def _add(
        self,
        index: int,
        t_s: float,
        i420: ImageArray,
        scale: float,
        focal: Mapping[str, Any] | None,
        others: Iterable[Mapping[str, Any]],
        flagged: bool,
    ) -> None:
        h, w = i420.shape[0] * 2 // 3, i420.shape[1]
        if self.blur_bystanders:
            for row in others:
                if int(row["track_id"]) == self.event.track_id:
                    continue
                box = face_box(row, w, h, scale)
                if box is not None:
                    blur_region_i420(i420, box)
        if focal is not None:
            draw_box_i420(i420, focal, GREEN if flagged else self.colour, scale)
        if self.stream is None:
            self.stream = self.container.add_stream("libx264", rate=self.rate)
            self.stream.width, self.stream.height = w, h
            self.stream.pix_fmt = "yuv420p"
            # One encoder thread: x264's output depends on its thread count, which by
            # default follows the CPUs the process may use (the same clip cut on one CPU
            # and on two gave other bytes). Even so the bytes are not a clip's identity:
            # x264's macroblock tree reads memory it never wrote, so the same frames can
            # come out as other bytes after the process freed other data there (the
            # cache keys frames_sha256 instead). Without the tree the bytes are stable,
            # but a 6 s 960x540 clip takes twice the bytes (bench/RESULTS.md, session 8).
            self.stream.options = {"crf": str(self.crf), "preset": self.preset, "threads": "1"}
            settings = {
                "codec": "libx264",
                "pix_fmt": "yuv420p",
                "width_px": w,
                "height_px": h,
                "rate_fps": str(self.rate),
                **self.stream.options,
            }
            self._frames.update(json.dumps(settings, sort_keys=True).encode())
        elif (w, h) != (self.stream.width, self.stream.height):
            raise StageTwoError(
                f"{self.out}: frame {index} is {w}x{h}, "
                f"the clip is {self.stream.width}x{self.stream.height}; frames must share one size"
            )
        self._frames.update(picture_digest(i420))
        # x264 reads the planes from this array, which is ours (a copy, a conversion or a
        # scaled picture) and contiguous (``strides[0]`` is Y's line, half that U's and
        # V's): from_ndarray would copy it twice more (bytes, then line by line)
        vf = av.VideoFrame.from_numpy_buffer(i420, format="yuv420p")
        vf.pts = self.n
        vf.time_base = 1 / self.rate
        self.container.mux(self.stream.encode(vf))
        self.first_t = t_s if self.first_t is None else self.first_t
        self.last_t = t_s
        self.n += 1

    def close(self) -> Clip:
        """Finish the file and return its record (``media_sha256`` of the bytes,
        ``frames_sha256`` of the pictures)."""
        try:
            if self.stream is None:
                raise StageTwoError(
                    f"{self.out}: no frames for event {self.event.event_id} in its window; "
                    "check the event times against the recording"
                )
            self.container.mux(self.stream.encode(None))
            self.container.close()
            data = self.tmp.read_bytes()
            self.tmp.chmod(0o644)  # mkstemp makes 0600; clips are meant to be viewed and served
            self.tmp.replace(self.out)
        except BaseException:
            self.abort()
            raise
        assert self.first_t is not None
        log.debug("clip %s: %d frames, %d bytes", self.out, self.n, len(data))
        return Clip(
            event_id=self.event.event_id,
            path=str(self.out),
            kind=self.event.kind,
            t_start_s=self.first_t,
            t_end_s=self.last_t + 1.0 / self.fps,
            fps=self.fps,
            media_sha256=hashlib.sha256(data).hexdigest(),
            frames_sha256=self._frames_digest(),
        )

    def _frames_digest(self) -> str:
        digest = self._frames.copy()
        digest.update(f"frames={self.n}".encode())
        return digest.hexdigest()

    def abort(self) -> None:
        with contextlib.suppress(Exception):
            self.container.close()
        self.tmp.unlink(missing_ok=True)


def cut_clip(
    frames: Iterable[Frame],
    event: PreambleEvent,
    focal_track: pd.DataFrame,
    out_path: str | os.PathLike[str],
    *,
    fps: float,
    green_t_s: Sequence[float] = (),
    others: pd.DataFrame | None = None,
    blur_bystanders: bool = False,
    max_side_px: int | None = CLIP_MAX_SIDE_PX,
    crf: int = 23,
    preset: str = "veryfast",
) -> Clip:
    """Annotate and encode ``frames`` (already the clip window) into ``out_path``.

    ``focal_track``: keypoints rows of the focal track (bbox per frame); ``others``: rows
    of everyone else, whose faces are blurred when ``blur_bystanders``. Frames larger than
    ``max_side_px`` are scaled down first: VLMs see about that much anyway (Gemini's
    default media resolution, Qwen2.5-VL's pixel budget) and libx264 at 720p costs ~50 ms
    a frame on two cores. Written atomically;
    ``Clip.media_sha256`` is the hash of the file's bytes, ``Clip.frames_sha256`` that of
    the pictures encoded (the response cache's key).
    """
    tol_s = 0.5 / fps
    focal_t, focal_g = _rows_by_time(focal_track)
    other_t, other_g = _rows_by_time(others if blur_bystanders else None)
    greens = np.sort(np.asarray(list(green_t_s), dtype=np.float64))
    enc = ClipEncoder(
        out_path,
        event,
        fps=fps,
        blur_bystanders=blur_bystanders,
        max_side_px=max_side_px,
        crf=crf,
        preset=preset,
    )
    try:
        for frame in frames:
            focal = _at(focal_t, focal_g, frame.t_s, tol_s)
            others_now = _at(other_t, other_g, frame.t_s, tol_s)
            flagged = len(greens) > 0 and float(np.min(np.abs(greens - frame.t_s))) <= tol_s
            enc.add(
                frame,
                None if focal is None else cast(dict[str, Any], focal.iloc[0].to_dict()),
                ()
                if others_now is None
                else cast(list[dict[str, Any]], others_now.to_dict("records")),
                flagged,
            )
    except BaseException:
        enc.abort()
        raise
    return enc.close()
