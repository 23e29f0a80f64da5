"""The target rule's reference configuration, and a plain local IK solver: research helpers
beside ``ivspec.envs.panda.ik``.

:func:`reference_configuration` picks one inverse-kinematics solution per target,
deterministically: damped least squares from a posture that faces the target (joint 1 at
the target's azimuth, the elbow slightly bent, every other joint at 0) and is pulled
towards that posture in the null space, or from the mirrored posture reaching over the
shoulder when the first misses by more than 2 mm and the mirrored one lands closer. It
was the reference term's first rule (``reference_rule="target"``); the rule that pulls
towards whichever of the two postures is nearer the arm (``ivspec.train.shaping``) beat
it by about four points (``research/training-log.md``, sixth session), so the package
keeps only that one. :func:`solve_references` and :func:`reference_potential` give the
probes both rules.
"""

from __future__ import annotations

import numba
import numpy as np

from ivspec.envs.panda.constants import N_ACTIVE, N_JOINTS
from ivspec.envs.panda.ik import ELBOW_DEG, ITERATIONS, _limits, _targets
from ivspec.envs.panda.kernels import _dls_ik, _posture
from ivspec.train.shaping import joint_distance, posture_potential, solve_postures

REFERENCE_RULES = ("target", "nearer")


@numba.njit(cache=True)
def _reference_ik(targets, lo, hi, elbow_deg, iterations, q_out, miss_out):
    """The reference configuration of each target (n, 3): IK from the facing posture, or
    from the mirrored one when that lands closer and the first misses by more than 2 mm.
    ``q_out`` (n, 7) degrees, ``miss_out`` (n,) metres."""
    home = np.zeros(N_JOINTS)
    seed = np.zeros(N_JOINTS)
    second = np.empty(N_JOINTS)
    for k in range(targets.shape[0]):
        best = np.inf
        for mirror in range(2):
            _posture(targets[k], lo, hi, elbow_deg, mirror, home, seed)
            miss = _dls_ik(targets[k], seed, home, 0.05, lo, hi, iterations, second)
            if mirror == 0 or (best > 0.002 and miss < best):
                best = miss
                q_out[k, :] = second
            if best <= 0.002:
                break
        miss_out[k] = best


@numba.njit(cache=True)
def _solve_ik(targets, seeds, homes, pull, lo, hi, iterations, q_out, miss_out):
    """``_dls_ik`` row by row: targets (n, 3), seeds and homes (n, 7) degrees."""
    for k in range(targets.shape[0]):
        miss_out[k] = _dls_ik(targets[k], seeds[k], homes[k], pull, lo, hi, iterations, q_out[k])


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
    _reference_ik(targets, lo, hi, ELBOW_DEG, ITERATIONS, q, miss)
    return q, miss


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
    _solve_ik(targets, seeds, seeds, 0.0, lo, hi, iterations, q, miss)
    return q, miss


def solve_references(
    targets: np.ndarray, rule: str = "target", limits: str = "paper"
) -> np.ndarray:
    """What the reference potential needs per target (n, 3): the reference configuration's
    6 active angles ("target"), or :func:`ivspec.train.shaping.solve_postures`' 14 numbers
    ("nearer")."""
    if rule == "target":
        q, _ = reference_configuration(targets, limits)
        return q[:, :N_ACTIVE]
    return solve_postures(targets, limits)


def reference_potential(
    q_deg: np.ndarray,
    solved: np.ndarray,
    rule: str = "target",
    softness: float = 0.0,
    miss_penalty: float = 3000.0,
) -> np.ndarray:
    """The reference term's potential (B,) in degrees at active angles ``q_deg`` (B, 6),
    from :func:`solve_references`' rows ``solved``."""
    if rule == "target":
        return joint_distance(q_deg - solved, softness)
    return posture_potential(q_deg, solved, softness, miss_penalty)
