"""Shared fixtures. Real footage lives outside the repo, in ../shared/realdata."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
REALDATA = REPO.parent / "shared" / "realdata"


@pytest.fixture(scope="session")
def realdata() -> Path:
    if not (REALDATA / "two_girls_turns.mp4").is_file():
        pytest.skip(f"real footage not found at {REALDATA}")
    return REALDATA


@pytest.fixture(scope="session")
def sim_bags(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny simulated deployment with real bags (shared by the end-to-end tests)."""
    from readtheroom.sim import simulate

    out = tmp_path_factory.mktemp("sim_bags")
    simulate(out, days=5, episodes=6, seed=11, jobs=2)
    return out


@pytest.fixture(scope="session")
def sim_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A gaze-shift detector trained (tiny grid) on a keypoints-only simulated café."""
    from readtheroom.sim import simulate
    from readtheroom.stage1 import train_detector

    out = tmp_path_factory.mktemp("sim_model")
    simulate(out / "kp", days=5, episodes=40, seed=5, keypoints_only=True, jobs=2)
    result = train_detector(out / "kp", grid="tiny", folds=3)
    path = out / "model.skops"
    result.detector.save(path)
    return path
