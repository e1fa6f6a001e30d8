"""Benchmark: whole-body IK frames per second, compiled and numpy batched LM, per-frame scipy.

The batched LM runs twice on the same motions in the same run: the numpy reference
(``backend="numpy"``) and the numba kernels (``backend="numba"``, the default).

Reconstructs motions from their own trajectories (:func:`synthesis.ik.reconstruct`) on one
core and prints frames per second, the target errors (head, hands, elbows, feet; file
unit) and the smoothness: per joint group (torso, arms, legs, each with the joints below
it), the worst ratio of the reconstruction's 99th-percentile frame-to-frame acceleration
to the recording's, ``p99(rebuilt) / (p99(original) + floor)``. The goal is a ratio of at
most 2 on every joint of every file (``floor`` = 0.025 cm/frame^2 at 30 fps, i.e.
22.5 cm/s^2, scaled to the frame rate, so the goal reads "within twice the recording's
plus 0.05 cm/frame^2" on the Bandai files); the count of files meeting it is printed.
In the same run, a straightforward baseline solves the same frames one by one with
``scipy.optimize.least_squares`` (trust-region reflective, box bounds = the joint limits,
finite-difference Jacobian, warm-started from the previous frame) on the same chain
model, targets and order (torso, then arms, then legs); its frames per second and errors
and smoothness are printed beside ours, on the same frames.

Data: the shared Bandai set (20 files, 30 fps, cm) when ``../shared`` exists beside the
project; always the demo actor at 200 fps (``synthesis.demo_actor``), or a procedural
stand-in if that module is absent.

Last, IK inside re-sampling: per Bandai file (``--resample-files``, 4), the per-frame CPU time
of the same solve (:func:`synthesis.resample.solve_ik_like`) on the capture's own
trajectories (what ``reconstruct`` solves) and on trajectories the LGB re-sampled from that
file (what ``resample`` solves), with the LM iterations per frame and the number of batched
solves of each (the repair pass adds one per frame of its longest run; times: the least of
3 runs), once without the LM's stall test (the solver before it) and once with it, in the
same run. Target: re-sampled within 1.5x of the capture.

``--whole-against TREE`` prints only the whole ``reconstruct`` rates of this checkout and of
the library in ``TREE`` (e.g. main's, ``git archive main synthesis | tar -x -C /tmp/main``),
passes alternated in separate processes, the best of 3 each.

Run: ``.venv/bin/python bench/bench_ik.py [--baseline-frames 40] [--resample-only]
[--whole-against TREE]``. Exits 0.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core, before numpy loads its BLAS

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
# ``--tree PATH``: import the library from another checkout (the baseline of
# ``--whole-against``), read before the imports below
CODE = Path(sys.argv[sys.argv.index("--tree") + 1]) if "--tree" in sys.argv[:-1] else ROOT
sys.path.insert(0, str(CODE))

from synthesis import ik  # noqa: E402
from synthesis.bvh import read_bvh  # noqa: E402
from synthesis.chains import body_model, standing_frame  # noqa: E402
from synthesis.ik import chain_solver, solver, sweep  # noqa: E402
from synthesis.kinematics import (  # noqa: E402
    forward_kinematics,
    local_transforms,
    motion_from_local_rotations,
)
from synthesis.mapping import detect_chain_map  # noqa: E402
from synthesis.skeleton import Motion  # noqa: E402
from synthesis.trajectories import extract_trajectories  # noqa: E402

BANDAI = ROOT.parent / "shared" / "mocap" / "bandai-namco-1"
NAMES = ("head", "hand_l", "hand_r", "elbow_l", "elbow_r", "foot_l", "foot_r")
# cm/s^2 added to the recording's acceleration (0.025 cm/frame^2 at 30 fps): a still
# joint's accelerations are noise, which a ratio alone would blow up
ACCELERATION_FLOOR = 22.5
REPEATS = 3  # timings of the resample line: the least of this many runs


def _demo_motions() -> list[tuple[str, Motion]]:
    try:
        from synthesis.demo_actor import generate_clip
    except ImportError:  # the demo actor is not installed: a procedural stand-in
        return [("synthetic", _synthetic_motion())]
    return [
        (f"demo {a} {e}", generate_clip(a, e, rng=0))
        for a, e in (
            ("walk", "happiness"),
            ("walk", "sadness"),
            ("wave", "sadness"),
            ("wave", "stress"),
            ("bow", "stress"),
            ("bow", "neutral"),
            ("pick", "neutral"),
            ("pick", "relaxedness"),
        )
    ]


def _synthetic_motion() -> Motion:
    """A 10 s, 200 fps swaying and reaching motion on the demo skeleton."""
    from synthesis.demo.skeleton import demo_skeleton

    skeleton = demo_skeleton()
    chain_map = detect_chain_map(skeleton)
    model = body_model(skeleton, chain_map)
    t = np.arange(2000) / 200.0
    rng = np.random.default_rng(0)
    local = np.broadcast_to(model.neutral, (len(t),) + model.neutral.shape).copy()
    from synthesis.rotations import deviation_from_angles

    for chain in model.chains.values():
        for spec in chain:
            centre = (spec.lower + spec.upper) / 2
            half = (spec.upper - spec.lower) / 4
            phase = rng.uniform(0, 2 * np.pi, len(spec.dofs))
            angles = centre + half * np.sin(2 * np.pi * 0.4 * t[:, None] + phase)
            j = spec.joint
            local[:, j] = (
                model.neutral[j] @ model.axes[j] @ deviation_from_angles(angles, spec.dofs) @ model.axes[j].T
            )
    root = np.column_stack([np.zeros_like(t), 97.0 + 2 * np.sin(t), 20 * t])
    return motion_from_local_rotations(skeleton, local, root, 1 / 200.0)


def _summary(reports: list[dict]) -> str:
    worst = {
        name: (
            max(r["targets"][name]["mean"] for r in reports),
            max(r["targets"][name]["p99"] for r in reports),
            max(r["targets"][name]["max"] for r in reports),
        )
        for name in NAMES
    }
    return "  ".join(f"{n} {m:.4f}/{p:.3f}/{x:.2f}" for n, (m, p, x) in worst.items())


def _joint_groups(motion: Motion) -> dict[str, np.ndarray]:
    """Joint indices of each group: the chain's joints and every joint below them."""
    skeleton = motion.skeleton
    chain_map = detect_chain_map(skeleton)
    model = _model(motion, chain_map)
    group = np.full(skeleton.n_joints, "", dtype=object)
    for chain, specs in model.chains.items():
        for spec in specs:
            group[spec.joint] = chain.split("_")[0] + ("s" if chain != "torso" else "")
    for j in range(skeleton.n_joints):  # parents precede children
        if not group[j] and skeleton.parents[j] >= 0:
            group[j] = group[skeleton.parents[j]]
    return {g: np.flatnonzero(group == g) for g in ("torso", "arms", "legs")}


