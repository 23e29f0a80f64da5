"""ivspec: a property language and a sound interval-bisection verifier for NN policies.

The public API. Names are imported on first use, so ``import ivspec`` stays cheap.
"""

from __future__ import annotations

from ivspec.lazy import lazy_exports

__version__ = "0.1.0"

_API = {
    # errors
    "IvspecError": "ivspec.errors",
    "SpecError": "ivspec.errors",
    "ModelError": "ivspec.errors",
    "Diagnostic": "ivspec.errors",
    # the contract between lang/ and engine/
    "Problem": "ivspec.problem",
    # the language
    "parse_spec": "ivspec.lang",
    "open_spec": "ivspec.lang",
    "lower": "ivspec.lang",
    "load_problems": "ivspec.lang",
    "open_problems": "ivspec.lang",
    "Spec": "ivspec.lang",
    "inputs": "ivspec.lang.build",
    "outputs": "ivspec.lang.build",
    "Property": "ivspec.lang.build",
    "argmax": "ivspec.lang.build",
    "argmin": "ivspec.lang.build",
    "any_of": "ivspec.lang.build",
    "all_of": "ivspec.lang.build",
    "build_spec": "ivspec.lang.build",
    # networks
    "load_network": "ivspec.network",
    "Network": "ivspec.network",
    # the engine
    "check": "ivspec.api",
    "iter_check": "ivspec.api",
    "CheckOptions": "ivspec.engine.options",
    "Verdict": "ivspec.engine.result",
    "Reason": "ivspec.engine.result",
    "Report": "ivspec.engine.result",
    "PropertyResult": "ivspec.engine.result",
    "Counterexample": "ivspec.engine.result",
    # the runtime shield
    "Shield": "ivspec.shield",
    "ShieldedPolicy": "ivspec.shield",
}

__all__ = sorted([*_API, "__version__"])


__getattr__, __dir__ = lazy_exports(__name__, _API)
