"""What the LiteRT runtimes share: MediaPipe's shipped models run without its graphs.

The face mesh (:mod:`.face_models`) and BlazePose's followers (:mod:`.pose_models`) call
the ``.tflite`` files inside the ``mediapipe==0.10.14`` wheel through ``ai_edge_litert``
and write the graphs' other steps out in numpy and OpenCV (bench/RESULTS.md, issue 17
session 9). Both need a quiet one-thread interpreter, MediaPipe's SSD anchor grid and
the logistic activation; they are here once.
"""

from __future__ import annotations

import importlib
import importlib.util
import math
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from readtheroom.errors import MissingExtraError

from .native_logs import quiet_native_logs

#: The pip requirement the LiteRT runtimes need (the mediapipe extra holds it).
LITERT_REQUIREMENT = "ai-edge-litert==2.3.0"


def mediapipe_modules_dir(feature: str) -> Path:
    """The ``modules`` folder of the mediapipe wheel, where its ``.tflite`` files are,
    found without importing mediapipe (its import costs start-up time, and nothing run
    through LiteRT needs its graphs)."""
    spec = importlib.util.find_spec("mediapipe")
    if spec is None or not spec.submodule_search_locations:
        raise MissingExtraError(feature, "mediapipe", "mediapipe==0.10.14")
    return Path(next(iter(spec.submodule_search_locations))) / "modules"


def mediapipe_model(relative: str, feature: str) -> Path:
    """A ``.tflite`` file shipped in the mediapipe wheel (``relative`` to its modules)."""
    path = mediapipe_modules_dir(feature) / relative
    if not path.is_file():
        raise MissingExtraError(f"{feature} ({path} is missing)", "mediapipe", "mediapipe==0.10.14")
    return path


def interpreter_class(feature: str) -> Any:
    """``ai_edge_litert.interpreter.Interpreter``, or :class:`MissingExtraError` naming
    ``feature`` and the extra."""
    try:
        return importlib.import_module("ai_edge_litert.interpreter").Interpreter
    except ImportError as err:
        raise MissingExtraError(feature, "mediapipe", LITERT_REQUIREMENT) from err


def new_interpreter(model: bytes | Path, feature: str) -> Any:
    """A one-thread LiteRT interpreter (XNNPACK) on ``model`` (its bytes or its file),
    its tensors allocated. One thread at a time may use it: interpreters are not
    thread-safe."""
    interpreter = interpreter_class(feature)
    source = {"model_path": str(model)} if isinstance(model, Path) else {"model_content": model}
    with quiet_native_logs():  # "INFO: Created TensorFlow Lite XNNPACK delegate for CPU."
        it = interpreter(**source, num_threads=1)
        it.allocate_tensors()
    return it


def sigmoid(x: npt.NDArray[np.floating[Any]]) -> npt.NDArray[np.float64]:
    """The logistic function in float64 (the graphs' SIGMOID activations)."""
    with np.errstate(over="ignore"):  # exp overflows to inf for very negative x: 1 / inf = 0
        out: npt.NDArray[np.float64] = 1.0 / (1.0 + np.exp(-x.astype(np.float64)))
    return out


def ssd_anchor_centres(
    strides: tuple[int, ...], input_size_px: int, anchors_per_layer: int = 2
) -> npt.NDArray[np.float64]:
    """SsdAnchorsCalculator with ``fixed_anchor_size`` and one aspect ratio: the ``(n,
    2)`` anchor centres in [0, 1], x first. Every anchor is 1 x 1, so only centres
    matter; consecutive layers of one stride share a grid, with ``anchors_per_layer``
    anchors a cell for each of them (2 with the interpolated anchor, 1 without; anchor
    offset 0.5)."""
    out = []
    i = 0
    while i < len(strides):
        j = i
        while j < len(strides) and strides[j] == strides[i]:
            j += 1
        n = math.ceil(input_size_px / strides[i])
        ys, xs = np.meshgrid((np.arange(n) + 0.5) / n, (np.arange(n) + 0.5) / n, indexing="ij")
        cells = np.stack([xs.ravel(), ys.ravel()], axis=1)
        out.append(np.repeat(cells, anchors_per_layer * (j - i), axis=0))
        i = j
    return np.concatenate(out).astype(np.float64)


__all__ = [
    "LITERT_REQUIREMENT",
    "interpreter_class",
    "mediapipe_model",
    "mediapipe_modules_dir",
    "new_interpreter",
    "sigmoid",
    "ssd_anchor_centres",
]
