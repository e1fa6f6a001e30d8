"""Growth table: LGB fit and generation, and IK, as the motion database grows to the paper's size.

The paper's capture is about 206 min at 200 fps, about 2.5 million frames (``--full``).
For each fraction of it (``--fractions``, default 1 % and 10 %; add 1.0 for the full
size), the demo actor generates a database of that many frames at 200 fps (its four
actions, neutral emotion, repetitions until the size is reached: one emotion holding the
whole database is the LGB's worst case, since the paper fits one model per emotion; the
repetitions of an action are joined end to end into one sequence, and the four sequences
closed by transitions, section 5.3), then it times, in CPU seconds of one core:

* ``demo``: generating the database;
* ``fit``: :func:`synthesis.lgb.lgb_fit` of the four processes of section 5.2.1 on the
  closed trajectories (kd-tree and global radius, no candidate cache);
* ``gen tree``: ``--generate`` frames of each process with the numpy loop and the kd-tree
  search (log-time queries);
* ``gen numba``: the same with the compiled loop (its candidate lists and fallbacks come
  from a grid of the states, :mod:`synthesis.lgb_grid`; skipped above ``--numba-max``
  frames);
* ``dyn fit``, ``dyn gen``: :mod:`synthesis.lgb_dynamic` (``resample``'s previous
  default), fit of the four processes with resample's neighbourhoods and ``--generate``
  frames of each with the compiled loop (the blocks and pull of the demo's 200 fps, as
  :func:`synthesis.resample.resample_trajectories` sets them);
* ``walk fit``, ``walk gen``: the product's method (:mod:`synthesis.lgb_walk`,
  ``resample``'s default) on the four per-action sequences kept whole (no closed
  trajectories), the same way;
* ``ik``: :func:`synthesis.ik.reconstruct_many` of every clip of the database (compiled)
  over ``--ik-workers`` processes (2), in **wall** seconds (the other phases are CPU
  seconds of this process; ``ik cpu`` adds the CPU seconds of the workers);
  ``--ik-share 0.1`` solves every tenth clip only and scales the time to all frames (IK
  grows linearly, ``b`` = 1.04, clip by clip).

Each size runs in its own process, so ``peak MB`` is that size's peak resident memory
(``ik MB`` the largest of the IK workers'). The
last columns give the growth exponent ``b`` of ``t ~ n^b`` between consecutive sizes
(``n log n`` shows as ``b`` slightly above 1).

Run: ``.venv/bin/python bench/bench_growth.py [--fractions 0.01,0.1,1] [--generate 30000]
[--ik-workers 2]``.
Exits 0.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

FULL = 2_500_000
ACTIONS = ("walk", "wave", "bow", "pick")
PHASES = (
    "demo",
    "fit",
    "gen tree",
    "gen numba",
    "dyn fit",
    "dyn gen",
    "walk fit",
    "walk gen",
    "ik",
    "ik cpu",
)


def _database(n_frames: int):
    from synthesis.demo_actor import generate_clip

    motions, total, repetition = [], 0, 0
    while total < n_frames:
        for action in ACTIONS:
            clip = generate_clip(action, "neutral", repetition=repetition, rng=repetition)
            motions.append(clip)
            total += clip.n_frames
        repetition += 1
    return motions, total


def _cpu_with_children() -> float:
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def one(n_frames: int, n_generate: int, numba_max: int, ik_workers: int, ik_share: float = 1.0) -> dict:
    """Time every phase for a database of about ``n_frames`` frames."""
    from synthesis import ik
    from synthesis.lgb import lgb_fit, lgb_generate
    from synthesis.lgb_dynamic import lgb_dynamic_fit, lgb_dynamic_generate
    from synthesis.lgb_walk import lgb_walk_fit, lgb_walk_generate
    from synthesis.resample import (
        BLOCK_SECONDS,
        DYNAMIC_NEIGHBOURS,
        JOIN_SECONDS,
        PROCESSES,
        PULL_SECONDS,
        emotion_trajectories,
        trajectory_features,
    )
    from synthesis.transitions import close_trajectories, transition_frames

    ik.reconstruct(_database(1)[0][0])  # load the compiled kernels before timing
    times = {}
    start = time.process_time()
    motions, total = _database(n_frames)
    times["demo"] = time.process_time() - start
    # one long sequence per action (its repetitions end to end): closing every pair of
    # clips would add a transition per ordered pair, quadratic in the number of clips
    features = [trajectory_features(t) for t in emotion_trajectories(motions)]
    per_action = [np.concatenate(features[a :: len(ACTIONS)]) for a in range(len(ACTIONS))]
    closed = close_trajectories(per_action, transition_frames=transition_frames(200.0))
    start = time.process_time()
    models = [
        lgb_fit(closed.frames[:, p.columns], closed.paths, order=p.order, n_candidates=0) for p in PROCESSES
    ]
    times["fit"] = time.process_time() - start
    n_states = models[0].n_states
    for label, search, backend in (("gen tree", "kdtree", "numpy"), ("gen numba", "cached", "numba")):
        if backend == "numba" and total > numba_max:
            times[label] = None
            continue
        start = time.process_time()
        for process, model in zip(PROCESSES, models, strict=True):
            lgb_generate(
                model,
                n_generate,
                rng=1,
                observed_columns=process.observed_columns,
                neighbour_search=search,
                backend=backend,
            )
        times[label] = time.process_time() - start
    del models
    start = time.process_time()
    dynamic = [
        lgb_dynamic_fit(
            closed.frames[:, p.columns],
            closed.paths,
            order=p.order,
            k_min=DYNAMIC_NEIGHBOURS[0],
            k_max=DYNAMIC_NEIGHBOURS[1],
            rate_columns=p.rate_columns,
        )
        for p in PROCESSES
    ]
    times["dyn fit"] = time.process_time() - start
    block, pull = max(1, round(BLOCK_SECONDS * 200.0)), -math.expm1(-1.0 / (PULL_SECONDS * 200.0))
    start = time.process_time()
    for process, model in zip(PROCESSES, dynamic, strict=True):
        lgb_dynamic_generate(
            model, n_generate, rng=1, block=block, pull=pull, observed_columns=process.observed_columns
        )
    times["dyn gen"] = time.process_time() - start
    del dynamic
    frames = np.concatenate(per_action)
    ends = np.cumsum([len(f) for f in per_action])
    paths = [np.arange(e - len(f), e) for f, e in zip(per_action, ends, strict=True)]
    start = time.process_time()
    walks = [
        lgb_walk_fit(frames[:, p.columns], paths, order=p.order, rate_columns=p.rate_columns)
        for p in PROCESSES
    ]
    times["walk fit"] = time.process_time() - start
    join = max(1, round(JOIN_SECONDS * 200.0))
    start = time.process_time()
    for model in walks:
        lgb_walk_generate(model, n_generate, rng=1, block=block, pull=pull, join=join)
    times["walk gen"] = time.process_time() - start
    del walks, frames
    step = max(1, round(1 / ik_share))
    solved = motions[::step]
    scale = total / sum(m.n_frames for m in solved)
    start, cpu = time.perf_counter(), _cpu_with_children()
    for _ in ik.reconstruct_many(solved, workers=ik_workers):
        pass  # the reconstructions are dropped as they come: the database is not held twice
    times["ik"] = (time.perf_counter() - start) * scale
    times["ik cpu"] = (_cpu_with_children() - cpu) * scale  # the workers', once they have exited
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # kB -> MB (Linux)
    ik_peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return {"n_frames": total, "states": n_states, "times": times, "peak_mb": peak, "ik_mb": ik_peak}


def _fmt(value: float | None) -> str:
    return "-" if value is None else f"{value:,.2f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--fractions", default="0.01,0.1", help="fractions of the full size, comma-separated (0.01,0.1)"
    )
    parser.add_argument("--full", type=int, default=FULL, help="full size in frames (2.5 M)")
    parser.add_argument("--generate", type=int, default=30_000, help="LGB frames per process")
    parser.add_argument(
        "--numba-max", type=int, default=3_000_000, help="largest database the compiled LGB runs on (3 M)"
    )
    parser.add_argument("--ik-workers", type=int, default=2, help="processes of the IK (2)")
    parser.add_argument(
        "--ik-share", type=float, default=1.0, help="share of the clips the IK solves, time scaled (1)"
    )
    parser.add_argument("--one", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.one is not None:
        print(json.dumps(one(args.one, args.generate, args.numba_max, args.ik_workers, args.ik_share)))
        return 0
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    rows = []
    print(
        f"{'fraction':>8} {'frames':>10} {'states':>10} "
        + " ".join(f"{p + ' s':>12}" for p in PHASES)
        + f" {'peak MB':>8} {'ik MB':>7}  growth b per phase",
        flush=True,
    )
    for fraction in (float(f) for f in args.fractions.split(",")):
        n = max(1, int(round(fraction * args.full)))
        out = subprocess.run(
            [
                sys.executable,
                __file__,
                "--one",
                str(n),
                "--generate",
                str(args.generate),
                "--numba-max",
                str(args.numba_max),
                "--ik-workers",
                str(args.ik_workers),
                "--ik-share",
                str(args.ik_share),
            ],
            capture_output=True,
            text=True,
            env=env,
            check=False,
        )
        if out.returncode != 0:
            print(f"{fraction:>8.1%} failed: {out.stderr.strip().splitlines()[-1:]}")
            continue
        row = json.loads(out.stdout.strip().splitlines()[-1])
        growth = ""
        if rows:
            prev = rows[-1]
            ratio = row["n_frames"] / prev["n_frames"]
            growth = "  ".join(
                f"{p} {math.log(row['times'][p] / prev['times'][p]) / math.log(ratio):.2f}"
                for p in PHASES
                if row["times"][p] and prev["times"][p]
            )
        rows.append(row)
        print(
            f"{fraction:>8.1%} {row['n_frames']:>10,} {row['states']:>10,} "
            + " ".join(f"{_fmt(row['times'][p]):>12}" for p in PHASES)
            + f" {row['peak_mb']:>8,.0f} {row['ik_mb']:>7,.0f}  {growth}",
            flush=True,
        )
    print(
        f"(LGB generation: {args.generate:,} frames for each of the 4 processes; CPU seconds, "
        f"one core; IK: every frame of the database, wall seconds over {args.ik_workers} processes"
        + (f" (scaled from {args.ik_share:.0%} of the clips)" if args.ik_share < 1 else "")
        + "; "
        f"load average at the end {os.getloadavg()[0]:.1f})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
