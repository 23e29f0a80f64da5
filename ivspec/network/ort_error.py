"""How far onnxruntime's Tanh, Sigmoid and Exp are from the true functions.

onnxruntime computes these ops with vectorised approximations (MLAS kernels it picks
at start-up from the CPU's features) that are not correctly rounded. The bounders
widen their images by ``error_bound(op, dtype)``: the error measured by
``bench/ort_activation_error.py`` (every float32 input; a sample in float64) times
``ACTIVATION_MARGIN``. The measurement holds for the onnxruntime versions and CPU
features in ``MEASURED_ON`` only; ``check_runtime()`` says when the running ones
differ. docs/soundness.md ("Activations onnxruntime approximates") has the method
and the numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FEATURES = ("avx", "avx2", "fma", "avx512f")
"""The CPU flags (as /proc/cpuinfo spells them) that choose onnxruntime's kernels for
these ops: MLAS takes its FMA3 Tanh/Logistic kernels with AVX2 and FMA, its AVX-512
exp kernel with AVX512F, and plain SSE code otherwise."""


@dataclass(frozen=True)
class Setup:
    """One onnxruntime build on one kind of CPU that the errors were measured on."""

    onnxruntime: str
    """``onnxruntime.__version__``."""
    cpu_features: frozenset[str]
    """The flags of ``FEATURES`` the CPU has."""
    cpu: str
    """The CPU model, for the record (not compared)."""


@dataclass(frozen=True)
class Measured:
    """The largest error of one op in one precision, over every setup of ``MEASURED_ON``.

    The error at ``x`` is ``|ort(x) - f(x)|``, ``f`` the exact function; in ulps it
    is divided by ``ulp_at(f(x))``. Each maximum alone bounds every input's error.
    """

    ulps: float
    """Largest error in ulps of the exact value (rounded up)."""
    ulps_at: float
    """An input where it occurs."""
    absolute: float
    """Largest absolute error (rounded up)."""
    absolute_at: float
    """An input where it occurs."""
    exhaustive: bool
    """Every input of the precision (except NaNs) was swept, not a sample."""


MEASURED_ON = (
    Setup("1.32.0", frozenset({"avx", "avx2", "fma", "avx512f"}), "AMD EPYC (family 26)"),
)
"""Where ``MEASURED`` was established; ``bench/ort_activation_error.py --write`` prints
the values for a new setup (append it and take the larger numbers)."""

MEASURED: dict[tuple[str, str], Measured] = {
    ("Tanh", "float32"): Measured(104.0, 1.9562956130665327e-38, 3.26e-07, 8.475540161132812, True),
    ("Sigmoid", "float32"): Measured(
        7.23e7, -17.691364288330078, 1.78e-07, 15.93478775024414, True
    ),
    ("Exp", "float32"): Measured(0.866, -5.878474235534668, 1.51e31, 88.39439392089844, True),
    ("Tanh", "float64"): Measured(8.39, 14.883884399905979, 9.32e-16, 14.883884399905979, False),
    ("Sigmoid", "float64"): Measured(
        9.01e15, -38.81624248623598, 1.67e-16, 13.712651168616219, False
    ),
    ("Exp", "float64"): Measured(1.71, 0.3631836050784739, 1.38e292, 709.6058219725892, False),
}
"""(op, dtype name) -> its measured error. Tanh's worst ulps are at and below 2^-126,
where its results are off by about a hundred subnormal steps (1.5e-43); above 2^-120
probes find at most 6 ulps. Sigmoid is accurate in absolute terms only: below x = -9 its error is
a large relative one, its outputs below -15 are multiples of 2^-25 (0 included): use
its absolute bound. Exp's absolute error grows with its value: use its ulps."""

_SUPREMUM = {"Tanh": 1.0, "Sigmoid": 1.0}
"""The largest |f(x)| per op (Exp: the largest finite value of the precision)."""


@dataclass(frozen=True)
class Margin:
    """How far above the measured error the bounds stay."""

    factor: float
    """The measured error (ulps and absolute) is multiplied by this ..."""
    extra_ulps: float
    """... and this many ulps are added (absolute: ulps of the op's largest |f(x)|)."""


