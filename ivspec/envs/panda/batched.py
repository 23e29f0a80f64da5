"""BatchedPandaReach: many PandaReachEnv stepped at once in one numba kernel, for training.

Same dynamics as :class:`~ivspec.envs.panda.env.PandaReachEnv` (same kernels, tested
equal step by step). Seeding: sub-env ``i`` draws from the stream of
``gymnasium.utils.seeding.np_random(seed + i)`` in the single env's order (start joints,
then target configurations), with PCG64 reimplemented in the kernel, so sub-env ``i``
follows exactly ``PandaReachEnv(...).reset(seed=seed + i)`` and then plain ``reset()``
after every episode end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from ivspec.envs.panda import kernels
from ivspec.envs.panda.constants import (
    DEFAULT_MAX_STEPS,
    DEFAULT_STEP_DEG,
    DEFAULT_TOLERANCE,
    MAX_TARGET_TRIES,
    N_ACTIONS,
    N_JOINTS,
    OBS_DIM,
)
from ivspec.envs.panda.env import EnvParams

_MASK64 = (1 << 64) - 1


@dataclass(frozen=True, slots=True)
class BatchedStepInfo:
    """Per-env arrays describing the step just taken (before any auto-reset)."""

    limit_violation: np.ndarray
    """(n,) bool: the action would have passed a joint limit (the joint stayed at it)."""
    distance: np.ndarray
    """(n,) float64: the flange's distance to the target after the step, metres."""
    is_success: np.ndarray
    """(n,) bool: ``distance <= tolerance``."""
    final_obs: np.ndarray
    """(n, 9) float32: the observation after the step, before auto-reset; equal to the
    returned observation where the episode goes on. Use it as the next state of a
    transition."""
    episode_steps: np.ndarray
    """(n,) int64: the step count of the episode after this step (its length where it ended)."""


def _pcg64_state(seed: int) -> tuple[int, int, int, int]:
    generator, _ = seeding.np_random(seed)
    state = generator.bit_generator.state["state"]
    s, inc = int(state["state"]), int(state["inc"])
    return s >> 64, s & _MASK64, inc >> 64, inc & _MASK64


