"""Benchmark: does the LGB output move like its capture? Input vs dynamic LGB vs the paper's.

For every emotion of the shared Bandai data (4 files at 30 fps each, when ``../shared``
exists) and of the demo actor (its 4 actions at 200 fps, :mod:`synthesis.demo_actor`),
generates ``--frames`` frames (default 30,000, the paper's length) with
:func:`synthesis.resample.resample_trajectories` three times in the same run -- ``method=
"walk"`` (:mod:`synthesis.lgb_walk`, the default), ``"dynamic"`` (:mod:`synthesis.lgb_dynamic`,
the previous default) and ``"paper"`` (section 5.2.1 as written, the baseline) -- and
prints per process (:mod:`synthesis.dynamics`):

* ``speed`` and ``acc``: median effector speed and acceleration relative to the pelvis,
  as a multiple of the input's (targets 0.6-1.5x and 0.5-2x);
* ``rev``: share of frames where the pelvis's vertical velocity reverses, input -> output
  (target at most 2x the input's + 0.05);
* ``still``: share of still frames, input -> output (target no more than the input);
* ``KS``: mean and max per-dimension Kolmogorov-Smirnov statistic of the positions
  against the input, ``novel``: share of frames off every observed frame, ``run``: longest
  copied stretch in seconds (:mod:`synthesis.novelty`);
* ``ok``: every dynamics target met.

Then, after IK (:func:`synthesis.resample.solve_ik_like`) of each whole output (or of its
first ``--ik-seconds``: a 60 s window met the targets on 21 of the walk's 40 pairs against
26 for the whole 30,000 frames, its own medians moving with the actions it holds), the
same figures on the trajectories of the IK's motion, and the
IK's frames per second and mean iterations against :func:`synthesis.ik.reconstruct` of
the first input in the same run (wall time: other jobs on the machine inflate both).

Run: ``.venv/bin/python bench/bench_lgb_dynamics.py [--frames 30000] [--ik-seconds S]
[--methods walk,dynamic,paper] [--seed 11]``.
Exits 0.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from emotion_sets import emotion_sets  # noqa: E402  (this folder)

from synthesis.dynamics import body_scale, dynamics_figures, meets_targets  # noqa: E402
from synthesis.mapping import detect_chain_map  # noqa: E402
from synthesis.resample import (  # noqa: E402
    PROCESSES,
    emotion_trajectories,
    resample_trajectories,
    solve_ik_like,
    window_trajectories,
)
from synthesis.trajectories import extract_trajectories  # noqa: E402

SEED = 11


def _row(label: str, inputs, output, scale, report=None) -> tuple[str, int]:
    fi, fo = dynamics_figures(inputs, scale=scale), dynamics_figures(output, scale=scale)
    lines, met = [], 0
    for p in PROCESSES:
        a, b = fi[p.name], fo[p.name]
        ok = not meets_targets(a, b)
        met += ok
        text = (
            f"    {label:<8} {p.name:<10} {b.speed / a.speed:>6.2f} {b.acceleration / a.acceleration:>7.2f}"
            f" {a.reversals:>6.3f}->{b.reversals:<6.3f} {a.still:>5.3f}->{b.still:<5.3f}"
        )
        if report is not None:
            r = report[p.name]
            text += (
                f" {np.mean(r['ks']):>5.2f}/{max(r['ks']):<4.2f} {r['novel_share']:>5.2f}"
                f" {r['longest_copied_seconds']:>5.2f}"
            )
        else:
            text += f" {'':>10} {'':>5} {'':>5}"
        lines.append(text + f" {'yes' if ok else 'no':>4}")
    return "\n".join(lines), met


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=30_000)
    # default the whole output: a window's medians say which actions it happens to hold
    parser.add_argument("--ik-seconds", type=float, default=None)
    parser.add_argument("--methods", default="walk,dynamic,paper")
    parser.add_argument("--seed", type=int, default=SEED)
    args = parser.parse_args()
    methods = args.methods.split(",")
    from synthesis.ik import reconstruct

    print(
        f"LGB dynamics: {args.frames} frames per emotion, seed {args.seed}; ratios to the input's"
        " medians; rev/still shares input -> output; KS mean/max, novel share, longest"
        " copied run (s) against the input"
    )
    header = (
        f"    {'method':<8} {'process':<10} {'speed':>6} {'acc':>7} {'rev':>13} {'still':>12}"
        f" {'KS':>10} {'novel':>5} {'run':>5} {'ok':>4}"
    )
    totals = {m: 0 for m in methods} | {f"{m} IK": 0 for m in methods}
    count = 0
    for label, motions in emotion_sets():
        inputs = emotion_trajectories(motions)
        fps = inputs[0].fps
        scale = body_scale(inputs)
        chain_map = detect_chain_map(motions[0].skeleton)
        reconstruct(motions[0])  # compiles / warms the IK kernels before timing
        start = time.perf_counter()
        _, rec = reconstruct(motions[0])
        rec_fps = motions[0].n_frames / (time.perf_counter() - start)
        print(f"\n{label} ({len(motions)} inputs, {fps:.0f} fps, body scale {scale:.1f})")
        print(header)
        count += len(PROCESSES)
        for method in methods:
            start = time.perf_counter()
            resampled = resample_trajectories(inputs, args.frames, rng=args.seed, method=method)
            seconds = time.perf_counter() - start
            text, met = _row(method, inputs, resampled.trajectories, scale, resampled.report(inputs))
            totals[method] += met
            print(text)
            length = (
                args.frames
                if args.ik_seconds is None
                else min(int(round(args.ik_seconds * fps)), args.frames)
            )
            window = window_trajectories(resampled.trajectories, 0, length)
            ik = solve_ik_like(window, motions[0], chain_map, performer=motions)
            after = extract_trajectories(ik.motion, chain_map, heading_invariant=True)
            text, met = _row(f"{method[:3]} IK", inputs, after, scale)
            totals[f"{method} IK"] += met
            print(text)
            print(
                f"    {method}: generation {seconds:.1f} s; IK of {length} frames at"
                f" {ik.frames_per_second:,.0f} frames/s against reconstruct's {rec_fps:,.0f}"
                f" ({rec_fps / ik.frames_per_second:.2f}x slower), iterations"
                f" {ik.iterations.mean():.0f} against {rec['iterations_mean']:.0f}"
            )
    print(
        "\nprocesses meeting every dynamics target: "
        + ", ".join(f"{k} {v}/{count}" for k, v in totals.items())
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