def _p99_acceleration(motion: Motion) -> np.ndarray:
    """99th percentile over frames of each joint's |second difference|, shape (J,)."""
    positions = forward_kinematics(motion)
    return np.percentile(np.linalg.norm(np.diff(positions, 2, axis=0), axis=-1), 99, axis=0)


def smoothness(original: Motion, rebuilt: Motion) -> dict[str, float]:
    """Worst ratio per joint group of p99 accelerations, rebuilt / (original + floor)."""
    floor = ACCELERATION_FLOOR * original.frame_time**2
    ratio = _p99_acceleration(rebuilt) / (_p99_acceleration(original) + floor)
    return {g: float(ratio[joints].max()) for g, joints in _joint_groups(original).items()}


def _smooth_summary(ratios: list[dict[str, float]]) -> str:
    worst = {g: max(r[g] for r in ratios) for g in ratios[0]}
    passed = sum(max(r.values()) <= 2.0 for r in ratios)
    return (
        "  ".join(f"{g} {v:.2f}" for g, v in worst.items())
        + f"  (files with every joint <= 2: {passed}/{len(ratios)})"
    )


def bench_ours(label: str, motions: list[tuple[str, Motion]]) -> None:
    """Both backends of the batched LM on the same motions, numpy (the reference) first."""
    for backend in ("numpy", "numba"):
        frames = seconds = cpu = 0.0
        reports, ratios = [], []
        for _, motion in motions:
            start = time.process_time()
            rebuilt, report = ik.reconstruct(motion, backend=backend)
            cpu += time.process_time() - start
            frames += motion.n_frames
            seconds += report["seconds"]
            reports.append(report)
            ratios.append(smoothness(motion, rebuilt))
        print(
            f"{label}, {backend}: {len(motions)} motions, {int(frames)} frames, "
            f"{frames / seconds:,.0f} frames/s (batched LM, IK solve wall time; "
            f"{frames / cpu:,.0f} frames/CPU-s for the whole reconstruct with its report)"
        )
        print(f"    worst-file mean/p99/max error per target: {_summary(reports)}")
        print(f"    worst-file p99 acceleration ratio per joint group: {_smooth_summary(ratios)}")


