"""Shared fixtures. Real footage lives outside the repo, in ../shared/realdata."""

from __future__ import annotations

import fcntl
import os
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from readtheroom.records import Clip
    from readtheroom.stage2.testing.loopback import FakeVLMServer

REPO = Path(__file__).resolve().parents[1]
REALDATA = REPO.parent / "shared" / "realdata"


@pytest.fixture(scope="session")
def realdata() -> Path:
    if not (REALDATA / "two_girls_turns.mp4").is_file():
        pytest.skip(f"real footage not found at {REALDATA}")
    return REALDATA


def built_once(factory: pytest.TempPathFactory, name: str, build: Callable[[Path], None]) -> Path:
    """A folder ``build(folder)`` fills once per test run. Under pytest-xdist (``-n 2``)
    every worker would build its own session fixtures; here the first worker to ask
    builds the folder in the run's shared temp directory while the others wait on a
    lock, then all read the same files (as the tests of one process always have)."""
    if os.environ.get("PYTEST_XDIST_WORKER") is None:
        out = factory.mktemp(name)
        build(out)
        return out
    shared = factory.getbasetemp().parent  # this run's folder, above each worker's own
    out = shared / name
    with (shared / f"{name}.lock").open("w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (shared / f"{name}.done").exists():
            shutil.rmtree(out, ignore_errors=True)  # a worker that failed half-way
            out.mkdir()
            build(out)
            (shared / f"{name}.done").touch()
    return out


@pytest.fixture(scope="session")
def sim_bags(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny simulated deployment with real bags (shared by the end-to-end tests)."""
    from readtheroom.sim import simulate

    return built_once(
        tmp_path_factory, "sim_bags", lambda out: simulate(out, days=5, episodes=6, seed=11, jobs=2)
    )


@pytest.fixture(scope="session")
def sim_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A gaze-shift detector trained (tiny grid) on a keypoints-only simulated café."""
    from readtheroom.sim import simulate
    from readtheroom.stage1 import train_detector

    def build(out: Path) -> None:
        simulate(out / "kp", days=5, episodes=40, seed=5, keypoints_only=True, jobs=2)
        train_detector(out / "kp", grid="tiny", folds=3).detector.save(out / "model.skops")

    return built_once(tmp_path_factory, "sim_model", build) / "model.skops"


@pytest.fixture(scope="module")
def ray_instance() -> Iterator[Any]:
    """One local Ray instance of 2 CPUs for a test module (its start-up takes seconds);
    the executors find it connected and leave it so. Not for the session: a worker still
    connected to Ray when a later test forks a process pool (the simulator's) crashed
    the forked children with SIGSEGV. Skipped without the ``ray`` extra."""
    ray = pytest.importorskip("ray", reason="the ray extra: pip install 'readtheroom[ray]'")
    from readtheroom.executors.ray_backend import connect

    made = connect(num_cpus=2)
    yield ray
    if made:
        ray.shutdown()


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Clip:
    """A 2 s clip of one synthetic person facing the camera, boxed: what the tests of
    the VLM backends send (tests/loopback_vlm.py)."""
    from readtheroom.stage2 import cut_clip
    from readtheroom.stage2.testing.tracks import synthetic_event, synthetic_frames, synthetic_track

    event = synthetic_event()
    track = synthetic_track("facing", n_frames=30, t0_s=1.0, frame0=15)
    frames = synthetic_frames(30, t0_s=1.0, size=(120, 160))
    return cut_clip(frames, event, track, tmp_path_factory.mktemp("clip") / "ev1.mp4", fps=15.0)


@pytest.fixture
def server() -> Iterator[FakeVLMServer]:
    """A FAKE loopback VLM server (real HTTP on 127.0.0.1) answering every request, for
    one test; faults are queued on it (``fail_next``, ``fail_from``)."""
    from readtheroom.stage2.testing.loopback import FakeVLMServer

    with FakeVLMServer() as s:
        yield s
