"""Build MediaPipe's PoseLandmarker ``.task`` bundle from the models inside the wheel.

``mediapipe==0.10.14`` ships ``pose_detection.tflite`` and ``pose_landmark_full.tflite``
for its legacy solution, without the metadata the Tasks API needs, and the Tasks API
refuses a plain zip of them. We add the input-normalization metadata with MediaPipe's own
metadata writers (detector: mean 127.5, std 127.5, i.e. [-1, 1]; landmarks: mean 0,
std 255, i.e. [0, 1]) and zip the two models under the names the PoseLandmarker graph
looks up. The bundle is built once into a user cache folder; nothing is downloaded.
"""

from __future__ import annotations

import hashlib
import logging
import os
import tempfile
from pathlib import Path

from readtheroom.atomic import write_bytes
from readtheroom.errors import PerceptionError
from readtheroom.perception.litert import mediapipe_modules_dir

log = logging.getLogger(__name__)

DETECTOR_NORM = (127.5, 127.5)  # (mean, std): pixels to [-1, 1]
LANDMARKS_NORM = (0.0, 255.0)  # (mean, std): pixels to [0, 1]
_SOURCES = {
    "pose_detector.tflite": ("pose_detection/pose_detection.tflite", DETECTOR_NORM),
    "pose_landmarks_detector.tflite": ("pose_landmark/pose_landmark_full.tflite", LANDMARKS_NORM),
}
_FORMAT = 1  # bump when the bundle recipe changes, so stale caches are rebuilt


def cache_dir() -> Path:
    """``$READTHEROOM_CACHE``, else ``$XDG_CACHE_HOME/readtheroom``, else ``~/.cache/readtheroom``."""
    env = os.environ.get("READTHEROOM_CACHE")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "readtheroom"


def _with_metadata(model: bytes, name: str, mean: float, std: float) -> bytes:
    from mediapipe.tasks.python.metadata.metadata_writers import metadata_writer, writer_utils

    writer = metadata_writer.MetadataWriter.create(bytearray(model))
    writer.add_general_info(name, "built by readtheroom from the model shipped in mediapipe")
    writer.add_image_input(norm_mean=[mean], norm_std=[std])
    # The graph reads outputs by position; the writer wants one entry per output tensor.
    for i in range(len(writer_utils.get_output_tensor_types(bytearray(model)))):
        writer.add_feature_output(name=f"output_{i}")
    buffer, _ = writer.populate()
    return bytes(buffer)


def pose_landmarker_bundle(directory: str | os.PathLike[str] | None = None) -> Path:
    """Path of the PoseLandmarker bundle, building it on first use.

    The file name carries a hash of the source models, so a different mediapipe wheel
    gets its own bundle.
    """
    modules = mediapipe_modules_dir("the mediapipe pose backend")
    sources: dict[str, tuple[bytes, tuple[float, float]]] = {}
    digest = hashlib.sha256(str(_FORMAT).encode())
    for member, (rel, norm) in _SOURCES.items():
        path = modules / rel
        if not path.is_file():
            raise PerceptionError(
                f"{path}: model missing from the mediapipe wheel; install mediapipe==0.10.14 "
                "(later releases ship no models)"
            )
        data = path.read_bytes()
        digest.update(data)
        sources[member] = (data, norm)
    out_dir = Path(directory) if directory is not None else cache_dir()
    out = out_dir / f"pose_landmarker_{digest.hexdigest()[:16]}.task"
    if out.is_file():
        return out
    from mediapipe.tasks.python.metadata.metadata_writers import model_asset_bundle_utils

    models = {
        member: _with_metadata(data, member.removesuffix(".tflite"), *norm)
        for member, (data, norm) in sources.items()
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    # The bundle writer wants a path; build beside the target, then publish atomically.
    with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
        staged = Path(tmp) / out.name
        model_asset_bundle_utils.create_model_asset_bundle(models, str(staged))
        write_bytes(out, staged.read_bytes())
    log.info("built %s from the models shipped in mediapipe", out)
    return out
