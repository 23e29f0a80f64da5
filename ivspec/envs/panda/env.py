"""PandaReachEnv: the Franka Panda reaching task of the paper, as a Gymnasium environment."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ivspec.envs.panda import kernels
from ivspec.envs.panda.constants import (
    DEFAULT_MAX_STEPS,
    DEFAULT_STEP_DEG,
    DEFAULT_TOLERANCE,
    MAX_TARGET_TRIES,
    N_ACTIONS,
    N_ACTIVE,
    OBS_DIM,
    WORKSPACE_HIGH,
    WORKSPACE_LOW,
    joint_limits_deg,
)


@dataclass(frozen=True)
class EnvParams:
    """The validated arguments of :class:`PandaReachEnv`, shared with the batched twin."""

    tolerance: float = DEFAULT_TOLERANCE
    """Success radius around the target, metres."""
    step_deg: float = DEFAULT_STEP_DEG
    """The joint step ω of every action, degrees."""
    start: str = "random"
    """"random" (joints uniform within the limits) or "zero" (the middle of each range)."""
    limits: str = "paper"
    """"paper" (±120° on joints 1-6) or "franka" (each joint's real range)."""
    max_steps: int = DEFAULT_MAX_STEPS
    """Time limit in steps; the last step is rewarded -1 unless it succeeds."""
    terminate_on_limit: bool = False
    """End the episode (reward -1) on a limit violation instead of only flagging it."""
    lo: np.ndarray = field(init=False, repr=False)
    """Lower joint limits (7,), degrees (derived)."""
    hi: np.ndarray = field(init=False, repr=False)
    """Upper joint limits (7,), degrees (derived)."""
    span: np.ndarray = field(init=False, repr=False)
    """``hi - lo`` (derived)."""
    start_deg: np.ndarray = field(init=False, repr=False)
    """The "zero" start, the middle of each range (derived)."""
    box_lo: np.ndarray = field(init=False, repr=False)
    """Workspace box low corner (3,), metres (derived)."""
    box_span: np.ndarray = field(init=False, repr=False)
    """Workspace box size (3,), metres (derived)."""

    def __post_init__(self) -> None:
        tol, step, steps = self.tolerance, self.step_deg, self.max_steps
        if isinstance(tol, bool) or not isinstance(tol, (int, float, np.number)):
            raise ValueError(f"tolerance must be a positive number of metres, not {tol!r}")
        if not (np.isfinite(tol) and tol > 0):
            raise ValueError(f"tolerance must be a positive number of metres, not {tol!r}")
        if isinstance(step, bool) or not isinstance(step, (int, float, np.number)):
            raise ValueError(f"step_deg must be a positive number of degrees, not {step!r}")
        if not (np.isfinite(step) and step > 0):
            raise ValueError(f"step_deg must be a positive number of degrees, not {step!r}")
        if self.start not in ("random", "zero"):
            raise ValueError(f"start must be 'random' or 'zero', not {self.start!r}")
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
            raise ValueError(f"max_steps must be a positive integer, not {steps!r}")
        low, high = joint_limits_deg(self.limits)
        lo, hi = np.array(low), np.array(high)
        box_lo = np.array(WORKSPACE_LOW)
        derived = {
            "tolerance": float(tol),
            "step_deg": float(step),
            "max_steps": int(steps),
            "terminate_on_limit": bool(self.terminate_on_limit),
            "lo": lo,
            "hi": hi,
            "span": hi - lo,
            "start_deg": lo + 0.5 * (hi - lo),
            "box_lo": box_lo,
            "box_span": np.array(WORKSPACE_HIGH) - box_lo,
        }
        for name, value in derived.items():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
            object.__setattr__(self, name, value)


class PandaReachEnv(gym.Env):
    """
    ## Description

    A 7-DOF Franka Emika Panda arm moves one joint at a time until its flange reaches a
    target point, as in the case study of Corsi et al., "Formal Verification for Safe Deep
    Reinforcement Learning in Trajectory Generation" (IRC 2020). Kinematics are Franka's
    modified (Craig) DH table (:data:`ivspec.envs.panda.constants.PANDA_DH`); joints 1-6
    move, joint 7 is held at 0 (it cannot move the flange position).

    ## Action Space

    ``Discrete(12)``: action ``2j`` turns joint ``j`` (0-based, 0..5) by ``+step_deg``
    towards its upper limit (normalised 1), action ``2j + 1`` by ``-step_deg`` towards
    its lower limit (normalised 0). An action that would pass a limit leaves the joint
    *at* the limit and sets ``info["limit_violation"]``.

    ## Observation Space

    ``Box(0, 1, (9,), float32)``:

    | Num | Observation | Raw range (``limits="paper"``) | Normalised |
    |-----|-------------|--------------------------------|------------|
    | 0-5 | angle of joint 1-6 | [-120°, 120°] (``"franka"``: each joint's real range) | [0, 1] |
    | 6   | target x | [-0.8523, 0.8523] m | [0, 1] |
    | 7   | target y | [-0.8523, 0.8523] m | [0, 1] |
    | 8   | target z | [-0.4226, 1.1853] m | [0, 1] |

    The target box is :data:`~ivspec.envs.panda.constants.WORKSPACE_LOW` ..
    ``WORKSPACE_HIGH`` in both limit modes (target coordinates are clipped to it).

    ## Rewards

    Sparse: +1 on the step that brings the flange within ``tolerance`` of the target,
    -1 on the last step of the time limit (and on a limit violation when
    ``terminate_on_limit``), 0 otherwise. ``info`` carries ``distance`` (m),
    ``is_success``, ``limit_violation``, the joint angles ``q_deg`` (7,) and the target's
    configuration ``target_q_deg`` (7,) in degrees, and ``steps``.

    ## Starting State

    ``start="random"``: joints 1-6 uniform within the limits; ``start="zero"``: the middle
    of each range (all zero with the paper's limits). The target is the flange position of
    a configuration drawn uniformly within the limits (so always reachable), redrawn (up to
    32 times) while it lies within ``tolerance`` of the start.

    ## Episode End

    Terminated when the flange is within ``tolerance`` of the target (or on a limit
    violation when ``terminate_on_limit``); truncated after ``max_steps`` steps, counted by
    the env itself (it is registered with ``max_episode_steps=None``).

    ## Arguments

    | Argument | Default | Meaning |
    |----------|---------|---------|
    | ``tolerance`` | 0.05 | success radius, metres |
    | ``step_deg`` | 2.0 | the joint step ω, degrees |
    | ``start`` | "random" | "random" or "zero" (middle of each range) |
    | ``limits`` | "paper" | "paper" (±120° on joints 1-6) or "franka" (real ranges) |
    | ``max_steps`` | 300 | time limit, steps |
    | ``terminate_on_limit`` | False | end the episode on a limit violation |
    | ``render_mode`` | None | None or "rgb_array" (matplotlib) |

    ``gymnasium.make("ivspec/PandaReach-v0", tolerance=0.02)`` after ``import ivspec.envs``.

    ## Version History

    * v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        tolerance: float = DEFAULT_TOLERANCE,
        step_deg: float = DEFAULT_STEP_DEG,
        start: str = "random",
        limits: str = "paper",
        max_steps: int = DEFAULT_MAX_STEPS,
        terminate_on_limit: bool = False,
        render_mode: str | None = None,
    ) -> None:
        self.params = EnvParams(tolerance, step_deg, start, limits, max_steps, terminate_on_limit)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', not {render_mode!r}")
        self.render_mode = render_mode
        self.observation_space = spaces.Box(0.0, 1.0, shape=(OBS_DIM,), dtype=np.float32)
        self.action_space = spaces.Discrete(N_ACTIONS)
        self._q = self.params.start_deg.copy()
        self._target_q = self.params.start_deg.copy()
        self._target_pos = np.zeros(3)
        self._obs = np.zeros(OBS_DIM, dtype=np.float32)
        self._distance = 0.0
        self._steps = 0
        self._trail: list[np.ndarray] = []

    # --- state, read-only views -----------------------------------------------------------

    @property
    def q_deg(self) -> np.ndarray:
        """Current joint angles (7,), degrees (a copy)."""
        return self._q.copy()

    @property
    def target_q_deg(self) -> np.ndarray:
        """The target's joint configuration (7,), degrees (a copy)."""
        return self._target_q.copy()

    @property
    def target_position(self) -> np.ndarray:
        """The target point (3,), metres (a copy)."""
        return self._target_pos.copy()

    @property
    def steps(self) -> int:
        """Steps taken in this episode."""
        return self._steps

    # --- Gymnasium API ---------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        p = self.params
        rng = self.np_random
        self._q = p.start_deg.copy()
        if p.start == "random":
            self._q[:N_ACTIVE] = p.lo[:N_ACTIVE] + p.span[:N_ACTIVE] * rng.random(N_ACTIVE)
        self._target_q = p.start_deg.copy()
        for _ in range(MAX_TARGET_TRIES):
            self._target_q[:N_ACTIVE] = p.lo[:N_ACTIVE] + p.span[:N_ACTIVE] * rng.random(N_ACTIVE)
            if kernels._target_distance(self._q, self._target_q, self._target_pos) > p.tolerance:
                break
        self._steps = 0
        self._distance = kernels._observe(
            self._q, self._target_pos, p.lo, p.span, p.box_lo, p.box_span, self._obs
        )
        self._trail = [self._flange()]
        return self._obs.copy(), self._info(False)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = int(action)
        if not 0 <= a < N_ACTIONS:
            raise ValueError(f"action must be in 0..{N_ACTIONS - 1}, not {action!r}")
        delta = self.params.step_deg if a % 2 == 0 else -self.params.step_deg
        return self._move(a // 2, delta)

    def step_joint(
        self, joint: int, delta_deg: float
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Turn active joint ``joint`` (0..5) by ``delta_deg`` degrees: one env step with the
        same limits, flags, rewards and time limit as :meth:`step` (for the fine approach)."""
        j = int(joint)
        if not 0 <= j < N_ACTIVE:
            raise ValueError(f"joint must be in 0..{N_ACTIVE - 1}, not {joint!r}")
        if not np.isfinite(delta_deg):
            raise ValueError(f"delta_deg must be finite, not {delta_deg!r}")
        return self._move(j, float(delta_deg))

    def _move(self, j: int, delta: float) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        p = self.params
        new = self._q[j] + delta
        violated = False
        if new > p.hi[j]:
            new = p.hi[j]
            violated = True
        elif new < p.lo[j]:
            new = p.lo[j]
            violated = True
        self._q[j] = new
        self._steps += 1
        self._distance = kernels._observe(
            self._q, self._target_pos, p.lo, p.span, p.box_lo, p.box_span, self._obs
        )
        success = self._distance <= p.tolerance
        terminated = success or (p.terminate_on_limit and violated)
        truncated = (not terminated) and self._steps >= p.max_steps
        reward = 1.0 if success else (-1.0 if terminated or truncated else 0.0)
        if self.render_mode is not None:
            self._trail.append(self._flange())
        return self._obs.copy(), reward, terminated, truncated, self._info(violated)

    def _info(self, violated: bool) -> dict[str, Any]:
        return {
            "distance": self._distance,
            "is_success": self._distance <= self.params.tolerance,
            "limit_violation": violated,
            "q_deg": self._q.copy(),
            "target_q_deg": self._target_q.copy(),
            "steps": self._steps,
        }

    def _flange(self) -> np.ndarray:
        out = np.empty(3)
        kernels._position_deg(self._q, out)
        return out

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        from ivspec.envs.panda.render import render_rgb

        return render_rgb(self._q, self._target_pos, np.array(self._trail))
