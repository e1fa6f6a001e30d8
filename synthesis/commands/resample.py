"""``python -m synthesis resample IN.bvh [IN2.bvh ...] --frames N --seed S OUT.bvh``.

New motion of one emotion with the Local Grid Bootstrap (:mod:`synthesis.resample`): the
inputs' trajectories are closed by transitions, re-sampled by the four LGB processes into
``N`` new frames, and mapped back to a full body on the first input's skeleton by IK.
Options: ``--report R.json`` (LGB statistics per process: distribution, speed and
acceleration distances to the input, share of new states, longest copied run; IK errors
and timings), ``--trajectories-out T.npz`` (the generated trajectories),
``--neighbours K_MIN K_MAX`` (neighbourhood size, default 10 10 for the walk, which uses
K_MAX, 5 100 for the dynamic LGB, 50 100 for the paper's), ``--method walk|dynamic|paper``
(default walk: :mod:`synthesis.lgb_walk`; dynamic: :mod:`synthesis.lgb_dynamic`; paper:
section 5.2.1 as written), ``--lowpass HZ`` (zero-phase low-pass of the generated
targets, off by default).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

HELP = "generate a new motion of one emotion from BVH inputs with the Local Grid Bootstrap"


def _parse_options_between_paths(parser: argparse.ArgumentParser) -> None:
    """Let OUT.bvh come after the options, as the documented usage has it.

    argparse's ``parse_args`` stops filling a positional list at the first option, so
    ``IN.bvh --frames N --seed S OUT.bvh`` would leave OUT.bvh unrecognised. The
    dispatcher hands this sub-parser the command's arguments through
    ``parse_known_args``; route that call through argparse's intermixed parser.
    """

    def parse_known_args(args=None, namespace=None):
        del parser.parse_known_args  # the intermixed parser calls the class's own method
        try:
            return parser.parse_known_intermixed_args(args, namespace)
        finally:
            parser.parse_known_args = parse_known_args

    parser.parse_known_args = parse_known_args


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "paths",
        nargs="+",
        metavar="IN.bvh [IN2.bvh ...] OUT.bvh",
        help="motion capture files of one emotion, then the motion to write",
    )
    parser.add_argument(
        "--frames", type=int, required=True, metavar="N", help="frames to generate (any positive number)"
    )
    parser.add_argument(
        "--seed", type=int, default=None, metavar="S", help="random seed (same seed, same output)"
    )
    parser.add_argument("--report", metavar="R.json", help="write the statistics report here")
    parser.add_argument(
        "--trajectories-out", metavar="T.npz", help="also write the generated trajectories (npz)"
    )
    parser.add_argument(
        "--neighbours",
        type=int,
        nargs=2,
        metavar=("K_MIN", "K_MAX"),
        default=None,
        help="neighbourhood size bounds (default 10 10 for walk, 5 100 for dynamic, 50 100 for paper)",
    )
    parser.add_argument(
        "--method",
        choices=("walk", "dynamic", "paper"),
        default="walk",
        help=(
            "walk: the recordings walked with Metropolis-Hastings jumps between observed states, the "
            "capture's occupancy and dynamics (default); dynamic: the LGB with velocity states over the "
            "closed trajectories (the previous default); paper: section 5.2.1 as written"
        ),
    )
    parser.add_argument(
        "--lowpass",
        type=float,
        default=None,
        metavar="HZ",
        help="low-pass the generated targets at HZ (off by default; 6 "
        "removes the frame-to-frame jitter of the LGB)",
    )
    _parse_options_between_paths(parser)


def _write_json(data: dict, path: Path) -> None:
    """Write ``data`` atomically (temporary file in the same directory, then rename)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            json.dump(data, handle, indent=2)
            handle.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _ik_summary(errors: dict) -> dict:
    import numpy as np

    return {
        name: {"mean": float(np.mean(e)), "p99": float(np.percentile(e, 99)), "max": float(np.max(e))}
        for name, e in errors.items()
    }


def run(args: argparse.Namespace) -> int:
    from synthesis.bvh import read_bvh, write_bvh
    from synthesis.resample import resample_motions

    if len(args.paths) < 2:
        raise ValueError("give at least one input BVH file and the output BVH file")
    if args.frames is None or args.frames <= 0:
        raise ValueError(f"--frames must be a positive integer, got {args.frames}")
    inputs, output = [Path(p) for p in args.paths[:-1]], Path(args.paths[-1])
    extra = [Path(p) for p in (args.report, args.trajectories_out) if p]
    for path in [output, *extra]:
        if not path.parent.resolve().is_dir():
            raise OSError(f"directory of {str(path)!r} does not exist")
    motions = [read_bvh(path) for path in inputs]
    start = time.perf_counter()
    result = resample_motions(
        motions,
        args.frames,
        rng=args.seed,
        neighbours=tuple(args.neighbours) if args.neighbours else None,
        lowpass_hz=args.lowpass,
        method=args.method,
    )
    seconds = time.perf_counter() - start
    write_bvh(result.motion, output)
    if args.trajectories_out:
        result.resampled.trajectories.save_npz(args.trajectories_out)
    if args.report:
        report = {
            "inputs": [str(p) for p in inputs],
            "output": str(output),
            "frames": args.frames,
            "seed": args.seed,
            "fps": motions[0].fps,
            "unit": "file unit",
            "transition_frames": result.resampled.closed.transition_frames,
            "neighbours": list(result.resampled.neighbours),
            "lowpass_hz": args.lowpass,
            "method": args.method,
            "processes": result.resampled.report(result.inputs),
            "ik": {
                "errors": _ik_summary(result.ik.errors),
                "seconds": result.ik.seconds,
                "frames_per_second": result.ik.frames_per_second,
            },
            "seconds": seconds,
        }
        _write_json(report, Path(args.report))
    print(
        f"{output}: {args.frames} new frames at {motions[0].fps:g} fps from "
        f"{len(inputs)} input(s) in {seconds:.1f} s (IK {result.ik.seconds:.1f} s)"
    )
    return 0
