"""Silence what native libraries (MediaPipe, TFLite, absl) write straight to fd 2.

MediaPipe 0.10.14 logs through absl before ``absl::InitializeLog()``, so every message
goes to stderr whatever ``GLOG_minloglevel`` or ``TF_CPP_MIN_LOG_LEVEL`` say; TFLite
prints its XNNPACK line with ``fprintf``. Each landmarker that starts prints 3-4 lines,
one of which ("GPU suport is not available ... Unable to initialize EGL") reads like a
failure on every CPU-only machine. The only switch left is the file descriptor itself:
:func:`quiet_native_logs` points fd 2 at ``/dev/null`` while a native graph starts.

Set ``READTHEROOM_NATIVE_LOGS=1`` to see them (``readtheroom -vv`` does).

:func:`import_mediapipe` also keeps ``import mediapipe`` from importing
``matplotlib.pyplot`` (its drawing helpers do, at import; nothing here draws with them),
nor matplotlib itself: 0.5-1.9 s of every run's start-up (bench/RESULTS.md, issue 17
sessions 8 and 9).
"""

from __future__ import annotations

import importlib
import os
import sys
import threading
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType

from readtheroom.errors import MissingExtraError

SHOW_ENV = "READTHEROOM_NATIVE_LOGS"

_lock = threading.RLock()


def native_logs_shown() -> bool:
    """Whether native libraries may write to stderr (``READTHEROOM_NATIVE_LOGS`` set)."""
    return os.environ.get(SHOW_ENV, "").strip().lower() not in ("", "0", "false", "no")


@contextmanager
def quiet_native_logs() -> Iterator[None]:
    """Within the block, what anything writes to fd 2 is dropped.

    Keep the block short (a graph's start): the descriptor is process-wide, so Python
    writing to stderr from another thread meanwhile is dropped too.
    """
    if native_logs_shown():
        yield
        return
    with _lock:  # nested or concurrent blocks must restore the real stderr, not /dev/null
        try:
            if sys.stderr is not None:
                sys.stderr.flush()
            saved = os.dup(2)
        except (OSError, ValueError):  # no fd 2 (a closed or replaced stderr): nothing to hide
            yield
            return
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, 2)
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            os.close(devnull)


def ignore_mediapipe_protobuf_warning() -> None:
    """mediapipe 0.10.14 calls a protobuf API that protobuf 4.25 marks deprecated, on
    every result, from worker threads; the warning is nothing a user can act on."""
    warnings.filterwarnings(
        "ignore",
        message=r"SymbolDatabase\.GetPrototype\(\) is deprecated",
        category=UserWarning,
    )


def import_mediapipe(feature: str, module: str = "mediapipe") -> ModuleType:
    """``module`` (mediapipe or one of its submodules) with the protobuf warning above
    ignored; without the extra, :class:`MissingExtraError` saying ``feature`` needs it."""
    try:
        with _pyplot_deferred():
            imported = importlib.import_module(module)
    except ImportError as err:
        raise MissingExtraError(feature, "mediapipe", "mediapipe==0.10.14") from err
    ignore_mediapipe_protobuf_warning()
    return imported


class _Deferred(ModuleType):
    """Stands for a module (``matplotlib``, ``matplotlib.pyplot``) in the module that
    imported it while mediapipe was being imported: the real one is imported at the first
    use of any of its names."""

    def __getattr__(self, name: str) -> object:
        return getattr(importlib.import_module(self.__name__), name)


@contextmanager
def _pyplot_deferred() -> Iterator[None]:
    """While mediapipe's package is first imported, ``import matplotlib.pyplot`` binds a
    :class:`_Deferred` (its package too, unless matplotlib is imported already: the
    package alone is 0.3 s of start-up); afterwards the names are the real modules'
    again, for anyone (the evaluation figures) who imports them."""
    if "matplotlib.pyplot" in sys.modules or "mediapipe" in sys.modules:
        yield
        return
    names = (
        ["matplotlib.pyplot"]
        if "matplotlib" in sys.modules
        else ["matplotlib", "matplotlib.pyplot"]
    )
    stand_ins = {name: _Deferred(name) for name in names}
    for stand_in in stand_ins.values():
        stand_in.__spec__ = None  # the import system returns a module without a spec as is
    if "matplotlib" in stand_ins:
        # `import matplotlib.pyplot as plt` reads the attribute off the package
        vars(stand_ins["matplotlib"])["pyplot"] = stand_ins["matplotlib.pyplot"]
    sys.modules.update(stand_ins)
    try:
        yield
    finally:
        for name, stand_in in stand_ins.items():
            if sys.modules.get(name) is stand_in:
                del sys.modules[name]