def _model(motion: Motion, chain_map):
    try:
        return body_model(motion.skeleton, chain_map)
    except ValueError:
        rotations = local_transforms(motion)[0]
        return body_model(
            motion.skeleton,
            chain_map,
            reference=rotations[standing_frame(motion.skeleton, chain_map, rotations)],
        )


def _baseline(motion: Motion, n_frames: int) -> tuple[float, dict[str, np.ndarray], Motion]:
    """Per-frame scipy least_squares on the first ``n_frames`` frames: (fps, errors,
    the solved motion)."""
    from synthesis.ik import chain_fk

    chain_map = detect_chain_map(motion.skeleton)
    model = _model(motion, chain_map)
    traj = extract_trajectories(motion, chain_map)
    to_pelvis = np.swapaxes(traj.root_rotations, -1, -2) @ traj.frame_rotations
    targets = {n: np.einsum("fij,fj->fi", to_pelvis, traj.targets[n])[:n_frames] for n in ik.TARGET_ROLES}
    solvers = solver.chain_solvers(model)
    below = sweep._descendants(model)
    local = np.broadcast_to(model.neutral, (n_frames,) + model.neutral.shape).copy()
    errors = {n: np.zeros(n_frames) for n in NAMES}
    warm = [c.standing.copy() for c in solvers]
    start = time.perf_counter()
    for f in range(n_frames):
        block = local[f : f + 1]
        for c, chain in enumerate(solvers):
            glob_r, glob_p = sweep._pelvis_frame_fk(model, block, below)
            for g, names in enumerate(chain.targets):
                group = np.array([g])
                base_r, base_p = glob_r[:, chain.bases[g]], glob_p[:, chain.bases[g]]
                goal = np.stack([targets[chain_solver._SPHERES.get(t, t)][f : f + 1] for t in names], 1)
                fixed = block[:, chain.paths[g]]

                def residual(
                    theta, chain=chain, group=group, base_r=base_r, base_p=base_p, goal=goal, fixed=fixed
                ):
                    pos, _, _ = chain_fk._chain_fk(
                        chain, theta[None], group, base_r, base_p, fixed, jacobian=False
                    )
                    return solver._residual(chain, pos, goal, chain.radius[group])[0][0]

                x0 = np.clip(warm[c][g], chain.lower[g] + 1e-9, chain.upper[g] - 1e-9)
                fit = least_squares(
                    residual,
                    x0,
                    bounds=(chain.lower[g], chain.upper[g]),
                    method="trf",
                    xtol=1e-10,
                    ftol=1e-10,
                )
                warm[c][g] = fit.x
                dev = solver.deviations_of(chain, fit.x[None], group)
                for s, i in enumerate(sweep._spec_paths(chain)):
                    block[:, chain.paths[g, i]] = chain.frames[g, i] @ dev[:, s] @ chain.axes_t[g, i]
                pos, _, _ = chain_fk._chain_fk(
                    chain, fit.x[None], group, base_r, base_p, block[:, chain.paths[g]], jacobian=False
                )
                for t, name in enumerate(names):
                    if name in errors:
                        errors[name][f] = np.linalg.norm(pos[0, t] - goal[0, t])
    fps = n_frames / (time.perf_counter() - start)
    root_r = np.asarray(traj.root_rotations[:n_frames], dtype=np.float64)
    root, translations = ik._place_pelvis(model, local, traj.root_positions[:n_frames], root_r)
    solved = motion_from_local_rotations(
        motion.skeleton, local, root, motion.frame_time, translations=translations
    )
    return fps, errors, solved


