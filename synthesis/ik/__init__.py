"""Inverse kinematics: a full-body motion from end-effector, elbow and pelvis trajectories.

Section 6 of Carreno-Medrano, Gibet & Marteau (2018) maps the representation back to a
body with one IK controller per chain of Figure 3 (:mod:`synthesis.chains`). Here:

- the **pelvis** (root) takes its position and orientation from the pelvis trajectory;
- the **head-torso** chain (spine joints, neck) reaches the head target and, as *sphere*
  targets, keeps each shoulder joint an upper arm's length from its elbow target (the
  head alone leaves the chest's turn free, and a chest turned away would put the elbow
  out of the clavicle's short reach); the **arms** (clavicle, shoulder, elbow) then reach
  their hand target and, with half the weight, their elbow target from the chest the
  torso left; the **legs** (hip, knee) reach the foot (ankle) target. Joints outside the
  chains keep their neutral posture (or that of ``initial``).
- every controller solves a batch of postures by damped least squares on the joints'
  swing-twist angles with analytic Jacobians (the angular velocity of a swing ``s`` is
  ``F J_l(s) ds``, ``J_l`` the SO(3) left Jacobian; of a twist, the bone axis), adaptive
  Levenberg damping (a step is kept only if it does not raise the residual), and a
  posture prior projected onto the null space of the targets (Liegeois 1977), which
  settles the redundant angles (knee swivel, how the spine shares a bend, the clavicles)
  without disturbing the targets; given recordings of the performer, the spine's share
  goes towards their median spine curve (:mod:`synthesis.ik.habitual`). Each step is
  projected onto the joint-limit box (and swings are capped below a half turn), so the
  output never leaves the limits; angles at a limit that the targets push outwards are
  frozen for that step.
- **Vectorised across frames** (:func:`solve_in_pelvis_frame`): by default every frame
  is solved in one batch from a closed-form start (the torso and legs standing, the arms
  with the shoulder swung onto the elbow target and the twist and elbow bend pointing the
  forearm at the hand), a start that moves continuously with the targets, so the solve
  stays on the recording's branch. A repair pass re-solves, in time order and
  warm-started from the frame before, any frame a chain missed; a last batched pass
  re-solves every frame from its chains' angles smoothed in time (over a fixed span in
  seconds, whatever the frame rate), pulled towards them in the null space of the
  targets, so the redundant angles (clavicles, chest turn, knee swivel) move smoothly.
  A posture whose targets stay out of reach stops once its cost has stopped falling
  (:data:`synthesis.ik.solver._STALL_TOL`), instead of using all its iterations.
  ``segment > 1`` instead cuts the recording into runs solved side by side, each
  posture warm-started from the solution of the frame before; it was slower and its
  joins, where a cold start meets a warm-started run, were the main source of jumps.
- **The file's own bones**: :func:`reconstruct` hands a file's per-frame position
  channels of the joints below the root to the solver (``translations``): the chains'
  kinematics, the shoulder spheres' radii and the output's position channels follow them.

Written by hand: scipy's ``least_squares`` solves one small problem per call, a hundred
times slower here (``bench/bench_ik.py`` measures both), and no maintained numpy/scipy
IK library handles BVH skeletons with joint limits.
"""

from __future__ import annotations

from synthesis.ik.batch import reconstruct_many
from synthesis.ik.reconstruction import reconstruct, reconstruction_report
from synthesis.ik.solve import IKResult, solve_ik
from synthesis.ik.solver import (
    BACKENDS,
    TARGET_ROLES,
    TARGET_WEIGHTS,
    ChainSolver,
    chain_solvers,
    deviations_of,
    solve_postures,
)
from synthesis.ik.sweep import PostureSolution, solve_in_pelvis_frame

__all__ = [
    "BACKENDS",
    "TARGET_ROLES",
    "TARGET_WEIGHTS",
    "ChainSolver",
    "IKResult",
    "PostureSolution",
    "chain_solvers",
    "deviations_of",
    "reconstruct",
    "reconstruct_many",
    "reconstruction_report",
    "solve_ik",
    "solve_in_pelvis_frame",
    "solve_postures",
]
