"""Benchmark: Local Grid Bootstrap frames per second, compiled versus cached, kd-tree, brute force.

Generates 30,000 frames (``--frames``) for each of the four processes of the paper
(head 3D p=3, right and left elbow-hand 6D p=1, lower body 9D p=1; section 5.2.1), on one
core: the compiled loop (``backend="numba"``, :mod:`synthesis.lgb_kernels`; its output must
equal the brute-force one bit for bit, printed as ``comp = brute``), and the three numpy
neighbour searches of :func:`synthesis.lgb.lgb_generate` in the same run: ``"cached"``
(the candidate cache of ``lgb_fit`` with its exact triangle-inequality certificate, the
kd-tree where it cannot certify, and the reuse of revisited states), ``"kdtree"``
(scipy's cKDTree, one query per step) and ``"brute"``
(numpy distances to every observed state, the baseline). It also prints the share of
steps that needed a search (the others revisit a state), the share of those searches
that fell back to the kd-tree, whether the cached output is bit-identical to the
brute-force one (it must be), and for how many frames it is bit-identical to the kd-tree
one (up to the first exact tie between two neighbours, which the tree orders by its heap
and the others by row; see the module docstring of :mod:`synthesis.lgb`).

Data: one emotion of the shared Bandai set (``happy``, 4 files at 30 fps) when
``../shared`` exists beside the project, and always a synthetic emotion at the paper's
200 fps (4 sequences of 8 s, closed with 250-frame transitions), whose larger database is
where the kd-tree earns its keep.

Then the method the product runs (:func:`synthesis.resample.resample_trajectories`'s default,
``method="dynamic"``, :mod:`synthesis.lgb_dynamic`) on the same data with the pipeline's
parameters (neighbours 5-100, 0.3 s blocks, the root's rate columns): fit + compiled
generation of the four processes against the target, the numpy reference's generation in
the same run, and whether the two outputs are bit-identical (``comp = numpy``). The
compiled column's fit finds the global radius with :mod:`synthesis.lgb_radius`, the
reference's with the kd-tree; ``comp = numpy`` also requires the two radii to be equal.

Frames per second are CPU time of this process (pinned to one core, one BLAS thread), so
other jobs on a shared machine inflate them less than wall time would. ``lgb_fit`` (with
the cache's batched query) is timed apart. The numba kernels are loaded (or, with an empty
cache, compiled) once before any timing and that time is printed on its own: a worker pays
it once (``python -m synthesis compile-kernels`` fills the cache), and counting it in the
first process's column made a cold cache look like a 15x slower generation.

Run: ``.venv/bin/python bench/bench_lgb.py [--frames 30000]``. Exits 0.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core, before numpy loads its BLAS

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from synthesis.lgb import lgb_fit, lgb_generate  # noqa: E402
from synthesis.transitions import close_trajectories, transition_frames  # noqa: E402

BANDAI = ROOT.parent / "shared" / "mocap" / "bandai-namco-1"
# name, dimensions, Markov order, observed columns (section 5.2.1)
PROCESSES = (
    ("head", 3, 3, ()),
    ("right arm", 6, 1, ()),
    ("left arm", 6, 1, ()),
    ("lower body", 9, 1, (6, 7, 8)),
)


def synthetic_emotion(
    *, fps: float = 200.0, seconds: float = 8.0, n_sequences: int = 4, seed: int = 0
) -> list[tuple[np.ndarray, list[np.ndarray], int, tuple]]:
    """Smooth random trajectories (sums of 0.3-2 Hz sinusoids, cm) closed per process."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * fps)) / fps
    out = []
    for _, dims, order, observed in PROCESSES:
        sequences = []
        for _ in range(n_sequences):
            freq = rng.uniform(0.3, 2.0, size=(3, dims))
            phase = rng.uniform(0, 2 * np.pi, size=(3, dims))
            amp = rng.uniform(2.0, 15.0, size=(3, dims))
            sequences.append((amp * np.sin(2 * np.pi * freq * t[:, None, None] + phase)).sum(1))
        closed = close_trajectories(sequences, transition_frames=transition_frames(fps))
        out.append((closed.frames, list(closed.paths), order, observed))
        WHOLE.setdefault(fps, []).append(_whole(sequences, order))
    return out