def bench_baseline(label: str, motion: Motion, n_frames: int) -> None:
    n_frames = min(n_frames, motion.n_frames)
    fps, errors, solved = _baseline(motion, n_frames)
    head = Motion(skeleton=motion.skeleton, frame_time=motion.frame_time, values=motion.values[:n_frames])
    rebuilt, ours = ik.reconstruct(head)
    print(
        f"{label}, first {n_frames} frames: scipy least_squares per frame {fps:,.1f} "
        f"frames/s; batched LM {ours['frames_per_second']:,.0f} frames/s "
        f"({ours['frames_per_second'] / fps:,.0f}x)"
    )
    print(
        "    scipy mean/p99/max: "
        + "  ".join(f"{n} {e.mean():.4f}/{np.percentile(e, 99):.3f}/{e.max():.2f}" for n, e in errors.items())
    )
    print(f"    ours  mean/p99/max: {_summary([ours])}")
    print("    p99 acceleration ratio per joint group, scipy: " + _smooth_summary([smoothness(head, solved)]))
    print(
        "    p99 acceleration ratio per joint group, ours:  " + _smooth_summary([smoothness(head, rebuilt)])
    )


def _warm_up() -> None:
    """Load (or compile, on a first run) the numba kernels before anything is timed."""
    from synthesis.demo_actor import generate_clip

    clip = generate_clip("wave", "neutral", rng=0)
    ik.reconstruct(Motion(skeleton=clip.skeleton, frame_time=clip.frame_time, values=clip.values[:60]))


def bench_resample(files: list) -> None:
    """Per-frame IK time on a capture's trajectories and on trajectories re-sampled from it,
    with the LM's stall test (the default) and, in the same run, without it (the before)."""
    from synthesis.ik import solver, sweep
    from synthesis.mapping import detect_chain_map
    from synthesis.resample import emotion_trajectories, resample_trajectories, solve_ik_like
    from synthesis.trajectories import extract_trajectories

    solves = [0]
    solve_frames = sweep._solve_frames

    def counted(*args, **kwargs):  # counts the batched solves, the repair's cost
        solves[0] += 1
        return solve_frames(*args, **kwargs)

    inputs = []
    for path in files:
        motion = read_bvh(path)
        chain_map = detect_chain_map(motion.skeleton)
        own = extract_trajectories(motion, chain_map)
        emotions = emotion_trajectories([motion], chain_maps=[chain_map])
        new = resample_trajectories(emotions, motion.n_frames, rng=1).trajectories
        inputs.append((path, motion, chain_map, own, new))
    print("\nIK inside resample: per-frame CPU time on the capture vs on LGB output of it (same length)")
    medians = {}
    sweep._solve_frames = counted
    stall = solver._STALL_TOL
    try:
        for label, tol in (("without the stall test (before)", 0.0), ("with the stall test", stall)):
            solver._STALL_TOL = tol
            print(f"  {label}")
            print(
                f"  {'file':<34} {'frames':>6} {'capture ms/fr':>13} {'its/fr':>6} {'solves':>6}"
                f" {'resampled ms/fr':>15} {'its/fr':>6} {'solves':>6} {'ratio':>6}"
            )
            ratios = []
            for path, motion, chain_map, own, new in inputs:
                row = []
                for trajectories in (own, new):
                    seconds = []
                    for _ in range(REPEATS):  # the least of a few: the load varies
                        solves[0] = 0
                        start = time.process_time()
                        result = solve_ik_like(trajectories, motion, chain_map)
                        seconds.append(time.process_time() - start)
                    row += [min(seconds) / motion.n_frames * 1e3, result.iterations.mean(), solves[0]]
                ratios.append(row[3] / row[0])
                print(
                    f"  {path.name:<34} {motion.n_frames:>6} {row[0]:>13.3f} {row[1]:>6.0f} {row[2]:>6}"
                    f" {row[3]:>15.3f} {row[4]:>6.0f} {row[5]:>6} {ratios[-1]:>5.2f}x"
                )
            medians[label] = float(np.median(ratios))
    finally:
        sweep._solve_frames = solve_frames
        solver._STALL_TOL = stall
    print(
        "  median ratio "
        + ", ".join(f"{label}: {value:.2f}x" for label, value in medians.items())
        + f" (target <= 1.5x); load average {os.getloadavg()[0]:.1f}"
    )


