"""The run directory's own bookkeeping: what made each output, who is writing it, and
what an interrupted run left behind.

Each recording's folder holds ``run.json`` with the readtheroom version, the resolved
:class:`EngineConfig` (runtime-only fields left out), the identity of its inputs (the
recording's size and mtime, the detector's sha256) and ``config_hash`` over all of them.
Resume skips a finished folder only when that hash matches this run's; a mismatch is
refused in one line naming the option that differs, unless ``force`` starts afresh.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import hashlib
import json
import os
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from readtheroom.atomic import write_json
from readtheroom.engine.config import EngineConfig
from readtheroom.errors import ConfigError

RUN_META = "run.json"
LOCK = ".readtheroom.lock"
#: Where the run writes nothing that depends on them: the output folder, the cache (it
#: holds answers, keyed by what was asked), the name, and how much history a live node keeps.
RUNTIME_ONLY = frozenset({"clip_dir", "cache_path", "recording", "history"})
SECRET_WORDS = ("key", "token", "secret", "password")
#: What a recording's folder holds once run (removed by ``force``).
OUTPUTS = ("events.jsonl", "calls.jsonl", "decisions.jsonl", "summary.json", RUN_META)


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _identity(path: Path) -> dict[str, Any]:
    """A recording's identity without reading it whole: size and mtime of every file."""
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    stats = [p.stat() for p in files if p.exists()]
    return {
        "path": str(path.resolve()),
        "size_bytes": sum(s.st_size for s in stats),
        "mtime_ns": max((s.st_mtime_ns for s in stats), default=0),
    }


def fingerprint(config: EngineConfig, recording: Path) -> dict[str, Any]:
    """What decides a recording's outputs, as plain JSON (hashed by :func:`config_hash`)."""
    cfg = {
        f.name: getattr(config, f.name)
        for f in dataclasses.fields(config)
        if f.name not in RUNTIME_ONLY
    }
    # the body rate as it runs, not "the default": a run made before a default changed
    # is then not resumed, nor its kept keypoints replayed (kept_keypoints.POSE_FIELDS).
    # The body on every pose frame stays None, as runs recorded it before the rate was
    # resolved: those (a dataset's stored keypoints, the demo's) resume as they were
    cfg["body_fps"] = config.body_rate_fps or None
    # credentials change no output and must never be written into the run directory
    cfg["vlm_options"] = {
        k: v for k, v in config.vlm_options.items() if not any(w in k for w in SECRET_WORDS)
    }
    model = Path(config.model_path)
    inputs: dict[str, Any] = {"recording": _identity(recording)}
    # a registered detector name (geometric) is not a file: its name is its identity
    inputs["detector_sha256"] = _sha256(model) if model.is_file() else None
    if config.keypoints_path is not None:
        inputs["keypoints"] = _identity(Path(config.keypoints_path))
    if config.decision_model_path is not None and Path(config.decision_model_path).is_file():
        inputs["decision_model_sha256"] = _sha256(Path(config.decision_model_path))
    plain: dict[str, Any] = json.loads(
        json.dumps({"config": cfg, "inputs": inputs}, default=_plain)
    )
    return plain


