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
