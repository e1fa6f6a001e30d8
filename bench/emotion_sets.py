"""The benches' inputs of one emotion each: the shared Bandai styles and the demo actor."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from synthesis.bvh import read_bvh
from synthesis.skeleton import Motion

BANDAI = Path(__file__).resolve().parents[2] / "shared" / "mocap" / "bandai-namco-1"
STYLES = ("angry", "happy", "normal", "sad", "tired")


def emotion_sets() -> Iterator[tuple[str, list[Motion]]]:
    """(label, motions) of every Bandai style (4 files at 30 fps, when ``../shared``
    exists) and every demo emotion (its 4 actions at 200 fps)."""
    from synthesis.demo_actor import ACTIONS, EMOTIONS, generate_clip

    if BANDAI.is_dir():
        for style in STYLES:
            yield f"bandai {style}", [read_bvh(p) for p in sorted(BANDAI.glob(f"*_{style}_*.bvh"))]
    else:
        print(f"{BANDAI} absent: demo actor only")
    for emotion in EMOTIONS:
        yield f"demo {emotion}", [generate_clip(a, emotion, rng=0) for a in ACTIONS]
