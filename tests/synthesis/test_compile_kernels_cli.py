"""Tests for synthesis/commands/compile_kernels.py and the lazy loading of numba and PyAV."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_compile_kernels_command_readies_both_kernels():
    out = subprocess.run(
        [sys.executable, "-m", "synthesis", "compile-kernels"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    assert "IK kernels ready" in out.stdout and "LGB kernel" in out.stdout


def test_the_cli_and_the_library_do_not_load_numba_or_pyav_until_used():
    script = (
        "import sys\n"
        "import synthesis.__main__, synthesis.ik, synthesis.lgb, synthesis.encode, "
        "synthesis.stimulus, synthesis.resample\n"
        "print(sorted(m for m in ('numba', 'av') if m in sys.modules))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=120, check=False
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


# What a worker runs after ``compile-kernels``: the three LGB methods through resample, with the
# argument types the pipeline passes; then each compiled LGB loop's numba statistics.
_WORKER = """
from synthesis.demo_actor import generate_clip
from synthesis.resample import emotion_trajectories, resample_trajectories
from synthesis.lgb_kernels import lgb_dynamic_compiled, lgb_generate_compiled
from synthesis.lgb_walk_kernel import walk_segment_compiled

inputs = emotion_trajectories([generate_clip(a, "neutral", rng=0) for a in ("wave", "walk")])
for method in ("walk", "dynamic", "paper"):
    resample_trajectories(inputs, 300, rng=0, method=method)
for kernel in (walk_segment_compiled, lgb_dynamic_compiled, lgb_generate_compiled):
    print(kernel.__name__, len(kernel.stats.cache_hits), len(kernel.stats.cache_misses))
"""


def test_a_worker_after_compile_kernels_compiles_no_lgb_kernel(tmp_path):
    # a cache of its own, empty: the command must fill it with what the pipeline calls
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    run = {"cwd": ROOT, "capture_output": True, "text": True, "timeout": 900, "check": False, "env": env}
    out = subprocess.run([sys.executable, "-m", "synthesis", "compile-kernels"], **run)
    assert out.returncode == 0, out.stderr
    out = subprocess.run([sys.executable, "-c", _WORKER], **run)
    assert out.returncode == 0, out.stderr
    stats = {name: (int(hits), int(misses)) for name, hits, misses in map(str.split, out.stdout.splitlines())}
    # loaded from the cache (a hit), never compiled again in the worker (no miss)
    expected = {
        "walk_segment_compiled": (1, 0),
        "lgb_dynamic_compiled": (1, 0),
        "lgb_generate_compiled": (1, 0),
    }
    assert stats == expected
