"""The runtime shield: forbids, at run time, the actions a measure run did not prove safe.

Layout (as ``ivspec/engine/``):

    monitor.py    Shield: masks, substitution, building from a Report or unsafe areas
    policy.py     ShieldedPolicy and the Gymnasium ShieldWrapper around a Shield
    index.py      BoxIndex: the k-d tree over labelled boxes that answers a lookup
    kernels.py    its numba kernels (the only module that imports numba)
    reference.py  their plain numpy twins, which the tests compare with them

The sub-areas come in as :class:`ivspec.report.areas.UnsafeAreas`. See ``docs/shield.md``.
"""

from ivspec.lazy import lazy_exports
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


# ShieldWrapper subclasses gymnasium.Wrapper: made on first use, so importing the shield does
# not import gymnasium
__getattr__, __dir__ = lazy_exports(__name__, {"ShieldWrapper": "ivspec.shield.policy"})
