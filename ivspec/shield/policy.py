"""A shield around a policy: a Q-function's greedy choice, or a Gymnasium env's actions."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numpy as np

from ivspec.shield.monitor import Decision, Shield


class ShieldedPolicy:
    """``policy(obs) -> action``: a Q-function's greedy choice, corrected by a shield.

    ``dtype`` is the precision the network sees; the observation is cast to it once and
    that same value goes to the Q-function and to the shield.
    """

    def __init__(
        self, q_function: Callable[[np.ndarray], Any], shield: Shield, *, dtype: type = np.float32
    ) -> None:
        self.q_function = q_function
        self.shield = shield
        self.dtype = dtype
        self.reset_counts()

    def reset_counts(self) -> None:
        self.steps = 0
        """Calls so far."""
        self.interventions = 0
        """Calls where the shield changed the action (or could not make it safe)."""
        self.breaches = 0
        """Calls whose action the spec forbids at the observation (FALLBACK, UNSHIELDED)."""
        self.last: Decision | None = None

    def __call__(self, obs: np.ndarray) -> int:
        x = np.asarray(obs, dtype=self.dtype)
        decision = self.shield.decide(x, np.asarray(self.q_function(x)))
        self.steps += 1
        self.interventions += decision.intervened
        self.breaches += decision.breaks_spec
        self.last = decision
        return decision.action


@functools.cache
def _wrapper_class() -> type:
    import gymnasium as gym

    class ShieldWrapper(gym.Wrapper):
        """Corrects the actions passed to ``step`` with a shield, and counts interventions.

        ``q_function`` ranks substitutes (without it: the lowest-index candidate);
        ``to_input`` maps the env's observation to the network input (default: as is);
        ``dtype`` is the network's input precision. ``info["shield"]`` holds the proposed
        action, the one taken and the ``Kind`` of the decision.
        """

        def __init__(
            self,
            env: Any,
            shield: Shield,
            q_function: Callable | None = None,
            *,
            to_input: Callable | None = None,
            dtype: type = np.float32,
        ) -> None:
            super().__init__(env)
            self.shield = shield
            self.q_function = q_function
            self.to_input = to_input
            self.dtype = dtype
            self.steps = 0
            self.interventions = 0
            self.breaches = 0
            self._x: np.ndarray | None = None

        def _input(self, obs: Any) -> np.ndarray:
            x = obs if self.to_input is None else self.to_input(obs)
            return np.asarray(x, dtype=self.dtype)

        def reset(self, **kwargs: Any):
            obs, info = self.env.reset(**kwargs)
            self._x = self._input(obs)
            return obs, info

        def step(self, action: Any):
            if self._x is None:
                raise RuntimeError("call reset() before step()")
            q = None if self.q_function is None else np.asarray(self.q_function(self._x))
            decision = self.shield.correct(self._x, int(action), q)
            obs, reward, terminated, truncated, info = self.env.step(decision.action)
            self._x = self._input(obs)
            self.steps += 1
            self.interventions += decision.intervened
            self.breaches += decision.breaks_spec
            info = dict(info)
            info["shield"] = {
                "proposed": decision.proposed,
                "action": decision.action,
                "kind": decision.kind.value,
            }
            return obs, reward, terminated, truncated, info

    return ShieldWrapper


def __getattr__(name: str) -> Any:
    # ShieldWrapper subclasses gymnasium.Wrapper: built on first use, so that importing
    # this module does not import gymnasium (an optional dependency).
    if name == "ShieldWrapper":
        return _wrapper_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
