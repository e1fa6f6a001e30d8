"""Benchmark: does the head sink between the shoulders in re-sampled motion? Lean vs none.

For every emotion of the shared Bandai data (its 4 actions at 30 fps, when ``../shared``
exists) and of the demo actor (4 actions at 200 fps), re-samples ``--frames`` frames
(:func:`synthesis.resample.resample_trajectories`, the Study 2 default), cuts
``--windows`` windows of 8 s at the video rate (30 fps) as
:func:`synthesis.stimulus.resample_candidates` does, and solves their IK twice in the
same run: with the pelvis lean (:func:`synthesis.ik.pelvis_lean.lean_pelvis`, what the
platform uses) and without it (the baseline). Per emotion it prints:

* ``fold``: share of frames whose head stands less than 0.8 of the capture's median
  height above the shoulders (:func:`synthesis.ik.pelvis_lean.head_rise`); the capture's
  own share is 0 on every set;
* ``min``: the lowest head height over the windows, as a share of that median;
* ``head p99``: the head target's 99th-percentile miss, cm (file unit).

Run: ``.venv/bin/python bench/bench_head_fold.py [--frames 6000] [--windows 4]``. Exits 0.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from emotion_sets import emotion_sets  # noqa: E402  (this folder)

from synthesis.chains import chain_roles  # noqa: E402
from synthesis.ik.pelvis_lean import head_rise  # noqa: E402
from synthesis.kinematics import forward_kinematics  # noqa: E402
from synthesis.mapping import detect_chain_map  # noqa: E402
from synthesis.resample import (  # noqa: E402
    emotion_trajectories,
    resample_trajectories,
    solve_ik_like,
    window_trajectories,
)

FOLD = 0.8  # a head below this share of its usual height above the shoulders
SEED = 0


def _figures(motions, windows, roles, usual, lean: bool) -> tuple[float, float, float]:
    rises, misses = [], []
    for window in windows:
        ik = solve_ik_like(
            window, motions[0], detect_chain_map(motions[0].skeleton), performer=motions, within_habit=lean
        )
        rises.append(head_rise(forward_kinematics(ik.motion), roles) / usual)
        misses.append(ik.errors["head"])
    rise, miss = np.concatenate(rises), np.concatenate(misses)
    return float(np.mean(rise < FOLD)), float(rise.min()), float(np.percentile(miss, 99))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=6000)
    parser.add_argument("--windows", type=int, default=4)
    args = parser.parse_args()
    head = f"{'set':<18} {'capture fold':>12}"
    for name in ("lean", "none"):
        head += f" | {name + ': fold':>10} {'min':>5} {'head p99':>8}"
    print(head)
    totals = {True: [], False: []}
    for label, motions in emotion_sets():
        chain_map = detect_chain_map(motions[0].skeleton)
        roles, _ = chain_roles(chain_map)
        capture = np.concatenate([head_rise(forward_kinematics(m), roles) for m in motions])
        usual = float(np.median(capture))
        inputs = emotion_trajectories(motions, chain_maps=[detect_chain_map(m.skeleton) for m in motions])
        fps = inputs[0].fps
        long = resample_trajectories(
            inputs, args.frames, rng=SEED, lowpass_hz=6.0 if fps > 12 else None
        ).trajectories
        length = min(int(round(8.0 * fps)), long.n_frames)
        step = max(1, int(round(fps / 30.0)))
        starts = np.linspace(0, long.n_frames - length, args.windows).astype(int)
        windows = [window_trajectories(long, int(s), length, step=step) for s in starts]
        lean = _figures(motions, windows, roles, usual, True)
        none = _figures(motions, windows, roles, usual, False)
        totals[True].append(lean[0])
        totals[False].append(none[0])
        row = f"{label:<18} {np.mean(capture / usual < FOLD):>12.3f}"
        for fold, lowest, miss in (lean, none):
            row += f" | {fold:>10.3f} {lowest:>5.2f} {miss:>8.2f}"
        print(row, flush=True)
    print(f"mean fold share: lean {np.mean(totals[True]):.3f}, none (baseline) {np.mean(totals[False]):.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
