"""``python -m synthesis compile-kernels``: compile the numba kernels once, before any task."""

from __future__ import annotations

import argparse
import time

HELP = "compile (or load from numba's on-disk cache) the IK and LGB kernels, then exit"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    del parser  # no options


def run(args: argparse.Namespace) -> int:
    del args
    # heavy: numpy, scipy and numba load here, not when the CLI starts
    import numpy as np

    from synthesis.demo_actor import generate_clip
    from synthesis.ik import reconstruct
    from synthesis.lgb import lgb_fit, lgb_generate
    from synthesis.lgb_dynamic import lgb_dynamic_fit, lgb_dynamic_generate
    from synthesis.lgb_walk import lgb_walk_fit, lgb_walk_generate
    from synthesis.skeleton import Motion

    start = time.perf_counter()
    clip = generate_clip("wave", "neutral", rng=0)
    reconstruct(Motion(skeleton=clip.skeleton, frame_time=clip.frame_time, values=clip.values[:40]))
    ik_seconds = time.perf_counter() - start
    start = time.perf_counter()
    for order, dims in ((1, 6), (3, 3)):
        model = lgb_fit(np.random.default_rng(0).normal(size=(300, dims)), order=order, n_candidates=0)
        lgb_generate(model, 50, rng=0, observed_columns=(0,) if order == 1 else ())
        # the walk (resample's default) and the dynamic LGB: with the argument types
        # resample passes
        frames = np.cumsum(np.random.default_rng(1).normal(size=(300, dims)), axis=0)
        columns = (0,) if order == 1 else ()
        dynamic = lgb_dynamic_fit(frames, order=order, k_min=5, k_max=20, rate_columns=columns)
        lgb_dynamic_generate(dynamic, 50, rng=0, block=9, pull=0.05, observed_columns=columns)
        walk = lgb_walk_fit(frames, [np.arange(150), np.arange(150, 300)], order=order, rate_columns=columns)
        lgb_walk_generate(walk, 50, rng=0, block=9, pull=0.05, join=24)
    lgb_seconds = time.perf_counter() - start
    print(
        f"IK kernels ready in {ik_seconds:.1f} s, LGB kernel in {lgb_seconds:.1f} s "
        "(a few tenths of a second when numba's cache already holds them)"
    )
    return 0
