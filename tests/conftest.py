"""Fixtures shared by every test package.

Real data lives in ``../shared`` beside the project; a user's clone has none, so tests that
need it skip there. In CI (``CI=true``) a missing ``../shared`` is a failure, not a skip.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
IN_CI = os.environ.get("CI", "").lower() in {"1", "true", "yes"}


def _shared_dir(*parts: str) -> Path:
    path = SHARED.joinpath(*parts)
    if not path.exists():
        if IN_CI:
            pytest.fail(f"{path} is missing: CI must run the tests on the shared real data")
        pytest.skip(f"{path} is absent (only present beside the project's own checkout)")
    return path


@pytest.fixture(scope="session")
def bandai_dir() -> Path:
    """The 20 real Bandai-Namco BVH files (30 fps, cm, ZXY, 6 channels per joint)."""
    return _shared_dir("mocap", "bandai-namco-1")


@pytest.fixture(scope="session")
def oracles_dir() -> Path:
    """Reference statistics (R / JASP outputs) for the analysis tests."""
    return _shared_dir("oracles")