# The same data as recordings kept whole (synthesis.lgb_walk), per frame rate: filled by
# synthetic_emotion and bandai_emotion beside their closed trajectories.
WHOLE: dict[float, list] = {}


def _whole(sequences: list[np.ndarray], order: int) -> tuple[np.ndarray, list[np.ndarray], int]:
    ends = np.cumsum([len(x) for x in sequences])
    return (
        np.concatenate(sequences),
        [np.arange(e - len(x), e) for x, e in zip(sequences, ends, strict=True)],
        order,
    )


def warm_up() -> float:
    """Load (or compile) every compiled LGB loop on a tiny model; CPU seconds."""
    from synthesis.lgb_dynamic import lgb_dynamic_fit, lgb_dynamic_generate

    start = time.process_time()
    frames = np.cumsum(np.random.default_rng(0).normal(size=(300, 3)), axis=0)
    lgb_generate(lgb_fit(frames, n_candidates=0), 20, rng=0)
    lgb_dynamic_generate(lgb_dynamic_fit(frames, k_min=5, k_max=20), 20, rng=0, observed_columns=(0,))
    return time.process_time() - start


def bandai_emotion(style: str = "happy") -> list[tuple[np.ndarray, list[np.ndarray], int, tuple]]:
    """One emotion of the Bandai set, through the resampling pipeline's own features."""
    from synthesis.bvh import read_bvh
    from synthesis.resample import PROCESSES as PIPELINE
    from synthesis.resample import close_emotion, emotion_trajectories, whole_recordings

    motions = [read_bvh(path) for path in sorted(BANDAI.glob(f"*_{style}_*.bvh"))]
    inputs = emotion_trajectories(motions)
    closed = close_emotion(inputs)
    whole = whole_recordings(inputs)
    WHOLE[30.0] = [(whole.frames[:, p.columns], list(whole.paths), p.order) for p in PIPELINE]
    return [
        (closed.frames[:, p.columns], list(closed.paths), p.order, tuple(p.observed_columns))
        for p in PIPELINE
    ]


SEARCHES = ("compiled", "cached", "kdtree", "brute")
# how each column runs: (neighbour_search, backend); "compiled" is the numba loop of
# synthesis.lgb_kernels (no cache in the fit: it builds its candidate lists as it goes)
HOW = {
    "compiled": ("cached", "numba"),
    "cached": ("cached", "numpy"),
    "kdtree": ("kdtree", "numpy"),
    "brute": ("brute", "numpy"),
}


def _same(a, b) -> bool:
    return all(
        np.array_equal(getattr(a, f), getattr(b, f)) for f in ("frames", "source", "neighbours", "cell_sizes")
    )


