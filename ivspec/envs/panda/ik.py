"""A reference configuration for every target: one inverse-kinematics solution, chosen by
the target alone.

The arm is redundant (six active joints for a three-dimensional target), so a target has
a whole family of solutions. :func:`reference_configuration` picks one deterministically:
damped least squares from a posture that faces the target (joint 1 at the target's
azimuth, the elbow slightly bent, every other joint at 0) and is pulled towards that
posture in the null space, or from the mirrored posture reaching over the shoulder when
the target lies behind joint 1's range. Near-central solutions keep the joint-space path
from a random start short; being a function of the target only, the solution is
something a policy network can learn (the trainer's reference term,
:mod:`ivspec.train.shaping`).
"""

from __future__ import annotations

import numpy as np

from ivspec.envs.panda import kernels
from ivspec.envs.panda.constants import N_JOINTS, joint_limits_deg

ELBOW_DEG = 30.0
"""How far the postures bend the elbow (joint 4), in degrees."""
ITERATIONS = 200
"""Damped least-squares iterations per posture."""


def _targets(target: np.ndarray) -> np.ndarray:
    targets = np.asarray(target, dtype=np.float64)
    if targets.shape == (3,):
        targets = targets[None]
    if targets.ndim != 2 or targets.shape[1] != 3:
        raise ValueError(f"targets must have shape (n, 3) or (3,), got {targets.shape}")
    return np.ascontiguousarray(targets)


def _limits(limits: str) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = joint_limits_deg(limits)
    return np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)


def reference_configuration(
    target: np.ndarray, limits: str = "paper"
) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles ``(n, 7)`` in degrees (joint 7 at 0) for targets ``(n, 3)`` in metres, and
    the distance ``(n,)`` in metres their flange is left from the target (within 2 mm for
    all but a few percent of the paper's workspace; the rest are the closest found)."""
    targets = _targets(target)
    lo, hi = _limits(limits)
    q = np.empty((targets.shape[0], N_JOINTS))
    miss = np.empty(targets.shape[0])
    kernels._reference_ik(targets, lo, hi, ELBOW_DEG, ITERATIONS, q, miss)
    return q, miss


def posture_configurations(
    target: np.ndarray, limits: str = "paper"
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Both postures' solutions for targets ``(n, 3)`` in metres: ``(q_facing, miss_facing,
    q_mirrored, miss_mirrored)``, angles ``(n, 7)`` in degrees and the distances ``(n,)``
    in metres their flanges are left from the target. :func:`reference_configuration`
    picks one of the two by the target; a reward may instead use the one nearer the arm's
    current configuration (``bench/learnability.py --reference nearer``)."""
    targets = _targets(target)
    lo, hi = _limits(limits)
    out = []
    for mirror in (0, 1):
        q = np.empty((targets.shape[0], N_JOINTS))
        miss = np.empty(targets.shape[0])
        kernels._posture_ik(targets, lo, hi, ELBOW_DEG, ITERATIONS, mirror, q, miss)
        out += [q, miss]
    return out[0], out[1], out[2], out[3]


def solve_ik(
    target: np.ndarray, seed_deg: np.ndarray, limits: str = "paper", iterations: int = ITERATIONS
) -> tuple[np.ndarray, np.ndarray]:
    """Plain damped least squares (no null-space pull) from each row of ``seed_deg`` (n, 7)
    degrees towards ``target`` (n, 3) metres, clipped to the limits after every step: the
    angles (n, 7) and the distance (n,) left. A local solver: from a poor seed it stops
    where a limit blocks it."""
    targets = _targets(target)
    seeds = np.ascontiguousarray(np.asarray(seed_deg, dtype=np.float64))
    if seeds.shape != (targets.shape[0], N_JOINTS):
        expected = (targets.shape[0], N_JOINTS)
        raise ValueError(f"seeds must have shape {expected}, got {seeds.shape}")
    lo, hi = _limits(limits)
    q = np.empty_like(seeds)
    miss = np.empty(targets.shape[0])
    kernels._solve_ik(targets, seeds, seeds, 0.0, lo, hi, iterations, q, miss)
    return q, miss
