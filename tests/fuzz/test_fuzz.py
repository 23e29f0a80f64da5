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
settings.register_profile(
    "fuzz-suite",
    max_examples=20,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=_QUIET,
)
settings.register_profile(
    "fuzz-long", max_examples=max(EXAMPLES, 1), deadline=None, suppress_health_check=_QUIET
)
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


def _make_test(name: str, strategy, suffix: str):
    @PROFILE
    @given(data=strategy)
    def test(data, fuzz_model, workdir):
        last = exercise(data, suffix, fuzz_model, workdir)[-1]
        if last.problems:
            raise failure(last.signature)(f"[{last.signature}] {report(last, data)}")

    test.__name__ = test.__qualname__ = f"test_fuzz_{name}"
    return test


for _name, (_strategy, _suffix) in S.ALL.items():
    globals()[f"test_fuzz_{_name}"] = _make_test(_name, _strategy, _suffix)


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
    return [name for name in a.keys() & b.keys() if {a[name], b[name]} == {"verified", "violated"}]


@settings(PROFILE, max_examples=max(PROFILE.max_examples // 3, 1))
@given(data=S.IVS_VALID)
def test_verdicts_agree_across_methods_modes_and_vnnlib_export(data, fuzz_model, workdir):
    """No property is VERIFIED one way and VIOLATED another: symbolic or interval bounds,
    decide or measure mode, the .ivs file or its VNN-LIB export (UNKNOWN agrees with both)."""
    path = workdir / "agree.ivs"
    path.write_bytes(data)
    runs = {
        "symbolic": [],
        "interval": ["--method", "interval"],
        "measure": ["--mode", "measure", "--max-subareas", "2000"],
    }
    verdicts = {}
    for label, extra in runs.items():
        out = workdir / f"{label}.json"
        outcome = run_cli(
            [
                "check",
                str(fuzz_model),
                str(path),
                "--timeout",
                "2",
                "--quiet",
                "--json",
                str(out),
                *extra,
            ]
        )
        assert not outcome.problems, report(outcome, data)
        if outcome.code == 3:
            return  # not a spec for this model
        verdicts[label] = _verdicts(out)
    exported = workdir / "exported"
    shutil.rmtree(exported, ignore_errors=True)
    export = run_cli(["export", str(path), "--vnnlib", str(exported), "--model", str(fuzz_model)])
    assert export.code == 0 and not export.problems, report(export, data)
    out = workdir / "vnnlib.json"
    outcome = run_cli(
        ["check", str(fuzz_model), str(exported), "--timeout", "2", "--quiet", "--json", str(out)]
    )
    assert outcome.code in (0, 1, 2) and not outcome.problems, report(outcome, data)
    by_stem = _verdicts(out)
    stems = [Path(line).stem for line in outcome_lines(export)]
    assert len(stems) == len(verdicts["symbolic"]), (export.out, verdicts)
    verdicts["vnnlib"] = {
        name: by_stem[stem] for name, stem in zip(verdicts["symbolic"], stems, strict=True)
    }
    for label, found in verdicts.items():
        bad = _contradictions(verdicts["symbolic"], found)
        assert not bad, f"{label} contradicts symbolic on {bad}: {verdicts}\n{data.decode()}"


# ---- soundness: a VERIFIED linear property holds on samples through onnxruntime ----------------

_BOUNDS = [
    (0.0, 1.0),
    (-1.0, 1.0),
    (-1e6, 1e6),
    (0.0, 1e-30),
    (-1e30, 1e30),
    (5.0, 5.0 + 1e-9),
    (-3.4e38, 3.4e38),
    (1e-300, 2e-300),
]
_COEFFS = [0.0, 1.0, -1.0, 0.5, 1e-300, -1e-300, 1e300, 3.4e38, -7.0, 1e-30]


def _raw_to_net(v, dom, img):
    if img is None:
        return v
    return img[0] + (v - dom[0]) * ((img[1] - img[0]) / (dom[1] - dom[0]))


@st.composite
def linear_cases(draw):
    """(spec text, network-unit input box, output map, atom) with extreme domains and scalings."""
    dom = draw(st.sampled_from(_BOUNDS))
    img = draw(st.sampled_from([None, (0.0, 1.0), (-1.0, 1.0), (0.0, 1e-6), (-5.0, 5.0)]))
    if dom[0] == dom[1] and img is not None:
        img = None
    out = draw(
        st.sampled_from(
            [
                None,
                ((0.0, 1.0), (-1.0, 1.0)),
                ((-1e6, 1e6), (0.0, 1.0)),
                ((0.0, 1e-300), (0.0, 1.0)),
                ((0.0, 1.0), (0.0, 1e-30)),
            ]
        )
    )
    a, b, c = (draw(st.sampled_from(_COEFFS)) for _ in range(3))
    op = draw(st.sampled_from(["<", "<=", ">", ">="]))
    scale = f" -> [{img[0]!r}, {img[1]!r}]" if img else ""
    outs = f" in [{out[0][0]!r}, {out[0][1]!r}] -> [{out[1][0]!r}, {out[1][1]!r}]" if out else ""
    text = (
        f"inputs x[3] in [{dom[0]!r}, {dom[1]!r}]{scale}\noutputs y[2]{outs}\n"
        f"property p: x0 >= {dom[0]!r} => {a!r}*y0 + {b!r}*y1 + {c!r} {op} 0\n"
    )
    lo, hi = sorted([_raw_to_net(dom[0], dom, img), _raw_to_net(dom[1], dom, img)])
    return text, (lo, hi), out, (a, b, c, op)


@settings(PROFILE, max_examples=PROFILE.max_examples * 2)
@given(case=linear_cases())
def test_verified_linear_property_holds_on_onnxruntime_samples(case, fuzz_model, workdir):
    """An independent oracle: sample the network-unit box (and its corners) through
    onnxruntime, map the outputs to raw units, evaluate the atom in float64 here."""
    import numpy as np
    import onnxruntime as ort

    text, (lo, hi), out, (a, b, c, op) = case
    path, result = workdir / "sound.ivs", workdir / "sound.json"
    path.write_text(text, encoding="utf-8")
    outcome = run_cli(
        ["check", str(fuzz_model), str(path), "--timeout", "2", "--quiet", "--json", str(result)]
    )
    assert not outcome.problems, report(outcome, text.encode())
    if outcome.code != 0:
        return
    rng = np.random.default_rng(0)  # the model's input is [1, 3]: one row per run
    x = rng.uniform(lo, hi, size=(2000, 3)) if hi > lo else np.full((1, 3), lo)
    corners = np.array(np.meshgrid(*[[lo, hi]] * 3)).reshape(3, -1).T
    x = np.vstack([x, corners]).astype(np.float32)
    session = ort.InferenceSession(str(fuzz_model), providers=["CPUExecutionProvider"])
    y = np.vstack([session.run(None, {"x": row[None]})[0] for row in x]).astype(np.float64)
    if out is not None:
        (r0, r1), (n0, n1) = out
        y = r0 + (y - n0) * ((r1 - r0) / (n1 - n0))
    with np.errstate(all="ignore"):
        value = a * y[:, 0] + b * y[:, 1] + c
    slack = 1e-9 * (abs(a) * np.abs(y[:, 0]) + abs(b) * np.abs(y[:, 1]) + abs(c))
    bad = {"<": value >= slack, "<=": value > slack, ">": value <= -slack, ">=": value < -slack}[
        op
    ] & np.isfinite(value)
    assert not bad.any(), f"VERIFIED, yet violated at {x[np.argmax(bad)]}\n{text}"
