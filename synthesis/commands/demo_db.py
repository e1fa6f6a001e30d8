"""``python -m synthesis demo-db OUTDIR``: write the demo actor's motion database."""

from __future__ import annotations

import argparse
import time

from synthesis.demo.cast import ACTOR, ACTORS

HELP = "write the procedural demo actor's BVH database and metadata.csv into OUTDIR"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("outdir", metavar="OUTDIR", help="directory to write (created)")
    parser.add_argument(
        "--repetitions",
        type=int,
        default=3,
        metavar="N",
        help="performances per action and emotion (default: 3)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        metavar="S",
        help="seed; the same seed writes byte-identical files (default: 0)",
    )
    parser.add_argument(
        "--fps", type=float, default=200.0, metavar="F", help="frames per second (default: 200)"
    )
    parser.add_argument(
        "--actors",
        nargs="+",
        default=[ACTOR],
        choices=list(ACTORS),
        help=f"which demo actors perform (default: {ACTOR})",
    )


def run(args: argparse.Namespace) -> int:
    from synthesis.demo_actor import write_demo_database  # heavy (SciPy): only when writing

    start = time.perf_counter()
    metadata = write_demo_database(
        args.outdir, repetitions=args.repetitions, seed=args.seed, fps=args.fps, actors=tuple(args.actors)
    )
    n_files = sum(1 for _ in metadata.open(encoding="utf-8")) - 1
    print(f"wrote {n_files} BVH files and {metadata} in {time.perf_counter() - start:.1f} s")
    return 0
