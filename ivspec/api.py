"""The Python API: ``iter_check`` streams a model's property results, ``check`` collects them.

``iter_check(model, spec)`` yields each property's :class:`PropertyResult` as it ends, in
spec order; ``check(model, spec)`` is the same stream collected into a :class:`Report`.
The command line renders that stream (``ivspec check``).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

from ivspec.engine.options import CheckOptions
from ivspec.engine.result import PropertyResult, Reason, Report
from ivspec.engine.verify import ProgressCallback, interrupted_result, verify
from ivspec.errors import Diagnostic, SpecError
from ivspec.network.network import Network
from ivspec.problem import Problem

StopCallback = Callable[[], bool]


@dataclasses.dataclass(frozen=True)
class _Run:
    """What a check is about, loaded: the network, the selected problems, the options."""

    network: Network
    problems: tuple[Problem, ...]
    options: CheckOptions
    model_path: str | None
    spec_path: str | None


def iter_check(
    model: str | os.PathLike | Network,
    spec: Any,
    *,
    options: CheckOptions | None = None,
    progress: ProgressCallback | None = None,
    properties: str | Sequence[str] | None = None,
    stop: StopCallback | None = None,
    **overrides: Any,
) -> Iterator[PropertyResult]:
    """Check every property of ``spec`` on ``model``, yielding each result as its property
    ends, in spec order.

    ``model``: an ONNX path or a :class:`Network`. ``spec``: a spec file's path (``.ivs``
    or ``.vnnlib``, see :func:`ivspec.lang.open_problems`), a Problem or a list of them, a
    parsed Spec, or builder properties (see :func:`ivspec.lang.load_problems`; spec text:
    ``ivspec.parse_spec(text)``). ``properties``: fnmatch patterns on property names, only
    matching properties run (see :func:`ivspec.selection.select`; E903 when one matches
    nothing). ``overrides``: CheckOptions fields, applied over ``options``
    (``iter_check(m, s, timeout=5)``).

    The run stops when ``progress`` (called with a :class:`Progress` now and then) returns
    False, or when ``stop`` (asked before each property) returns True: the property being
    checked ends UNKNOWN (INTERRUPTED) with what was decided, and every later one is
    yielded not run (:func:`ivspec.engine.verify.interrupted_result`). The model and the
    spec are loaded by the call itself, so their errors come before the first result.
    """
    run = _prepare(model, spec, options, overrides, properties)
    return _results(run, progress, stop)


def check(
    model: str | os.PathLike | Network,
    spec: Any,
    *,
    options: CheckOptions | None = None,
    progress: ProgressCallback | None = None,
    properties: str | Sequence[str] | None = None,
    stop: StopCallback | None = None,
    **overrides: Any,
) -> Report:
    """:func:`iter_check`'s results collected into a Report: one result per property, in
    spec order."""
    run = _prepare(model, spec, options, overrides, properties)
    return collect(
        _results(run, progress, stop),
        run.network,
        run.options,
        model_path=run.model_path,
        spec_path=run.spec_path,
    )


def collect(
    results: Iterable[PropertyResult],
    network: Network,
    options: CheckOptions,
    *,
    model_path: str | None = None,
    spec_path: str | None = None,
) -> Report:
    """A stream's results (checked on ``network`` under ``options``) as a Report."""
    return Report(
        properties=tuple(results),
        model_sha256=network.sha256,
        model_path=model_path,
        spec_path=spec_path,
        options=options.as_dict(),
        load_seconds=network.load_seconds,
    )


def _results(
    run: _Run, progress: ProgressCallback | None, stop: StopCallback | None
) -> Iterator[PropertyResult]:
    stopped = False
    total = len(run.problems)
    for i, problem in enumerate(run.problems):
        stopped = stopped or (stop is not None and bool(stop()))
        if stopped:
            yield interrupted_result(problem)
            continue
        result = verify(problem, run.network, run.options, progress=progress, index=i, total=total)
        stopped = result.reason is Reason.INTERRUPTED
        yield result


def _prepare(
    model: Any,
    spec: Any,
    options: CheckOptions | None,
    overrides: dict,
    properties: str | Sequence[str] | None,
) -> _Run:
    options = options or CheckOptions()
    if overrides:
        names = {f.name for f in dataclasses.fields(CheckOptions)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise TypeError(
                f"unknown option(s) {', '.join(unknown)}; "
                f"CheckOptions has {', '.join(sorted(names))}"
            )
        options = dataclasses.replace(options, **overrides)
    network, model_path = _network(model)
    problems, spec_path = _problems(spec, network)
    if properties is not None:
        from ivspec.selection import select

        (problems,) = select([(spec_path or "<spec>", problems)], properties)
    if network.head is not None:  # M008 before any property runs (spec text: at the atom)
        from ivspec.engine.heads import check_problems

        check_problems(network.head, network.n_outputs, problems)
    return _Run(network, tuple(problems), options, model_path, spec_path)


def _network(model: Any) -> tuple[Network, str | None]:
    if isinstance(model, Network):
        return model, model.source
    from ivspec.network import load_network

    return load_network(model), os.fspath(model)


def _problems(spec: Any, network: Network) -> tuple[list[Problem], str | None]:
    """The problems of ``spec`` for the network's sizes (and its head: M008 at the atom),
    and the spec's path if a file."""
    from ivspec.lang import load_problems, open_problems

    sizes = (network.n_inputs, network.n_outputs)
    match spec:
        case Problem():
            return [spec], None
        case str() | os.PathLike():
            path = os.fspath(spec)
            return list(open_problems(path, *sizes, head=network.head)), path
        case []:
            raise SpecError(Diagnostic("E702", "no property to check"))
        case [Problem(), *_] if all(isinstance(p, Problem) for p in spec):
            return list(spec), None
    return list(load_problems(spec, *sizes, head=network.head)), None
