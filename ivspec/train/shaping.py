"""Dense rewards for the Panda task, as a wrapper of the batched environment.

The environment's reward is sparse (+1 within tolerance, -1 at the time limit), and
under it the values of the 12 actions in a state differ by about ``1 - gamma`` of the
state's value (0.002 at 150 steps from the target with gamma 0.99): too little for a
9-64-64-12 network to resolve. :class:`ShapedRewards` wraps a
:class:`~ivspec.envs.panda.batched.BatchedPandaReach` so that the reward each step
returns is the one the agent learns from: the environment's, plus dense terms read from
the observations themselves (joint angles and target position are both in them), minus
a penalty for pushing against a joint limit. The environment's own reward stays in
``info.env_reward``, which the trainer's log reports.

- :class:`ProgressReward`: ``scale * (d - d')``, ``d`` and ``d'`` the flange's distance
  to the target before and after the step, in metres. Summed with discounting this is
  ``scale * (d_0 - (1 - gamma) * sum_t gamma^(t-1) d_t - ...)``: the agent is paid for
  getting close early, and the action that gains ``delta`` metres now is worth about
  ``scale * delta`` more than one that does not. (A potential-based term
  ``gamma * Phi(s') - Phi(s)`` would leave the optimal policy unchanged, but for the same
  reason leaves the action values' differences as small as the sparse reward's.)
- :class:`ReferenceReward`: progress in joint space towards the nearer of the target's
  two inverse-kinematics posture solutions
  (:func:`ivspec.envs.panda.ik.posture_configurations`), which, unlike the distance, has
  no local minima at the joint limits: a step is worth +-1 far from the solution, and
  with a ``softness`` of s degrees a smooth ramp ``tanh(e / s)`` within a few s of it.

Both are additions beyond the paper, off by default (``PandaRecipe.progress_reward``,
``PandaRecipe.reference_reward``); the environment and its evaluation keep the sparse
reward. ``research/training-log.md`` has the measurements behind them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ivspec.envs.panda.batched import BatchedPandaReach, BatchedStepInfo
from ivspec.envs.panda.constants import N_ACTIVE, N_JOINTS
from ivspec.envs.panda.env import EnvParams
from ivspec.envs.panda.ik import posture_configurations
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
    q_deg: np.ndarray,
    facing: np.ndarray,
    mirrored: np.ndarray,
    miss_facing: np.ndarray,
    miss_mirrored: np.ndarray,
    softness: float = 0.0,
    miss_penalty: float = 3000.0,
) -> np.ndarray:
    """The joint distance (B,) from ``q_deg`` (B, 6) to the nearer of a target's two posture
    solutions (:func:`ivspec.envs.panda.ik.posture_configurations`, active joints (B, 6)),
    each charged ``miss_penalty`` degrees per metre its flange misses the target by. A
    potential like :func:`joint_distance`, but the posture follows the arm instead of a
    rule of the target, so it does not jump where such a rule would switch postures."""
    return np.minimum(
        joint_distance(q_deg - facing, softness) + miss_penalty * miss_facing,
        joint_distance(q_deg - mirrored, softness) + miss_penalty * miss_mirrored,
    )


def solve_postures(targets: np.ndarray, limits: str = "paper") -> np.ndarray:
    """What the reference potential needs per target (n, 3), 14 numbers a row: the facing
    and the mirrored solutions' 6 active angles, then their two misses in metres."""
    q_f, miss_f, q_m, miss_m = posture_configurations(targets, limits)
    return np.column_stack([q_f[:, :N_ACTIVE], q_m[:, :N_ACTIVE], miss_f, miss_m])


def posture_potential(
    q_deg: np.ndarray, solved: np.ndarray, softness: float = 0.0, miss_penalty: float = 3000.0
) -> np.ndarray:
    """The reference term's potential (B,) in degrees at active angles ``q_deg`` (B, 6),
    from :func:`solve_postures`' rows ``solved``."""
    k = N_ACTIVE
    return nearer_posture_distance(
        q_deg,
        solved[:, :k],
        solved[:, k : 2 * k],
        solved[:, 2 * k],
        solved[:, 2 * k + 1],
        softness,
        miss_penalty,
    )


