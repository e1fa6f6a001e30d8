"""Fixtures for the synthesis tests: small hand-written BVH texts and real Bandai motions."""

from __future__ import annotations

from pathlib import Path

import pytest

from synthesis.bvh import read_bvh
from synthesis.skeleton import Motion

# A root with 6 channels (order XYZ), a 3-channel joint in order YXZ, a joint with
# only rotations in order ZYX carrying an End Site, and a channel-less leaf.
SMALL_BVH = """HIERARCHY
ROOT root
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation
\tJOINT upper
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 3 Yrotation Xrotation Zrotation
\t\tJOINT lower
\t\t{
\t\t\tOFFSET 0 5 0
\t\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 0 2 0
\t\t\t}
\t\t}
\t}
\tJOINT fixed
\t{
\t\tOFFSET 1 0 0
\t\tCHANNELS 0
\t}
}
MOTION
Frames: 3
Frame Time: 0.04
1 2 3 0 0 0 0 0 0 0 0 0
1.5 2 3 10 20 30 -40 50 60 70 -80 90
0 0 0 0 0 90 0 0 0 0 0 0
"""


@pytest.fixture
def small_bvh_text() -> str:
    """Small BVH text with mixed channel counts and Euler orders (12 channels, 3 frames)."""
    return SMALL_BVH


@pytest.fixture(scope="session")
def bandai_files(bandai_dir: Path) -> list[Path]:
    """The 20 Bandai BVH files, sorted."""
    files = sorted(bandai_dir.glob("*.bvh"))
    if len(files) != 20:
        pytest.fail(f"expected 20 Bandai BVH files in {bandai_dir}, found {len(files)}")
    return files


@pytest.fixture(scope="session")
def bandai_motions(bandai_files: list[Path]) -> dict[str, Motion]:
    """All 20 Bandai motions, keyed by file name."""
    return {path.name: read_bvh(path) for path in bandai_files}


@pytest.fixture(scope="session")
def bandai_motion(bandai_motions: dict[str, Motion]) -> Motion:
    """One real Bandai motion: a normal walk (195 frames, 30 fps, cm, ZXY)."""
    return bandai_motions["dataset-1_walk_normal_001.bvh"]
