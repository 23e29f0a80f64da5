"""Fuzz the command line: every input ends in exit 0-3, no traceback, within time and memory.

Each drawn file goes through ``ivspec lint``, ``ivspec fmt`` and ``ivspec check`` (on a small
3-8-2 ReLU network) in-process (tests/fuzz/harness.py). The suite runs a few examples per
strategy, reproducibly (``derandomize``); ``IVSPEC_FUZZ_EXAMPLES=N`` (``make fuzz``) runs N per
strategy with fresh randomness. Each class of failure raises its own exception type, so that
hypothesis shrinks and reports every class it meets, not only the first.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.fuzz import strategies as S
from tests.fuzz.harness import build_model, exercise, report, run_cli

EXAMPLES = int(os.environ.get("IVSPEC_FUZZ_EXAMPLES", "0"))
_QUIET = [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much]
settings.register_profile("fuzz-suite", max_examples=20, deadline=None, derandomize=True,
                          database=None, suppress_health_check=_QUIET)
settings.register_profile("fuzz-long", max_examples=max(EXAMPLES, 1), deadline=None,
                          suppress_health_check=_QUIET)
PROFILE = settings.get_profile("fuzz-long" if EXAMPLES else "fuzz-suite")

_CLASSES: dict[str, type[AssertionError]] = {}


def failure(signature: str) -> type[AssertionError]:
    """One exception type per class of failure (hypothesis tells bugs apart by type)."""
    if signature not in _CLASSES:
        name = "Fuzz_" + re.sub(r"\W", "_", signature)
        _CLASSES[signature] = type(name, (AssertionError,), {})
    return _CLASSES[signature]


@pytest.fixture(scope="session")
def fuzz_model(tmp_path_factory) -> Path:
    return build_model(tmp_path_factory.mktemp("fuzz") / "model.onnx")


@pytest.fixture(scope="session")
def workdir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz-inputs")


def _make_test(strategy, suffix: str):
    @PROFILE
    @given(data=strategy)
    def test(data, fuzz_model, workdir):
        last = exercise(data, suffix, fuzz_model, workdir)[-1]
        if last.problems:
            raise failure(last.signature)(f"[{last.signature}] {report(last, data)}")

    return test


for _name, (_strategy, _suffix) in S.ALL.items():
    globals()[f"test_fuzz_{_name}"] = _make_test(_strategy, _suffix)


def _codes(text: str) -> list[str]:
    return sorted(re.findall(r"(?:error|warning)\[([A-Z]\d+)\]", text))


def _fmt_keeps_the_meaning(data: bytes, workdir: Path, clean_only: bool) -> None:
    path = workdir / "source.ivs"
    path.write_bytes(data)
    lint = run_cli(["lint", str(path)])
    if clean_only and lint.code != 0:
        return
    fmt = run_cli(["fmt", str(path)])
    assert not fmt.problems, report(fmt, data)
    if fmt.code != 0:
        assert not clean_only, report(fmt, data)
        return
    formatted = workdir / "formatted.ivs"
    formatted.write_text(fmt.out, encoding="utf-8")
    again = run_cli(["lint", str(formatted)])
    assert (again.code, _codes(again.err)) == (lint.code, _codes(lint.err)), (fmt.out, again.err)
    check = run_cli(["fmt", "--check", str(formatted)])
    assert check.code == 0, (fmt.out, check.out, check.err)
    assert run_cli(["fmt", str(formatted)]).out == fmt.out


@PROFILE
@given(data=S.IVS_VALID)
def test_fmt_output_lints_the_same_and_is_a_fixed_point(data, workdir):
    """A spec that lints clean: fmt's output lints the same (exit, codes) and is canonical."""
    _fmt_keeps_the_meaning(data, workdir, clean_only=True)


@PROFILE
@given(data=st.one_of(S.IVS_MUTATED, S.IVS_EDGE, S.IVS_DEEP, S.RANDOM_BYTES))
def test_whatever_fmt_accepts_it_formats_without_changing_the_diagnostics(data, workdir):
    """Any input fmt accepts (even one lint rejects): the output lints with the same exit and
    codes, and is a fixed point. Comments with odd line breaks, Unicode and deep nesting."""
    _fmt_keeps_the_meaning(data, workdir, clean_only=False)


def _verdicts(path: Path) -> dict[str, str]:
    report = json.loads(path.read_text(encoding="utf-8"))
    return {p["name"].split("::")[-1]: p["verdict"] for p in report["properties"]}


def outcome_lines(export) -> list[str]:
    """The paths ``ivspec export`` printed, one per property, in order."""
    return [line for line in export.out.splitlines() if line.endswith(".vnnlib")]


def _contradictions(a: dict[str, str], b: dict[str, str]) -> list[str]:
    return [name for name in a.keys() & b.keys()
            if {a[name], b[name]} == {"verified", "violated"}]


@settings(PROFILE, max_examples=max(PROFILE.max_examples // 3, 1))
@given(data=S.IVS_VALID)
def test_verdicts_agree_across_methods_modes_and_vnnlib_export(data, fuzz_model, workdir):
    """No property is VERIFIED one way and VIOLATED another: symbolic or interval bounds,
    decide or measure mode, the .ivs file or its VNN-LIB export (UNKNOWN agrees with both)."""
    path = workdir / "agree.ivs"
    path.write_bytes(data)
    runs = {"symbolic": [], "interval": ["--method", "interval"],
            "measure": ["--mode", "measure", "--max-subareas", "2000"]}
    verdicts = {}
    for label, extra in runs.items():
        out = workdir / f"{label}.json"
        outcome = run_cli(["check", str(fuzz_model), str(path), "--timeout", "2", "--quiet",
                           "--json", str(out), *extra])
        assert not outcome.problems, report(outcome, data)
        if outcome.code == 3:
            return  # not a spec for this model
        verdicts[label] = _verdicts(out)
    exported = workdir / "exported"
    shutil.rmtree(exported, ignore_errors=True)
    export = run_cli(["export", str(path), "--vnnlib", str(exported), "--model", str(fuzz_model)])
    assert export.code == 0 and not export.problems, report(export, data)
    out = workdir / "vnnlib.json"
    outcome = run_cli(["check", str(fuzz_model), str(exported), "--timeout", "2", "--quiet",
                       "--json", str(out)])
    assert outcome.code in (0, 1, 2) and not outcome.problems, report(outcome, data)
    by_stem = _verdicts(out)
    stems = [Path(line).stem for line in outcome_lines(export)]
    assert len(stems) == len(verdicts["symbolic"]), (export.out, verdicts)
    verdicts["vnnlib"] = {name: by_stem[stem] for name, stem in zip(verdicts["symbolic"], stems,
                                                                   strict=True)}
    for label, found in verdicts.items():
        bad = _contradictions(verdicts["symbolic"], found)
        assert not bad, f"{label} contradicts symbolic on {bad}: {verdicts}\n{data.decode()}"