class BatchedPandaReach:
    """``n_envs`` Panda reaching tasks, stepped together; finished ones reset themselves.

    Arguments after ``n_envs`` and ``seed`` are :class:`PandaReachEnv`'s (no rendering).
    ``seed=None`` draws a base seed from fresh entropy; :attr:`seed` is the base seed
    in use (sub-env ``i`` uses ``seed + i``). ``parallel``
    spreads the envs over numba's threads (``numba.set_num_threads``); results do not
    depend on it.
    """

    def __init__(
        self,
        n_envs: int,
        seed: int | None = None,
        *,
        tolerance: float = DEFAULT_TOLERANCE,
        step_deg: float = DEFAULT_STEP_DEG,
        start: str = "random",
        limits: str = "paper",
        max_steps: int = DEFAULT_MAX_STEPS,
        terminate_on_limit: bool = False,
        parallel: bool = False,
    ) -> None:
        if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise ValueError(f"n_envs must be a positive integer, not {n_envs!r}")
        self.params = EnvParams(tolerance, step_deg, start, limits, max_steps, terminate_on_limit)
        self.n_envs = int(n_envs)
        self.parallel = bool(parallel)
        self.single_observation_space = spaces.Box(0.0, 1.0, shape=(OBS_DIM,), dtype=np.float32)
        self.single_action_space = spaces.Discrete(N_ACTIONS)
        n = self.n_envs
        p = self.params
        self._cfg = kernels.Config(
            geom=np.stack([p.lo, p.hi, p.span, p.start_deg]),
            box=np.stack([p.box_lo, p.box_span]),
            step_deg=p.step_deg,
            tolerance=p.tolerance,
            max_steps=p.max_steps,
            max_tries=MAX_TARGET_TRIES,
            random_start=p.start == "random",
            terminate_on_limit=p.terminate_on_limit,
        )
        self._st = kernels.State(
            q=np.empty((n, N_JOINTS)),
            cq=np.empty((n, N_JOINTS)),
            sq=np.empty((n, N_JOINTS)),
            tq=np.empty((n, N_JOINTS)),
            tpos=np.empty((n, 3)),
            steps=np.zeros(n, dtype=np.int64),
            rng=np.empty((n, 4), dtype=np.uint64),
        )
        self._obs = np.zeros((n, OBS_DIM), dtype=np.float32)
        self._seed_streams(seed)
        self._needs_reset = True

    def _seed_streams(self, seed: int | None) -> None:
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1, dtype=np.uint64)[0] >> 2)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer or None, not {seed!r}")
        self.seed = int(seed)
        for i in range(self.n_envs):
            self._st.rng[i] = _pcg64_state(self.seed + i)

    # --- state, read-only views -------------------------------------------------------

    @property
    def q_deg(self) -> np.ndarray:
        """(n, 7) joint angles, degrees (a copy)."""
        return self._st.q.copy()

    @property
    def target_q_deg(self) -> np.ndarray:
        """(n, 7) target configurations, degrees (a copy)."""
        return self._st.tq.copy()

    @property
    def target_position(self) -> np.ndarray:
        """(n, 3) target points, metres (a copy)."""
        return self._st.tpos.copy()

    @property
    def episode_steps(self) -> np.ndarray:
        """(n,) steps taken in each current episode (a copy)."""
        return self._st.steps.copy()

    # --- stepping ---------------------------------------------------------------------

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Reset every env (re-seeding the streams from ``seed`` if given); (n, 9) float32."""
        if seed is not None:
            self._seed_streams(seed)
        kernels._reset_all(self._st, self._cfg, self._obs)
        self._needs_reset = False
        return self._obs.copy()

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, BatchedStepInfo]:
        """Step every env with ``actions`` (n,) in 0..11.

        Returns ``obs`` (n, 9) float32, ``reward`` (n,) float32, ``terminated`` and
        ``truncated`` (n,) bool, and a :class:`BatchedStepInfo`. Where an episode ended,
        the env has already been reset: ``obs`` is the new episode's first observation and
        ``info.final_obs`` the ended episode's last one.
        """
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        acts = np.asarray(actions)
        if acts.shape != (self.n_envs,) or not np.issubdtype(acts.dtype, np.integer):
            raise ValueError(f"actions must be an integer array of shape ({self.n_envs},)")
        if acts.size and (acts.min() < 0 or acts.max() >= N_ACTIONS):
            raise ValueError(f"actions must be in 0..{N_ACTIONS - 1}")
        acts = np.ascontiguousarray(acts, dtype=np.int64)
        n = self.n_envs
        out = kernels.Outputs(
            obs=self._obs,
            final_obs=np.empty((n, OBS_DIM), dtype=np.float32),
            reward=np.empty(n, dtype=np.float32),
            terminated=np.empty(n, dtype=np.bool_),
            truncated=np.empty(n, dtype=np.bool_),
            violation=np.empty(n, dtype=np.bool_),
            distance=np.empty(n),
            success=np.empty(n, dtype=np.bool_),
            lengths=np.empty(n, dtype=np.int64),
        )
        if self.parallel:
            kernels._step_parallel(acts, self._st, self._cfg, out, kernels._threads())
        else:
            kernels._step_serial(acts, self._st, self._cfg, out)
        info = BatchedStepInfo(out.violation, out.distance, out.success, out.final_obs, out.lengths)
        return self._obs.copy(), out.reward, out.terminated, out.truncated, info

    def controller_actions(self) -> np.ndarray:
        """(n,) int64: the directional controller's action for every env's current state."""
        out = np.empty(self.n_envs, dtype=np.int64)
        kernels._directional(self._st.q, self._st.tq, out)
        return out
