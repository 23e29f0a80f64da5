"""The runtime shield: forbids, at run time, the actions a measure run did not prove safe.

Layout (as ``ivspec/engine/``):

    monitor.py    Shield: masks, substitution, building from a Report or unsafe areas
    policy.py     ShieldedPolicy and the Gymnasium ShieldWrapper around a Shield
    index.py      BoxIndex: the k-d tree over labelled boxes that answers a lookup
    kernels.py    its numba kernels (the only module that imports numba)
    reference.py  their plain numpy twins, which the tests compare with them

The sub-areas come in as :class:`ivspec.report.areas.UnsafeAreas`. See ``docs/shield.md``.
"""

from typing import Any

from ivspec.shield import policy
from ivspec.shield.index import BoxIndex
from ivspec.shield.monitor import BatchDecision, Decision, Kind, Shield
from ivspec.shield.policy import ShieldedPolicy

__all__ = [
    "BatchDecision",
    "BoxIndex",
    "Decision",
    "Kind",
    "Shield",
    "ShieldWrapper",
    "ShieldedPolicy",
]


def __getattr__(name: str) -> Any:
    # ShieldWrapper is made on first use: importing the shield does not import gymnasium
    if name == "ShieldWrapper":
        return policy.ShieldWrapper
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
