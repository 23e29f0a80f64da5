"""Dense rewards for the Panda task: progress towards the target, in space and in joints.

The environment's reward is sparse (+1 within tolerance, -1 at the time limit), and
under it the values of the 12 actions in a state differ by about ``1 - gamma`` of the
state's value (0.002 at 150 steps from the target with gamma 0.99): too little for a
9-64-64-12 network to resolve. The trainer may add ``scale * (d - d')`` to every
step, ``d`` and ``d'`` the flange's distance to the target before and after it, in
metres, computed from the observations themselves (joint angles and target position are
both in them). Summed with discounting this is ``scale * (d_0 - (1 - gamma) *
sum_t gamma^(t-1) d_t - ...)``: the agent is paid for getting close early, and
the action that gains ``delta`` metres now is worth about ``scale * delta`` more
than one that does not. (A potential-based term ``gamma * Phi(s') - Phi(s)``
would leave the optimal policy unchanged, but for the same reason leaves the
action values' differences as small as the sparse reward's: its discounted sum
telescopes to ``-Phi(s_0)``, the same for every action.)

Greedy on ``d`` alone gets stuck where a joint at its limit blocks every closer step
(the one-step oracle in ``bench/controller.py``). :class:`ReferenceReward` adds progress
in joint space towards one inverse-kinematics solution of the target
(:func:`ivspec.envs.panda.ik.reference_configuration`), which has no such traps: its
steps are worth +-1 per joint step, the same everywhere, and the solution depends on the
target only, so the network can learn it. With a ``softness`` of s degrees the joint
distance ``|e|`` becomes ``s log cosh(e / s)``: still +-1 per step far from the
reference, but a smooth ramp ``tanh(e / s)`` within a few s of it instead of a jump, which
a ReLU network fits more easily (``bench/learnability.py``); with ``rule="nearer"`` the
pull is towards whichever of the target's two posture solutions is nearer the arm
(:func:`nearer_posture_distance`), so it no longer jumps where the target's choice of
posture switches.

Both are additions beyond the paper, off by default (``TrainConfig.progress_reward``,
``TrainConfig.reference_reward``); the environment and its evaluation keep the sparse
reward.
"""

from __future__ import annotations

import numpy as np

from ivspec.envs.panda.constants import N_ACTIVE, N_JOINTS
from ivspec.envs.panda.env import EnvParams
from ivspec.envs.panda.ik import posture_configurations, reference_configuration
from ivspec.envs.panda.kinematics import forward_kinematics


class _PandaTerm:
    """A dense term read from Panda observations: joint angles and target decoded back."""

    def __init__(self, scale: float, params: EnvParams) -> None:
        self.scale = float(scale)
        self.params = params

    def joints_deg(self, obs: np.ndarray) -> np.ndarray:
        """The active joints' angles (B, 6), degrees, of observations ``obs`` (B, 9)."""
        p = self.params
        return p.lo[:N_ACTIVE] + np.asarray(obs, dtype=np.float64)[:, :N_ACTIVE] * p.span[:N_ACTIVE]

    def target(self, obs: np.ndarray) -> np.ndarray:
        """The target points (B, 3), metres, of observations ``obs`` (B, 9)."""
        p = self.params
        return p.box_lo + np.asarray(obs, dtype=np.float64)[:, N_ACTIVE : N_ACTIVE + 3] * p.box_span