def run(name: str, data: list, n_frames: int) -> None:
    start = time.process_time()
    models = [lgb_fit(frames, paths, order=order) for frames, paths, order, _ in data]
    fit_cached = time.process_time() - start
    start = time.process_time()
    plain = [lgb_fit(frames, paths, order=order, n_candidates=0) for frames, paths, order, _ in data]
    fit_plain = time.process_time() - start
    fits = {"compiled": fit_plain, "cached": fit_cached, "kdtree": fit_plain, "brute": fit_plain}
    print(
        f"\n{name}: {models[0].n_states} observed states per process, {n_frames} frames each"
        f" (lgb_fit of the four: {fit_cached:.2f} s with the caches, {fit_plain:.2f} s without)"
    )
    print(
        f"  {'process':<11} {'dims':>4} {'p':>2} {'compiled fr/s':>14} {'cached fr/s':>12}"
        f" {'kd-tree fr/s':>13} {'brute fr/s':>11} {'vs cached':>10} {'searched':>9}"
        f" {'fallbacks':>10} {'comp fb':>8} {'= brute':>8} {'comp = brute':>13} {'= tree to':>10}"
    )
    totals = dict.fromkeys(SEARCHES, 0.0)
    for (label, dims, order, _), model, bare, (_, _, _, observed) in zip(
        PROCESSES, models, plain, data, strict=True
    ):
        rates, results = {}, {}
        for search in SEARCHES:
            neighbour_search, backend = HOW[search]
            start = time.process_time()
            results[search] = lgb_generate(
                model if search == "cached" else bare,
                n_frames,
                rng=1,
                observed_columns=observed,
                neighbour_search=neighbour_search,
                backend=backend,
            )
            elapsed = time.process_time() - start
            totals[search] += elapsed
            rates[search] = n_frames / elapsed
        cached = results["cached"]
        same = _same(cached, results["brute"])
        compiled_same = _same(results["compiled"], results["brute"])
        differ = (cached.frames != results["kdtree"].frames).any(axis=1)
        agree = int(differ.argmax()) if differ.any() else n_frames  # frames equal to the tree's
        searched = cached.searches / (n_frames - order)
        # "cached" without a cache (order > 1: lgb_fit builds none) asks the tree at every
        # search and counts each as a fallback; the compiled loop builds its own lists
        fallbacks = cached.fallbacks / max(cached.searches, 1)
        comp_fallbacks = results["compiled"].fallbacks / max(results["compiled"].searches, 1)
        print(
            f"  {label:<11} {dims:>4} {order:>2} {rates['compiled']:>14,.0f} "
            f"{rates['cached']:>12,.0f} {rates['kdtree']:>13,.0f} {rates['brute']:>11,.0f} "
            f"{rates['compiled'] / rates['cached']:>9.1f}x"
            f" {searched:>9.1%} {fallbacks:>10.2%} {comp_fallbacks:>8.2%} {'yes' if same else 'NO':>8}"
            f" {'yes' if compiled_same else 'NO':>13} {agree:>10}"
        )
    print(
        f"  all four processes, {n_frames} frames, generation: "
        + ", ".join(f"{search} {totals[search]:.2f} s" for search in SEARCHES)
        + " (CPU time of this process, one thread)"
    )
    print(
        "  fit + generation: "
        + ", ".join(
            f"{search} {fits[search]:.2f} + {totals[search]:.2f} = {fits[search] + totals[search]:.2f} s"
            for search in SEARCHES
        )
        + " (target < 1 s)"
    )


def run_dynamic(data: list, n_frames: int, fps: float) -> None:
    """resample's previous default method, the dynamic LGB, with the pipeline's parameters."""
    from synthesis.lgb_dynamic import lgb_dynamic_fit, lgb_dynamic_generate
    from synthesis.resample import BLOCK_SECONDS, DYNAMIC_NEIGHBOURS, PULL_SECONDS
    from synthesis.resample import PROCESSES as PIPELINE

    block, pull = max(1, round(BLOCK_SECONDS * fps)), float(-np.expm1(-1.0 / (PULL_SECONDS * fps)))
    k_min, k_max = DYNAMIC_NEIGHBOURS
    fit = {"numba": 0.0, "numpy": 0.0}
    generation = dict(fit)
    same = True
    for (frames, paths, order, observed), process in zip(data, PIPELINE, strict=True):
        outputs, radius = {}, {}
        for backend in ("numba", "numpy"):
            start = time.process_time()
            model = lgb_dynamic_fit(
                frames,
                paths,
                order=order,
                k_min=k_min,
                k_max=k_max,
                rate_columns=process.rate_columns,
                backend=backend,
            )
            radius[backend] = model.radius
            fit[backend] += time.process_time() - start
            start = time.process_time()
            outputs[backend] = lgb_dynamic_generate(
                model, n_frames, rng=1, block=block, pull=pull, observed_columns=observed, backend=backend
            )
            generation[backend] += time.process_time() - start
        same &= _same(outputs["numba"], outputs["numpy"]) and radius["numba"] == radius["numpy"]
    print(
        f"  dynamic LGB (resample's previous default; blocks of {block} frames, neighbours {k_min}-{k_max}):"
        f" fit + generation: compiled {fit['numba']:.2f} + {generation['numba']:.2f}"
        f" = {fit['numba'] + generation['numba']:.2f} s (target < 1 s), numpy reference"
        f" {fit['numpy']:.2f} + {generation['numpy']:.2f} = {fit['numpy'] + generation['numpy']:.2f} s;"
        f" comp = numpy {'yes' if same else 'NO'}"
    )


