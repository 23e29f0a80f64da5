"""``ivspec.check``: a model and a spec in, a Report out."""

from __future__ import annotations

import dataclasses
import fnmatch
import os
from collections.abc import Sequence
from typing import Any

from ivspec.engine.options import CheckOptions
from ivspec.engine.result import Reason, Report
from ivspec.engine.verify import ProgressCallback, interrupted_result, verify
from ivspec.errors import Diagnostic, SpecError
from ivspec.network.network import Network
from ivspec.problem import Problem


def check(
    model: str | os.PathLike | Network,
    spec: Any,
    *,
    options: CheckOptions | None = None,
    progress: ProgressCallback | None = None,
    properties: Sequence[str] | None = None,
    **overrides: Any,
) -> Report:
    """Check every property of ``spec`` on ``model``; one result per property, in spec order.

    ``model``: an ONNX path or a :class:`Network`. ``spec``: a Problem or a list of them,
    or anything :func:`ivspec.lang.load_problems` reads (a ``.ivs``/``.vnnlib`` path,
    spec text, a parsed spec, a builder property). ``properties``: glob patterns
    (fnmatch) on property names; only matching properties run. ``overrides``:
    CheckOptions fields, applied over ``options`` (``check(m, s, timeout=5)``).
    ``progress`` gets a :class:`Progress` now and then; returning False stops the run,
    the current property and every later one then end UNKNOWN (INTERRUPTED).
    """
    options = options or CheckOptions()
    if overrides:
        names = {f.name for f in dataclasses.fields(CheckOptions)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise TypeError(f"unknown option(s) {', '.join(unknown)}; "
                            f"CheckOptions has {', '.join(sorted(names))}")
        options = dataclasses.replace(options, **overrides)
    network, model_path = _network(model)
    problems, spec_path = _problems(spec, network)
    if properties is not None:
        patterns = [properties] if isinstance(properties, str) else list(properties)
        problems = [p for p in problems if any(fnmatch.fnmatchcase(p.name, pat)
                                               for pat in patterns)]
    results = []
    stopped = False
    for i, problem in enumerate(problems):
        if stopped:
            results.append(interrupted_result(problem))
            continue
        result = verify(problem, network, options, progress=progress, index=i,
                        total=len(problems))
        results.append(result)
        stopped = result.reason is Reason.INTERRUPTED
    return Report(
        properties=tuple(results), model_sha256=network.sha256, model_path=model_path,
        spec_path=spec_path, options=options.as_dict(), load_seconds=network.load_seconds,
    )


def _network(model: Any) -> tuple[Network, str | None]:
    if isinstance(model, Network):
        return model, model.source
    from ivspec.network import load_network

    return load_network(model), os.fspath(model)


def _problems(spec: Any, network: Network) -> tuple[list[Problem], str | None]:
    if isinstance(spec, Problem):
        return [spec], None
    if isinstance(spec, (list, tuple)) and spec and all(isinstance(p, Problem) for p in spec):
        return list(spec), None
    if isinstance(spec, (list, tuple)) and not spec:
        raise SpecError(Diagnostic("E702", "no property to check"))
    from ivspec.lang import load_problems

    path = None
    if isinstance(spec, os.PathLike) or (isinstance(spec, str) and "\n" not in spec
                                         and os.path.exists(spec)):
        path = os.fspath(spec)
    return list(load_problems(spec, network.n_inputs, network.n_outputs)), path
