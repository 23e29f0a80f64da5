"""The paper's directional controller, and a fine approach for millimetre precision.

The directional controller turns the active joint with the largest remaining error
towards the target configuration (kept by the env in ``info["target_q_deg"]``), one
``step_deg`` at a time: it is a policy of its own and the action source of the trainer's
mixed exploration. Once the flange is within :data:`~constants.FINE_RADIUS` (2 cm), the
fine approach moves single joints with shrinking steps (greedy in the flange's distance to
the target) until it is within :data:`~constants.FINE_GOAL` (1 mm).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ivspec.envs.panda import kernels
from ivspec.envs.panda.constants import FINE_GOAL, FINE_RADIUS, N_ACTIVE, N_JOINTS
from ivspec.envs.panda.env import PandaReachEnv
from ivspec.envs.panda.kinematics import forward_kinematics


def _pair(q_deg: np.ndarray, target_q_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    q = np.asarray(q_deg, dtype=np.float64)
    t = np.asarray(target_q_deg, dtype=np.float64)
    if q.shape != t.shape or q.ndim == 0 or q.shape[-1] not in (N_ACTIVE, N_JOINTS):
        raise ValueError(
            f"joint angles and targets must have the same shape (..., 6 or 7), got "
            f"{q.shape} and {t.shape}"
        )
    return q, t


def directional_actions_numpy(q_deg: np.ndarray, target_q_deg: np.ndarray) -> np.ndarray:
    """The numpy reference of :func:`directional_actions`."""
    q, t = _pair(q_deg, target_q_deg)
    err = t[..., :N_ACTIVE] - q[..., :N_ACTIVE]
    joint = np.argmax(np.abs(err), axis=-1)
    sign = np.take_along_axis(err, joint[..., None], axis=-1)[..., 0]
    return (2 * joint + (sign < 0)).astype(np.int64)


def directional_actions(q_deg: np.ndarray, target_q_deg: np.ndarray) -> np.ndarray:
    """Directional actions ``(...,)`` int64 for joint angles and target configurations
    ``(..., 6 or 7)`` (any angle unit, the same for both): action ``2j`` if the joint ``j``
    with the largest ``|target - q|`` (the first on ties) must turn up, else ``2j + 1``."""
    q, t = _pair(q_deg, target_q_deg)
    batch = q.shape[:-1]
    qf = np.ascontiguousarray(q.reshape(-1, q.shape[-1]))
    tf = np.ascontiguousarray(t.reshape(-1, t.shape[-1]))
    out = np.empty(qf.shape[0], dtype=np.int64)
    kernels._directional(qf, tf, out)
    return out.reshape(batch)


def directional_action(q_deg: np.ndarray, target_q_deg: np.ndarray) -> int:
    """The directional controller's action for one configuration."""
    return int(directional_actions(np.asarray(q_deg)[None], np.asarray(target_q_deg)[None])[0])


class DirectionalController:
    """The directional controller as a policy ``(obs, info) -> action``.

    It reads ``info["q_deg"]`` and ``info["target_q_deg"]`` (given by
    :class:`PandaReachEnv` on every reset and step); the observation is not needed.
    """

    def __call__(self, obs: Any, info: dict[str, Any]) -> int:
        return directional_action(info["q_deg"], info["target_q_deg"])


StepResult = tuple[np.ndarray, float, bool, bool, dict[str, Any]]


def fine_approach(
    env: PandaReachEnv,
    *,
    goal: float = FINE_GOAL,
    start_step_deg: float | None = None,
    min_step_deg: float = 1e-6,
) -> StepResult | None:
    """Move the flange to within ``goal`` metres of the target with shrinking joint steps.

    Each env step turns the one joint (by ``±s`` degrees, clipped to the joint's limits)
    that brings the flange closest to the target; when no such move gets closer, ``s`` is
    halved (no step taken). Starts at ``s = start_step_deg`` (default: the env's
    ``step_deg / 2``) and stops when the flange is within ``goal``, when the episode ends,
    or when ``s < min_step_deg``. Returns the last step's result, or None if it took none.
    """
    base = env.unwrapped
    if not isinstance(base, PandaReachEnv):
        raise TypeError(f"fine_approach needs a PandaReachEnv, not {type(base).__name__}")
    p = base.params
    s = p.step_deg / 2 if start_step_deg is None else float(start_step_deg)
    target = base.target_position
    q = base.q_deg
    pos = np.empty(3)
    kernels._position_deg(q, pos)
    d = float(np.linalg.norm(pos - target))
    result: StepResult | None = None
    joints = np.repeat(np.arange(N_ACTIVE), 2)
    signs = np.tile([1.0, -1.0], N_ACTIVE)
    while d > goal and s >= min_step_deg:
        cand = np.repeat(q[None], 2 * N_ACTIVE, axis=0)
        moved = np.clip(q[joints] + signs * s, p.lo[joints], p.hi[joints])
        cand[np.arange(2 * N_ACTIVE), joints] = moved
        cpos, _ = forward_kinematics(np.radians(cand))
        cd = np.linalg.norm(cpos - target, axis=1)
        k = int(np.argmin(cd))
        if cd[k] >= d or moved[k] == q[joints[k]]:
            s /= 2
            continue
        result = base.step_joint(int(joints[k]), float(moved[k] - q[joints[k]]))
        q = base.q_deg
        d = result[4]["distance"]
        if result[2] or result[3]:
            break
    return result


@dataclass(frozen=True, slots=True)
class EpisodeResult:
    """One controller episode."""

    success: bool
    """Whether the env reported success (flange within its ``tolerance``)."""
    steps: int
    """Env steps taken."""
    final_distance: float
    """Flange-to-target distance at the end, metres."""
    limit_violations: int
    """Steps that hit a joint limit."""
    reached_fine: bool
    """Whether the flange came within the fine approach's radius."""
    fine_steps: int
    """Env steps taken by the fine approach."""


def run_controller_episode(
    env: PandaReachEnv,
    *,
    seed: int | None = None,
    fine: bool = False,
    fine_radius: float = FINE_RADIUS,
    fine_goal: float = FINE_GOAL,
) -> EpisodeResult:
    """Reset ``env`` and run the directional controller until the episode ends; with
    ``fine``, hand over to :func:`fine_approach` once within ``fine_radius``."""
    policy = DirectionalController()
    obs, info = env.reset(seed=seed)
    violations = 0
    fine_steps = 0
    reached = info["distance"] <= fine_radius
    done = False
    while not done:
        if fine and info["distance"] <= fine_radius:
            reached = True
            before = int(info["steps"])
            result = fine_approach(env, goal=fine_goal)
            if result is not None:
                obs, _, _, _, info = result
                violations += int(info["limit_violation"])
                fine_steps = int(info["steps"]) - before
            break
        obs, _, terminated, truncated, info = env.step(policy(obs, info))
        violations += int(info["limit_violation"])
        reached = reached or info["distance"] <= fine_radius
        done = terminated or truncated
    return EpisodeResult(
        success=bool(info["is_success"]),
        steps=int(info["steps"]),
        final_distance=float(info["distance"]),
        limit_violations=violations,
        reached_fine=bool(reached),
        fine_steps=fine_steps,
    )
