"""Benchmark: the whole report for 200 participants x 50 responses (the paper's first study).

Run: ``.venv/bin/python bench/bench_report.py [--repeat N]``. Simulates a crowd with
``analysis.simulate`` (2 groups x 100 participants, 5 emotions x 5 clips x 2 repetitions =
50 responses each), then times, in the same run:

- baseline: ``load_responses`` + one ``mixed_anova`` on the participant means (the floor any
  report must pay);
- ``run_analysis`` (every statistic of the report);
- ``write_report(figures=False)`` and ``write_report(figures=True)``;
- the whole report end to end, figures excluded and included (target: under 10 s each).

Prints one line per step (best of N runs) and exits 0.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from analysis.anova import mixed_anova  # noqa: E402
from analysis.io import load_responses  # noqa: E402
from analysis.measures import participant_measures  # noqa: E402
from analysis.pipeline import run_analysis  # noqa: E402
from analysis.report import write_report  # noqa: E402
from analysis.simulate import simulate_responses  # noqa: E402

LABELS = ("anger", "joy", "neutral", "relief", "sadness")
GROUPS = ("original", "synthesized")
TARGET_S = 10.0


def _best(fn, repeat: int) -> tuple[float, object]:
    best, value = np.inf, None
    for _ in range(repeat):
        start = time.perf_counter()
        value = fn()
        best = min(best, time.perf_counter() - start)
    return best, value


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per step (best is kept)")
    args = parser.parse_args()

    sim = simulate_responses(n_per_group=100, groups=GROUPS, labels=LABELS,
                             clips_per_emotion=5, repetitions=2,
                             rng=np.random.default_rng(2018))
    frame = sim.responses
    n_participants = frame["participant"].nunique()
    per_participant = len(frame) / n_participants
    print(f"data: {n_participants} participants x {per_participant:.0f} responses "
          f"= {len(frame)} rows, {len(LABELS)} emotions, {len(GROUPS)} groups")

    with tempfile.TemporaryDirectory() as tmp:
        csv = Path(tmp) / "responses.csv"
        frame.to_csv(csv, index=False)

        def baseline():
            data = load_responses(csv)
            m = participant_measures(data, labels=list(LABELS))
            return mixed_anova(m, dv="accuracy", within="intended_emotion", between="group",
                               subject="participant")

        t_base, _ = _best(baseline, args.repeat)
        t_stats, result = _best(lambda: run_analysis(csv, labels=list(LABELS)), args.repeat)
        t_tables, _ = _best(lambda: write_report(result, Path(tmp) / "a", figures=False),
                            args.repeat)
        t_figs, paths = _best(lambda: write_report(result, Path(tmp) / "b", figures=True),
                              args.repeat)
        size_kb = paths["report"].stat().st_size / 1024

    total_without = t_stats + t_tables
    total_with = t_stats + t_figs
    print(f"baseline (load + 1 mixed ANOVA):         {t_base:7.3f} s")
    print(f"run_analysis (all statistics):           {t_stats:7.3f} s "
          f"({t_stats / t_base:.1f}x baseline)")
    print(f"write_report, figures excluded:          {t_tables:7.3f} s")
    print(f"write_report, figures included:          {t_figs:7.3f} s "
          f"(report.html {size_kb:.0f} KiB, {len(paths)} files)")
    print(f"whole report, figures excluded:          {total_without:7.3f} s "
          f"(target < {TARGET_S:g} s: {'ok' if total_without < TARGET_S else 'MISSED'})")
    print(f"whole report, figures included:          {total_with:7.3f} s "
          f"(target < {TARGET_S:g} s: {'ok' if total_with < TARGET_S else 'MISSED'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