def _plain(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.asdict(obj)
    return str(obj)


def config_hash(print_: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(print_, sort_keys=True).encode()).hexdigest()


def write_record(folder: Path, print_: dict[str, Any]) -> None:
    from readtheroom import __version__

    record = {
        "version": __version__,
        "config_hash": config_hash(print_),
        **print_,
        "created_unix_s": time.time(),
    }
    write_json(folder / RUN_META, record)


def _difference(old: dict[str, Any], new: dict[str, Any]) -> tuple[str, Any, Any]:
    """The first option (``config.x`` or ``inputs.x``) whose value differs."""
    for part in ("config", "inputs"):
        a, b = old.get(part, {}), new.get(part, {})
        for key in sorted(set(a) | set(b)):
            if a.get(key) != b.get(key):
                return key, a.get(key), b.get(key)
    return "version", old.get("version"), None


def is_done(folder: Path, print_: dict[str, Any], *, force: bool = False) -> bool:
    """True when ``folder`` holds finished outputs made by this very config, none of its
    Stage II calls failed (those are asked again, as ``reason`` does: the cache holds
    only answers, so only the failed calls reach the server); refuses
    (:class:`ConfigError`) finished outputs made otherwise. ``force`` removes them."""
    if not (folder / "summary.json").is_file():
        return False
    if force:
        for name in OUTPUTS:
            (folder / name).unlink(missing_ok=True)
        shutil.rmtree(folder / "clips", ignore_errors=True)
        return False
    try:
        old = json.loads((folder / RUN_META).read_text())
    except (OSError, ValueError):
        old = {}
    if isinstance(old, dict) and old.get("config_hash") == config_hash(print_):
        return _failed_calls(folder) == 0
    if not isinstance(old, dict) or "config_hash" not in old:
        raise ConfigError(
            f"{folder} holds outputs with no record of what made them ({RUN_META}); "
            "use another --out or --force"
        )
    key, was, now = _difference(old, print_)
    raise ConfigError(
        f"{folder} was made with {key}={_short(was)}; this run asks {key}={_short(now)}: "
        "use another --out or --force"
    )


def _failed_calls(folder: Path) -> int:
    try:
        summary = json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError):
        return 1  # unreadable: not finished after all
    failed = summary.get("failed_calls", 0) if isinstance(summary, dict) else 1
    return failed if isinstance(failed, int) else 1


def _short(value: Any) -> str:
    text = value if isinstance(value, str) else json.dumps(value, sort_keys=True)
    return text if len(text) <= 60 else text[:57] + "..."


def _holder(fd: int) -> str:
    """Who holds the lock, from the pid its holder wrote into the file."""
    try:
        text = os.pread(fd, 32, 0).decode(errors="replace").strip()
    except OSError:
        text = ""
    return f"pid {text}" if text.isdigit() else "a run starting up"


@contextlib.contextmanager
def locked(folder: Path) -> Iterator[None]:
    """Hold ``folder`` for this process: an exclusive ``flock`` on its lock file, which
    also holds the pid for the message. A second writer is refused in one line. The
    kernel releases the lock when its process dies however it dies (kill -9), so a lock
    file left behind is simply taken over; no pid is trusted to be alive or dead."""
    folder.mkdir(parents=True, exist_ok=True)
    lock = folder / LOCK
    while True:
        fd = os.open(lock, os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise ConfigError(
                f"{folder} is being written by another run ({holder}, {lock}); "
                "wait for it to finish or use another --out"
            ) from None
        # the holder we waited on may have removed the file as it let go: lock the one
        # on disk, not the removed one, or two runs would each hold "the" lock
        try:
            current = lock.stat().st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            current = False
        if current:
            break
        os.close(fd)
    os.ftruncate(fd, 0)
    os.write(fd, f"{os.getpid()}\n".encode())
    try:
        yield
    finally:
        lock.unlink(missing_ok=True)  # while still held: no one can lock this file after
        os.close(fd)


def is_leftover_temp(path: Path) -> bool:
    """A hidden temp of an interrupted write: ``.NAME.XXXX.tmp`` (atomic writes) or
    ``.NAME.mp4.XXXX.mp4`` (clips being encoded)."""
    name = path.name
    if not name.startswith(".") or name == LOCK:
        return False
    return name.endswith(".tmp") or (".mp4." in name and name.endswith(".mp4"))


def clean_leftovers(folder: Path) -> list[Path]:
    """Remove the temps an interrupted run left in ``folder`` (call it holding the lock:
    no live writer owns them then), and the locks it left in the recordings' folders
    below (a recording killed just after it finished keeps its lock file, and a resumed
    recording is not locked again to remove it); a lock some process still holds stays."""
    removed = [p for p in folder.rglob(".*") if p.is_file() and is_leftover_temp(p)]
    for p in removed:
        p.unlink(missing_ok=True)
    removed += [lock for lock in folder.glob(f"*/{LOCK}") if _remove_if_unheld(lock)]
    return removed


def _remove_if_unheld(lock: Path) -> bool:
    """Remove a lock file no process holds (removed while held by us, as ``locked``
    does: a run that opened it meanwhile finds it gone and locks a new one)."""
    try:
        fd = os.open(lock, os.O_RDWR)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return False
    lock.unlink(missing_ok=True)
    os.close(fd)
    return True
