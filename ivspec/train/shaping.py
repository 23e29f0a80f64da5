"""A dense progress reward for the Panda task: ``scale * (d - d')`` per step.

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

It is an addition beyond the paper, off by default (``TrainConfig.progress_reward``);
the environment and its evaluation keep the sparse reward.
"""

from __future__ import annotations

import numpy as np

from ivspec.envs.panda.constants import N_ACTIVE, N_JOINTS
from ivspec.envs.panda.env import EnvParams
from ivspec.envs.panda.kinematics import forward_kinematics


class ProgressReward:
    """``scale * (distance(obs) - distance(next_obs))`` for Panda observations."""

    def __init__(self, scale: float, params: EnvParams) -> None:
        self.scale = float(scale)
        self._lo = params.lo[:N_ACTIVE]
        self._span = params.span[:N_ACTIVE]
        self._rest = params.start_deg[N_ACTIVE:N_JOINTS]
        self._box_lo = params.box_lo
        self._box_span = params.box_span

    def distance(self, obs: np.ndarray) -> np.ndarray:
        """Flange-target distance (B,) in metres of observations ``obs`` (B, 9)."""
        obs = np.asarray(obs, dtype=np.float64)
        q_deg = np.empty((obs.shape[0], N_JOINTS))
        q_deg[:, :N_ACTIVE] = self._lo + obs[:, :N_ACTIVE] * self._span
        q_deg[:, N_ACTIVE:] = self._rest
        flange, _ = forward_kinematics(np.radians(q_deg))
        target = self._box_lo + obs[:, N_ACTIVE : N_ACTIVE + 3] * self._box_span
        return np.linalg.norm(flange - target, axis=1)

    def __call__(self, obs: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """The progress term (B,) float32 of the steps ``obs -> next_obs``."""
        return (self.scale * (self.distance(obs) - self.distance(next_obs))).astype(np.float32)