def _whole_rates() -> dict[str, float]:
    """Frames per CPU second of one pass of the whole ``reconstruct`` (with its report)
    over the Bandai files and the demo clips, with the library of ``--tree``."""
    sets = {"demo": [m for _, m in _demo_motions()]}
    if BANDAI.is_dir():
        sets["bandai"] = [read_bvh(p) for p in sorted(BANDAI.glob("*.bvh"))]
    rates = {}
    for name, motions in sets.items():
        start = time.process_time()
        for motion in motions:
            ik.reconstruct(motion)
        rates[name] = sum(m.n_frames for m in motions) / (time.process_time() - start)
    return rates


def bench_whole_against(baseline: Path, repeats: int = REPEATS) -> None:
    """Whole ``reconstruct`` frames/CPU-s of this tree and of the ``baseline`` checkout
    (e.g. ``git archive main synthesis | tar -x -C /tmp/main``), each pass in its own
    process (two versions of the library cannot share one), alternated ``repeats``
    times; the least time (highest rate) of each, with the load average of each pass."""
    import json
    import subprocess

    runs: dict[str, list[tuple[dict[str, float], float]]] = {"baseline": [], "this tree": []}
    for _ in range(repeats):
        for label, tree in (("baseline", baseline), ("this tree", CODE)):
            out = subprocess.run(
                [sys.executable, __file__, "--whole-once", "--tree", str(tree)],
                check=True,
                capture_output=True,
                text=True,
            ).stdout.splitlines()[-1]
            runs[label].append((json.loads(out), os.getloadavg()[0]))
    for name in runs["baseline"][0][0]:
        best = {label: max(r[name] for r, _ in passes) for label, passes in runs.items()}
        loads = ", ".join(f"{load:.1f}" for passes in runs.values() for _, load in passes)
        print(
            f"whole reconstruct, {name}: {best['this tree']:,.0f} frames/CPU-s vs baseline "
            f"{best['baseline']:,.0f} ({best['this tree'] / best['baseline']:.2f}x; best of {repeats} "
            f"alternated passes each; load averages {loads}; target 5,000)"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--baseline-frames",
        type=int,
        default=40,
        metavar="N",
        help="frames the scipy baseline solves (default: 40)",
    )
    parser.add_argument("--resample-files", type=int, default=4, help="Bandai files of the resample line")
    parser.add_argument("--resample-only", action="store_true", help="only the IK inside resample line")
    parser.add_argument("--tree", type=Path, default=ROOT, help="checkout whose library is timed")
    parser.add_argument(
        "--whole-against",
        type=Path,
        metavar="TREE",
        help="only the whole-reconstruct rates, against the library of another checkout",
    )
    parser.add_argument("--whole-once", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    with threadpool_limits(limits=1):
        _warm_up()
        if args.whole_once:  # one pass of --whole-against, in its own process
            import json

            print(json.dumps(_whole_rates()))
            return 0
        if args.whole_against is not None:
            bench_whole_against(args.whole_against)
            return 0
        chosen = sorted(BANDAI.glob("*.bvh"))[:: max(1, 20 // max(args.resample_files, 1))][
            : args.resample_files
        ]
        if args.resample_only:
            bench_resample(chosen)
            return 0
        if BANDAI.is_dir():
            files = sorted(BANDAI.glob("*.bvh"))
            motions = [(p.name, read_bvh(p)) for p in files]
            bench_ours("Bandai, 20 files (30 fps)", motions)
            longest = max(motions, key=lambda item: item[1].n_frames)
            bench_ours(f"Bandai, longest file {longest[0]}", [longest])
            bench_baseline(f"Bandai {longest[0]}", longest[1], args.baseline_frames)
        else:
            print(f"{BANDAI} absent: demo actor only")
        demo = _demo_motions()
        bench_ours("demo actor (200 fps)", demo)
        bench_baseline(demo[0][0], demo[0][1], args.baseline_frames)
        if chosen:
            bench_resample(chosen)
    return 0


if __name__ == "__main__":
    sys.exit(main())