ACTIVATION_MARGIN = Margin(factor=2.0, extra_ulps=2.0)
"""The float32 sweep is exhaustive, so on a measured setup the maximum *is* the error
bound, and the float64 reference it was measured against is off by less than 1e-7
float32 ulps. The margin is for what the sweep did not see: the same kernel reached
another way (a masked tail, another thread split, a fused Gemm) or a rebuild of the
same version whose instruction order differs, each of which can move every rounding
step of the approximation. Twice the error plus two ulps costs the bounds about
1e-6 relative. It does not make an unmeasured setup safe: ``check_runtime`` and
tests/network/test_ort_error.py are for that."""


def ulp_at(value, dtype=np.float32) -> np.ndarray:
    """The spacing of ``dtype`` numbers in the binade of each real ``value`` (float64).

    ``2^(e - p + 1)`` for ``2^e <= |value| < 2^(e+1)`` (``p`` the precision's
    significand bits); the subnormal spacing ``2^(emin - p + 1)`` at 0 and below the
    normal range, the top binade's past the largest finite number, infinite for
    non-finite ``value``. A correctly rounded result is within 0.5 of it.
    """
    info = np.finfo(dtype)
    v = np.abs(np.asarray(value))
    mantissa, exponent = np.frexp(v)  # v = mantissa * 2^exponent, 0.5 <= mantissa < 1
    binade = np.clip(exponent - 1, info.minexp, info.maxexp - 1)
    binade = np.where(mantissa == 0, info.minexp, binade)
    return np.where(np.isfinite(v), np.ldexp(1.0, binade - info.nmant), np.inf)


def error_bound(op: str, dtype=np.float32) -> tuple[float, float]:
    """``(ulps, absolute)``, margin included: for every input ``x`` of ``dtype``,
    ``|ort(x) - f(x)| <= min(ulps * ulp_at(f(x), dtype), absolute)``."""
    name = np.dtype(dtype).name
    measured = MEASURED.get((op, name))
    if measured is None:
        raise KeyError(f"no recorded onnxruntime error bound for {op} in {name}")
    supremum = _SUPREMUM.get(op, float(np.finfo(dtype).max))
    m = ACTIVATION_MARGIN
    ulps = m.factor * measured.ulps + m.extra_ulps
    absolute = m.factor * measured.absolute + m.extra_ulps * float(ulp_at(supremum, dtype))
    return ulps, absolute


def cpu_features() -> frozenset[str] | None:
    """The flags of ``FEATURES`` this CPU has, from /proc/cpuinfo; None where unreadable."""
    try:
        with open("/proc/cpuinfo") as info:
            for line in info:
                if line.startswith("flags"):
                    return frozenset(FEATURES) & frozenset(line.split(":", 1)[1].split())
    except OSError:
        pass
    return None


def check_runtime(version: str | None = None, features: frozenset[str] | None = None) -> str | None:
    """A warning when the running onnxruntime (``version``) or the CPU (``features``)
    is not a setup of ``MEASURED_ON``; None when it is. Defaults: the running ones."""
    if version is None:
        import onnxruntime

        version = onnxruntime.__version__
    if features is None:
        features = cpu_features()
    if any(s.onnxruntime == version and s.cpu_features == features for s in MEASURED_ON):
        return None
    running = "unknown CPU features" if features is None else _features(features)
    measured = "; ".join(f"{s.onnxruntime} with {_features(s.cpu_features)}" for s in MEASURED_ON)
    return (
        f"onnxruntime {version} with {running} is not a setup the error bounds of "
        f"Tanh, Sigmoid and Exp were measured on ({measured}); the bounds assume its "
        "error is no larger: run `python -m pytest tests/network/test_ort_error.py` to "
        "test it, `python bench/ort_activation_error.py --write` to measure it"
    )


def _features(features: frozenset[str]) -> str:
    have = [f for f in FEATURES if f in features]
    lacks = [f for f in FEATURES if f not in features]
    text = ", ".join(have) if have else "none of " + ", ".join(FEATURES)
    return text + (f" (no {', '.join(lacks)})" if have and lacks else "")
