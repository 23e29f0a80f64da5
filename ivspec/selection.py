"""Which properties a run checks: names qualified where specs share them, and patterns.

A name two specs share is qualified with its spec's short name, ``a.ivs::p``, in every one
of them; a pattern (an fnmatch glob) matches a qualified name as a whole or by its bare
``p``. A pattern that matches nothing is an error (E903): it is a typo more often than not.
"""

from __future__ import annotations

import fnmatch
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from ivspec.errors import Diagnostic, IvspecError
from ivspec.problem import Problem

QUALIFIER = "::"
"""Joins a spec file and a property name (``a.ivs::p``) when two files define ``p``."""


def short_names(paths: Sequence[str]) -> list[str]:
    """The shortest tails of the paths that tell them apart: ``a.ivs`` and ``b.ivs`` for
    ``/ci/specs/a.ivs`` and ``/ci/specs/b.ivs``, ``x/p.ivs`` and ``y/p.ivs`` for two
    ``p.ivs`` in folders ``x`` and ``y``."""
    parts = [Path(p).parts or (p,) for p in paths]
    for k in range(1, max((len(p) for p in parts), default=0) + 1):
        tails = [str(Path(*p[-k:])) for p in parts]
        if len(set(tails)) == len(tails):
            return tails
    return list(paths)


def qualify(loaded: Sequence[tuple[str, Sequence[Problem]]]) -> list[list[Problem]]:
    """The problems of each (spec name, problems), a name two specs share qualified with
    its spec's short name (:func:`short_names`) as ``a.ivs::p`` in every one of them;
    other names stay as they are."""
    labels = short_names([spec for spec, _ in loaded])
    count: dict[str, int] = {}
    for _, problems in loaded:
        for name in {p.name for p in problems}:
            count[name] = count.get(name, 0) + 1
    return [
        [
            replace(p, name=f"{label}{QUALIFIER}{p.name}") if count[p.name] > 1 else p
            for p in problems
        ]
        for label, (_, problems) in zip(labels, loaded, strict=True)
    ]


def _matches(name: str, bare: str, pattern: str) -> bool:
    return fnmatch.fnmatchcase(name, pattern) or fnmatch.fnmatchcase(bare, pattern)


def select(
    loaded: Sequence[tuple[str, Sequence[Problem]]], patterns: str | Sequence[str] | None
) -> list[list[Problem]]:
    """The problems of each (spec name, problems) that ``patterns`` match, qualified
    (:func:`qualify`); every problem when ``patterns`` is None. E903 when a pattern
    matches no property."""
    if isinstance(patterns, str):
        patterns = [patterns]
    qualified = qualify(loaded)
    used = {pattern: False for pattern in patterns or ()}
    names: list[str] = []
    kept: list[list[Problem]] = []
    for (_, bare), renamed in zip(loaded, qualified, strict=True):
        kept.append([])
        for problem, original in zip(renamed, bare, strict=True):
            names.append(problem.name)
            hits = [p for p in used if _matches(problem.name, original.name, p)]
            for p in hits:
                used[p] = True
            if patterns is None or hits:
                kept[-1].append(problem)
    unmatched = [p for p, hit in used.items() if not hit]
    if unmatched:
        shown = ", ".join(names[:20]) + (", ..." if len(names) > 20 else "")
        raise IvspecError(
            Diagnostic(
                "E903",
                f"no property matches {', '.join(repr(p) for p in unmatched)}",
                help=f"properties in the given specs: {shown or 'none'}",
            )
        )
    return kept
