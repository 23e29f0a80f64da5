"""Two inverse-kinematics solutions for every target, one per posture, each chosen by the
target alone.

The arm is redundant (six active joints for a three-dimensional target), so a target has
a whole family of solutions. :func:`posture_configurations` picks two deterministically:
damped least squares from a posture that faces the target (joint 1 at the target's
azimuth, the elbow slightly bent, every other joint at 0), pulled towards that posture
in the null space, and the same from the mirrored posture reaching over the shoulder.
Near-central solutions keep the joint-space path from a random start short; being
functions of the target only, they are something a policy network can learn (the
trainer's reference term pulls towards the nearer of the two, :mod:`ivspec.train.shaping`).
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


def posture_configurations(
    target: np.ndarray, limits: str = "paper"
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Both postures' solutions for targets ``(n, 3)`` in metres: ``(q_facing, miss_facing,
    q_mirrored, miss_mirrored)``, angles ``(n, 7)`` in degrees and the distances ``(n,)``
    in metres their flanges are left from the target (the trainer's reference term uses the
    one nearer the arm's current configuration)."""
    targets = _targets(target)
    lo, hi = _limits(limits)
    out = []
    for mirror in (0, 1):
        q = np.empty((targets.shape[0], N_JOINTS))
        miss = np.empty(targets.shape[0])
        kernels._posture_ik(targets, lo, hi, ELBOW_DEG, ITERATIONS, mirror, q, miss)
        out += [q, miss]
    return out[0], out[1], out[2], out[3]