def run_walk(n_frames: int, fps: float) -> None:
    """The product's method: resample's walk (synthesis.lgb_walk) with the pipeline's
    parameters, on the same data with its recordings kept whole."""
    from synthesis.lgb_walk import lgb_walk_fit, lgb_walk_generate
    from synthesis.resample import BLOCK_SECONDS, JOIN_SECONDS, PULL_SECONDS
    from synthesis.resample import PROCESSES as PIPELINE

    block, pull = max(1, round(BLOCK_SECONDS * fps)), float(-np.expm1(-1.0 / (PULL_SECONDS * fps)))
    join = max(1, round(JOIN_SECONDS * fps))
    fit = {"numba": 0.0, "numpy": 0.0}
    generation = dict(fit)
    same = True
    for (frames, paths, order), process in zip(WHOLE[fps], PIPELINE, strict=True):
        outputs = {}
        for backend in ("numba", "numpy"):
            start = time.process_time()
            model = lgb_walk_fit(frames, paths, order=order, rate_columns=process.rate_columns)
            fit[backend] += time.process_time() - start
            start = time.process_time()
            outputs[backend] = lgb_walk_generate(
                model, n_frames, rng=1, block=block, pull=pull, join=join, backend=backend
            )
            generation[backend] += time.process_time() - start
        same &= _same(outputs["numba"], outputs["numpy"])
    print(
        f"  walk (resample's default method; jumps every {block} frames, joins of {join}):"
        f" fit + generation: compiled {fit['numba']:.2f} + {generation['numba']:.2f}"
        f" = {fit['numba'] + generation['numba']:.2f} s (target < 1 s), numpy reference"
        f" {fit['numpy']:.2f} + {generation['numpy']:.2f} = {fit['numpy'] + generation['numpy']:.2f} s;"
        f" comp = numpy {'yes' if same else 'NO'}"
    )


def statistics(n_frames: int, lowpass_hz: float | None) -> None:
    """Fidelity and novelty of the pipeline's output, per Bandai style and process."""
    from synthesis.bvh import read_bvh
    from synthesis.resample import emotion_trajectories, resample_trajectories

    print(
        f"\nLGB statistics, Bandai, {n_frames} frames per style, seed 11, neighbours "
        f"50-100, low-pass {lowpass_hz or 'off'} (KS: two-sample Kolmogorov-Smirnov; "
        "W: Wasserstein / data std; novel: share of frames > tol from every observed "
        "frame; run: longest copied run, frames)"
    )
    print(
        f"  {'style':<7} {'process':<11} {'KS mean':>7} {'KS max':>6} {'W max':>6} "
        f"{'speed KS':>8} {'acc KS':>6} {'novel':>6} {'run':>4}"
    )
    for style in ("angry", "happy", "normal", "sad", "tired"):
        inputs = emotion_trajectories([read_bvh(p) for p in sorted(BANDAI.glob(f"*_{style}_*.bvh"))])
        resampled = resample_trajectories(inputs, n_frames, rng=11, lowpass_hz=lowpass_hz)
        for name, r in resampled.report(inputs).items():
            print(
                f"  {style:<7} {name:<11} {np.mean(r['ks']):>7.2f} {max(r['ks']):>6.2f} "
                f"{max(r['wasserstein']):>6.2f} {r['speed_ks']:>8.2f} "
                f"{r['acceleration_ks']:>6.2f} {r['novel_share']:>6.2f} "
                f"{r['longest_copied_run']:>4}"
            )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=30_000)
    parser.add_argument(
        "--statistics", action="store_true", help="also print the LGB statistics on the Bandai data"
    )
    parser.add_argument(
        "--lowpass",
        type=float,
        default=None,
        metavar="HZ",
        help="with --statistics: low-pass the output at HZ",
    )
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):  # one core, as the target says
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    with threadpool_limits(limits=1):
        seconds = warm_up()
        print(f"numba kernels loaded (compiled if the cache was empty) once: {seconds:.2f} s, not counted")
        if BANDAI.is_dir():
            data = bandai_emotion()
            run("Bandai 'happy' (4 files, 30 fps)", data, args.frames)
            run_dynamic(data, args.frames, 30.0)
            run_walk(args.frames, 30.0)
        else:
            print(f"\n{BANDAI} absent: synthetic data only")
        data = synthetic_emotion()
        run("synthetic emotion (4 x 8 s at 200 fps)", data, args.frames)
        run_dynamic(data, args.frames, 200.0)
        run_walk(args.frames, 200.0)
        if args.statistics and BANDAI.is_dir():
            statistics(args.frames, args.lowpass)
    return 0


if __name__ == "__main__":
    sys.exit(main())
