"""Keypoints of real clips at a chosen size, cached outside the repository.

Pose estimation is the expensive part of a real-footage evaluation (seconds per second
of 720p video on a laptop core), so each clip's keypoints are computed once per size
and backend and kept as Parquet in a cache folder. The cache file's name carries the
clip's name, size, byte length and the sha256 of its bytes (:func:`content_digest`), so
an edited clip is re-run while a copied or re-mounted one (a new mtime) is not.

Sizes: ``"native"`` (the file's own frames) or ``"WxH"``: each frame is resized to fit
inside ``W x H`` with its aspect ratio kept (a 640x480 webcam clip at "640x360" becomes
480x360), never enlarged. Stretching a 4:3 or portrait clip to 16:9 would change the
head geometry every Stage I feature is made of.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import re
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from readtheroom.atomic import atomic_open
from readtheroom.errors import ConfigError
from readtheroom.formats import read_keypoints, write_keypoints
from readtheroom.perception.head_pose import with_head_pose_columns
from readtheroom.records import Frame

log = logging.getLogger(__name__)

NATIVE = "native"
_SIZE = re.compile(r"^(\d+)x(\d+)$")


def parse_size(size: str) -> tuple[int, int] | None:
    """``"native"`` -> None, ``"640x360"`` -> (640, 360); anything else is a ConfigError."""
    if size == NATIVE:
        return None
    m = _SIZE.match(size)
    if not m or int(m[1]) < 16 or int(m[2]) < 16:
        raise ConfigError(f"size {size!r}: use 'native' or WIDTHxHEIGHT, e.g. 640x360")
    return int(m[1]), int(m[2])


def fitted_size(width_px: int, height_px: int, box: tuple[int, int] | None) -> tuple[int, int]:
    """The frame size of a ``width_px x height_px`` video fitted inside ``box``."""
    if box is None:
        return width_px, height_px
    scale = min(box[0] / width_px, box[1] / height_px, 1.0)
    return max(1, round(width_px * scale)), max(1, round(height_px * scale))


class ResizedVideo:
    """A video's frames fitted inside a box (a FrameSource for ``extract_keypoints``);
    with ``every`` n, only every n-th frame, as ``run`` reads a recording at pose's rate
    (frame indices and times stay the video's)."""

    def __init__(self, path: Path, box: tuple[int, int] | None, every: int = 1) -> None:
        from readtheroom.recordings import open_recording

        self.path, self.every = path, every
        with open_recording(path) as rec:
            self.fps = rec.fps
            self.duration_s = rec.duration_s
            self.frame_count = getattr(rec, "frame_count", None)
            self.width_px, self.height_px = fitted_size(rec.width_px, rec.height_px, box)

    def frames(self, start_s: float | None = None, end_s: float | None = None) -> Iterator[Frame]:
        from readtheroom.recordings import open_recording

        with open_recording(self.path) as rec:
            for frame in rec.frames(start_s=start_s, end_s=end_s, every=self.every):
                rgb = frame.rgb
                if rgb.shape[1] != self.width_px or rgb.shape[0] != self.height_px:
                    size = (self.width_px, self.height_px)
                    rgb = np.asarray(cv2.resize(rgb, size, interpolation=cv2.INTER_AREA), np.uint8)
                yield Frame(index=frame.index, t_s=frame.t_s, rgb=rgb)


@functools.cache
def _sha256(path: Path, size_bytes: int, mtime_ns: int) -> str:
    # size and mtime only key the memo, so a file rewritten during the process is hashed
    # again; the cache name itself depends on the bytes alone
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def content_digest(video: Path) -> str:
    """The sha256 of ``video``'s bytes (hashed once per process; the shared clips are a
    few MB, milliseconds each). Size and mtime alone missed every cache when the clips
    were copied into place again; the bytes are what the keypoints depend on."""
    st = video.stat()
    return _sha256(video.resolve(), st.st_size, st.st_mtime_ns)


def cache_path(
    video: Path,
    size: str,
    backend: str,
    cache_dir: Path,
    pose_width_px: int | None = None,
    every: int = 1,
) -> Path:
    """The cache file of ``video`` at ``size``: its name carries the clip's byte length,
    the start of its content's sha256, the backend's ``revision`` (a fixed backend
    re-runs), the working width pose ran at (``pose_width_px``; None: the frames' own
    size) and, pose on every n-th frame only, ``every``."""
    from readtheroom.perception.base import POSE_BACKENDS

    rev = getattr(POSE_BACKENDS.factory(backend), "revision", 1)
    key = f"{video.stat().st_size}-{content_digest(video)[:16]}"
    width = "" if pose_width_px is None else f".pose{pose_width_px}"
    width += "" if every == 1 else f".every{every}"
    return cache_dir / f"{video.stem}.{size}{width}.{backend}-r{rev}.{key}.parquet"


def clip_keypoints(
    video: str | os.PathLike[str],
    size: str = NATIVE,
    cache_dir: str | os.PathLike[str] | None = None,
    backend: str = "mediapipe",
    head_pose: str | None = None,
    pose_width_px: int | None = None,
    body_fps: float | None = None,
    pose_fps: float | None = None,
) -> pd.DataFrame:
    """Keypoints of ``video`` at ``size``; read from ``cache_dir`` when computed before.

    ``head_pose`` (an estimator of perception.head_pose, e.g. ``facemesh``) adds the
    head-pose columns, computed on the cached keypoints' head crops and cached beside
    them in a sidecar file of their own (:func:`head_pose_cache_path`): keypoint caches
    from before the stream stay valid, and the pose backend does not re-run.

    ``pose_width_px``: pose runs on the frames scaled to this width (as ``run`` does,
    ``perception.working_size``), the keypoints in the frames' pixels; None, or a width
    the frames do not exceed, is the frames' own size (and shares its cache file).

    ``body_fps`` (as ``run --body-fps``, perception.head_led): the whole body at that
    rate only, carried by the face mesh between; keypoints and head pose are
    then made together and cached in one file (needs ``head_pose``; None or 0: the
    body on every frame; :func:`~.realdata.evaluate_realdata` resolves the default).

    ``pose_fps`` (as ``run --pose-fps``, perception.pose_rate): pose on every n-th frame
    only, n the whole frames per step of that rate (2 on a 30 fps clip at 15), the
    table holding those frames; None or 0: every frame.
    """
    from readtheroom.perception import extract_keypoints, frames_per_pose

    path = Path(video)
    box = parse_size(size)
    source = ResizedVideo(path, box)
    every = frames_per_pose(source.fps, pose_fps)
    if every > 1:
        source = ResizedVideo(path, box, every)
    if pose_width_px is not None and pose_width_px >= source.width_px:
        pose_width_px = None  # pose would see the very same pixels
    if body_fps:
        return _head_led_keypoints(
            path, size, source, cache_dir, backend, head_pose, pose_width_px, body_fps
        )
    cached = (
        cache_path(path, size, backend, Path(cache_dir), pose_width_px, every)
        if cache_dir is not None
        else None
    )
    if cached is not None and cached.is_file():
        df = read_keypoints(cached)
    else:
        at = size if pose_width_px is None else f"{size}, pose at {pose_width_px} px wide"
        log.info("pose estimation on %s at %s (%s)", path.name, at, backend)
        df = extract_keypoints(source, backend, width_px=pose_width_px)
        if cached is not None:
            cached.parent.mkdir(parents=True, exist_ok=True)
            write_keypoints(cached, df)
            df = read_keypoints(cached)  # the same dtypes and attrs as a later cached read
    if head_pose is None:
        return df
    poses = clip_head_pose(path, box, df, head_pose, cached, every)
    return with_head_pose_columns(df, poses)


def _head_led_keypoints(
    path: Path,
    size: str,
    source: ResizedVideo,
    cache_dir: str | os.PathLike[str] | None,
    backend: str,
    head_pose: str | None,
    pose_width_px: int | None,
    body_fps: float,
) -> pd.DataFrame:
    """Keypoints with the body at ``body_fps`` and the head pose made with them."""
    from readtheroom.perception import extract_keypoints
    from readtheroom.perception.head_pose import HEAD_POSE_ESTIMATORS

    if head_pose is None:
        raise ConfigError(f"body at {body_fps:g} fps is carried by the head pose: drop 'none'")
    cached = None
    if cache_dir is not None:
        plain = cache_path(path, size, backend, Path(cache_dir), pose_width_px, source.every)
        rev = getattr(HEAD_POSE_ESTIMATORS.factory(head_pose), "revision", 1)
        cached = plain.with_name(
            plain.name.removesuffix(".parquet") + f".body{body_fps:g}.{head_pose}-r{rev}.parquet"
        )
        if cached.is_file():
            return read_keypoints(cached)
    log.info("pose estimation on %s at %s, body at %g fps (%s)", path.name, size, body_fps, backend)
    df = extract_keypoints(
        source, backend, width_px=pose_width_px, head_pose=head_pose, body_fps=body_fps
    )
    if cached is None:
        return df
    cached.parent.mkdir(parents=True, exist_ok=True)
    write_keypoints(cached, df)
    return read_keypoints(cached)


def head_pose_cache_path(keypoints_cache: Path, estimator: str) -> Path:
    """The head-pose sidecar of a keypoints cache file: named by the estimator and its
    ``revision`` (a fixed estimator re-runs)."""
    from readtheroom.perception.head_pose import HEAD_POSE_ESTIMATORS

    rev = getattr(HEAD_POSE_ESTIMATORS.factory(estimator), "revision", 1)
    return keypoints_cache.with_name(
        keypoints_cache.name.removesuffix(".parquet") + f".{estimator}-r{rev}.parquet"
    )


def clip_head_pose(
    path: Path,
    box: tuple[int, int] | None,
    keypoints: pd.DataFrame,
    estimator: str,
    keypoints_cache: Path | None,
    every: int = 1,
) -> pd.DataFrame:
    from readtheroom.perception.head_pose import create_estimator, head_pose_table

    sidecar = head_pose_cache_path(keypoints_cache, estimator) if keypoints_cache else None
    if sidecar is not None and sidecar.is_file():
        return pd.read_parquet(sidecar)
    log.info("head pose (%s) on %s", estimator, path.name)
    est = create_estimator(estimator)
    try:
        poses = head_pose_table(ResizedVideo(path, box, every).frames(), keypoints, est)
    finally:
        est.close()
    if sidecar is not None:
        with atomic_open(sidecar, "wb") as fh:
            poses.to_parquet(fh, index=False)
    return poses


__all__ = [
    "NATIVE",
    "ResizedVideo",
    "cache_path",
    "clip_head_pose",
    "clip_keypoints",
    "content_digest",
    "fitted_size",
    "head_pose_cache_path",
    "parse_size",
]