class ProgressReward(_PandaTerm):
    """``scale * (distance(obs) - distance(next_obs))`` for Panda observations."""

    def distance(self, obs: np.ndarray) -> np.ndarray:
        """Flange-target distance (B,) in metres of observations ``obs`` (B, 9)."""
        q_deg = np.empty((len(obs), N_JOINTS))
        q_deg[:, :N_ACTIVE] = self.joints_deg(obs)
        q_deg[:, N_ACTIVE:] = self.params.start_deg[N_ACTIVE:N_JOINTS]
        flange, _ = forward_kinematics(np.radians(q_deg))
        return np.linalg.norm(flange - self.target(obs), axis=1)

    def __call__(self, obs: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """The progress term (B,) float32 of the steps ``obs -> next_obs``."""
        return (self.scale * (self.distance(obs) - self.distance(next_obs))).astype(np.float32)


def joint_distance(error_deg: np.ndarray, softness: float = 0.0) -> np.ndarray:
    """Summed over the last axis: ``|e|`` per joint error ``e`` (degrees), or with
    ``softness`` s > 0 its smooth version ``s log cosh(e / s)`` (``|e| - s log 2`` far from 0,
    ``e^2 / 2s`` near it), whose change over a step is ``tanh(e / s)`` per degree."""
    e = np.abs(np.asarray(error_deg, dtype=np.float64))
    if softness > 0:
        e = e + softness * (np.log1p(np.exp(-2.0 * e / softness)) - np.log(2.0))
    return e.sum(axis=-1)


def nearer_posture_distance(
    q_deg: np.ndarray, facing: np.ndarray, mirrored: np.ndarray, miss_facing: np.ndarray,
    miss_mirrored: np.ndarray, softness: float = 0.0, miss_penalty: float = 3000.0,
) -> np.ndarray:
    """The joint distance (B,) from ``q_deg`` (B, 6) to the nearer of a target's two posture
    solutions (:func:`ivspec.envs.panda.ik.posture_configurations`, active joints (B, 6)),
    each charged ``miss_penalty`` degrees per metre its flange misses the target by. A
    potential like :func:`joint_distance`, but the posture follows the arm instead of a
    rule of the target, so it does not jump where the rule switches postures."""
    return np.minimum(joint_distance(q_deg - facing, softness) + miss_penalty * miss_facing,
                      joint_distance(q_deg - mirrored, softness) + miss_penalty * miss_mirrored)


REFERENCE_RULES = ("target", "nearer")


def solve_references(targets: np.ndarray, rule: str = "target",
                     limits: str = "paper") -> np.ndarray:
    """What the reference potential needs per target (n, 3): the reference configuration's
    6 active angles ("target"), or the facing and mirrored solutions' and their two misses,
    14 numbers ("nearer")."""
    if rule == "target":
        q, _ = reference_configuration(targets, limits)
        return q[:, :N_ACTIVE]
    q_f, miss_f, q_m, miss_m = posture_configurations(targets, limits)
    return np.column_stack([q_f[:, :N_ACTIVE], q_m[:, :N_ACTIVE], miss_f, miss_m])


def reference_potential(q_deg: np.ndarray, solved: np.ndarray, rule: str = "target",
                        softness: float = 0.0, miss_penalty: float = 3000.0) -> np.ndarray:
    """The reference term's potential (B,) in degrees at active angles ``q_deg`` (B, 6),
    from :func:`solve_references`' rows ``solved``."""
    if rule == "target":
        return joint_distance(q_deg - solved, softness)
    k = N_ACTIVE
    return nearer_posture_distance(q_deg, solved[:, :k], solved[:, k : 2 * k], solved[:, 2 * k],
                                   solved[:, 2 * k + 1], softness, miss_penalty)


class ReferenceReward(_PandaTerm):
    """``scale * (D(q - q_ref) - D(q' - q_ref)) / step_deg`` for Panda observations, with
    ``D`` the :func:`joint_distance` (``|.|_1``, or its smooth form with ``softness``):
    +scale for a whole step towards the target's reference configuration ``q_ref``, -scale
    for one away, a share for a step cut short by a limit, crossing ``q_ref`` or (soft)
    near it, 0 for a push against a limit. With ``rule="nearer"`` the potential is
    :func:`nearer_posture_distance` instead: towards whichever of the target's facing and
    mirrored solutions is nearer the arm, each charged ``miss_penalty`` degrees per metre
    it misses the target by."""

    _CACHE_SIZE = 4096

    def __init__(self, scale: float, params: EnvParams, softness: float = 0.0,
                 rule: str = "target", miss_penalty: float = 3000.0) -> None:
        super().__init__(scale, params)
        if rule not in REFERENCE_RULES:
            raise ValueError(f"rule must be one of {REFERENCE_RULES}, got {rule!r}")
        self.softness, self.rule, self.miss_penalty = float(softness), rule, float(miss_penalty)
        self._references: dict[bytes, np.ndarray] = {}

    def reference(self, obs: np.ndarray) -> np.ndarray:
        """What :func:`solve_references` gives (B, 6 or 14) for the targets in ``obs``
        (B, 9); solved once per distinct target (an episode's observations all carry the
        same one)."""
        obs = np.asarray(obs, dtype=np.float32)
        keys = [row.tobytes() for row in obs[:, N_ACTIVE : N_ACTIVE + 3]]
        missing = [i for i, key in enumerate(keys) if key not in self._references]
        if missing and len(self._references) + len(missing) > self._CACHE_SIZE:
            self._references.clear()
            missing = list(range(len(keys)))
        if missing:
            targets = self.target(obs[missing])
            solved = solve_references(targets, self.rule, self.params.limits)
            for i, row in zip(missing, solved, strict=True):
                self._references[keys[i]] = row
        return np.stack([self._references[key] for key in keys])

    def joint_distance(self, obs: np.ndarray) -> np.ndarray:
        """The potential (B,) in degrees: ``D(q - q_ref)``, or the nearer posture's."""
        return reference_potential(self.joints_deg(obs), self.reference(obs), self.rule,
                                   self.softness, self.miss_penalty)

    def __call__(self, obs: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """The reference term (B,) float32 of the steps ``obs -> next_obs``."""
        gained = self.joint_distance(obs) - self.joint_distance(next_obs)
        return (self.scale * gained / self.params.step_deg).astype(np.float32)