class ReferenceReward(_PandaTerm):
    """``scale * (D(q) - D(q')) / step_deg`` for Panda observations, with ``D`` the
    :func:`nearer_posture_distance` to the target's posture solutions (``|.|_1``, or its
    smooth form with ``softness``, each solution charged ``miss_penalty`` degrees per
    metre it misses the target by): +scale for a whole step towards the nearer solution,
    -scale for one away, a share for a step cut short by a limit or (soft) near it, 0 for
    a push against a limit."""

    _CACHE_SIZE = 4096

    def __init__(
        self, scale: float, params: EnvParams, softness: float = 0.0, miss_penalty: float = 3000.0
    ) -> None:
        super().__init__(scale, params)
        self.softness, self.miss_penalty = float(softness), float(miss_penalty)
        self._references: dict[bytes, np.ndarray] = {}

    def reference(self, obs: np.ndarray) -> np.ndarray:
        """What :func:`solve_postures` gives (B, 14) for the targets in ``obs`` (B, 9);
        solved once per distinct target (an episode's observations all carry the same one)."""
        obs = np.asarray(obs, dtype=np.float32)
        keys = [row.tobytes() for row in obs[:, N_ACTIVE : N_ACTIVE + 3]]
        missing = [i for i, key in enumerate(keys) if key not in self._references]
        if missing and len(self._references) + len(missing) > self._CACHE_SIZE:
            self._references.clear()
            missing = list(range(len(keys)))
        if missing:
            targets = self.target(obs[missing])
            solved = solve_postures(targets, self.params.limits)
            for i, row in zip(missing, solved, strict=True):
                self._references[keys[i]] = row
        return np.stack([self._references[key] for key in keys])

    def joint_distance(self, obs: np.ndarray) -> np.ndarray:
        """The potential (B,) in degrees: the joint distance to the nearer posture's solution."""
        return posture_potential(
            self.joints_deg(obs), self.reference(obs), self.softness, self.miss_penalty
        )

    def __call__(self, obs: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """The reference term (B,) float32 of the steps ``obs -> next_obs``."""
        gained = self.joint_distance(obs) - self.joint_distance(next_obs)
        return (self.scale * gained / self.params.step_deg).astype(np.float32)


@dataclass(frozen=True, slots=True)
class ShapedStepInfo(BatchedStepInfo):
    """:class:`BatchedStepInfo` with the environment's own reward of the step."""

    env_reward: np.ndarray
    """(n,) float32: the environment's reward, before the dense terms and the penalty."""


class ShapedRewards:
    """A :class:`BatchedPandaReach` whose rewards are what the agent learns from: the
    environment's, plus ``progress`` (:class:`ProgressReward`) and ``reference``
    (:class:`ReferenceReward`, softness ``softness`` degrees, ``miss_penalty`` degrees per
    metre) when their weights are positive, minus ``limit_penalty`` on every step flagged
    ``limit_violation`` (pushing a joint against its limit leaves the state unchanged, so a
    greedy policy that overrates it is stuck there for good). The step's ``info`` is a
    :class:`ShapedStepInfo`: the environment's reward stays in ``info.env_reward``."""

    def __init__(
        self,
        env: BatchedPandaReach,
        progress: float = 0.0,
        reference: float = 0.0,
        softness: float = 0.0,
        miss_penalty: float = 3000.0,
        limit_penalty: float = 0.0,
    ) -> None:
        self.env = env
        self.terms: list[_PandaTerm] = []
        if progress > 0:
            self.terms.append(ProgressReward(progress, env.params))
        if reference > 0:
            self.terms.append(ReferenceReward(reference, env.params, softness, miss_penalty))
        self.limit_penalty = float(limit_penalty)
        self.n_envs = env.n_envs
        self.single_observation_space = env.single_observation_space
        self.single_action_space = env.single_action_space
        self._obs: np.ndarray | None = None

    def reset(self, seed: int | None = None) -> np.ndarray:
        self._obs = self.env.reset(seed)
        return self._obs.copy()

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, ShapedStepInfo]:
        """:meth:`BatchedPandaReach.step`, with the learned reward in place of the env's."""
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        next_obs, reward, terminated, truncated, info = self.env.step(actions)
        done = terminated | truncated
        real_next = np.where(done[:, None], info.final_obs, next_obs)  # before auto-reset
        learned = reward
        for term in self.terms:
            learned = learned + term(self._obs, real_next)
        if self.limit_penalty > 0:
            learned = learned - np.float32(self.limit_penalty) * info.limit_violation.astype(
                np.int64
            )
        self._obs = next_obs
        shaped = ShapedStepInfo(
            info.limit_violation,
            info.distance,
            info.is_success,
            info.final_obs,
            info.episode_steps,
            reward,
        )
        return next_obs.copy(), learned, terminated, truncated, shaped

    def controller_actions(self) -> np.ndarray:
        """The wrapped environment's directional-controller actions."""
        return self.env.controller_actions()
