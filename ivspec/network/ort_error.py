"""How far onnxruntime's Tanh, Sigmoid, Exp, Softplus and Elu are from the true functions.

onnxruntime computes Tanh, Sigmoid and Exp with vectorised approximations (MLAS
kernels it picks at start-up from the CPU's features), Softplus and Elu as Eigen
expressions (Eigen's own SSE ``exp``/``log1p`` for each call's elements in aligned fours,
the C library's ``expf``/``log1pf`` for the rest: a call's tail, an unaligned block's
head); none is correctly rounded. The bounders
widen their images by ``error_bound(op, dtype)``: the error measured by
``bench/ort_activation_error.py`` (every float32 input; a sample in float64) times
``ACTIVATION_MARGIN``; Elu's for an ``alpha`` other than 1 follows from it
(``elu_bound``). The measurement holds for the onnxruntime versions, CPU features (and
for Softplus and Elu, C libraries) in ``MEASURED_ON`` only; ``check_runtime()`` says
when the running ones differ. docs/soundness.md ("Activations onnxruntime
approximates") has the method and the numbers.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

FEATURES = ("avx", "avx2", "fma", "avx512f")
_ORDER = ("Tanh", "Sigmoid", "Exp", "Softplus", "Elu")
"""The approximated ops, in the order messages name them."""
"""The CPU flags (as /proc/cpuinfo spells them) that choose onnxruntime's kernels for
these ops: MLAS takes its FMA3 Tanh/Logistic kernels with AVX2 and FMA, its AVX-512
exp kernel with AVX512F, and plain SSE code otherwise."""
LIBM_OPS = frozenset(("Softplus", "Elu"))
"""Ops whose kernel calls the C library for part of every call (Eigen's scalar path:
``expf``, ``log1pf``): their measurement also holds for the C library it was made with."""


@dataclass(frozen=True)
class Setup:
    """One onnxruntime build on one kind of CPU that the errors were measured on."""

    onnxruntime: str
    """``onnxruntime.__version__``."""
    cpu_features: frozenset[str]
    """The flags of ``FEATURES`` the CPU has."""
    cpu: str
    """The CPU model, for the record (not compared)."""
    libc: str = ""
    """The C library (``libc_version()``) Softplus and Elu were measured with; "" where
    they were not measured on this setup."""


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
    Setup(
        "1.32.0",
        frozenset({"avx", "avx2", "fma", "avx512f"}),
        "AMD EPYC (family 26)",
        "glibc 2.36",
    ),
)
"""Where ``MEASURED`` was established; ``bench/ort_activation_error.py --write`` prints
the values for a new setup (append it and take the larger numbers)."""

MEASURED: dict[tuple[str, str], Measured] = {
    ("Tanh", "float32"): Measured(104.0, 1.9562956130665327e-38, 3.26e-07, 8.475540161132812, True),
    ("Sigmoid", "float32"): Measured(
        7.23e7, -17.691364288330078, 1.78e-07, 15.93478775024414, True
    ),
    ("Exp", "float32"): Measured(0.866, -5.878474235534668, 1.51e31, 88.39439392089844, True),
    ("Softplus", "float32"): Measured(4.81, -2.0439631938934326, 4.77e-07, 8.065210342407227, True),
    ("Elu", "float32"): Measured(
        16800000.0, -2.220446049250313e-16, 6.88e-08, -0.31077370047569275, True
    ),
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
its absolute bound. Exp's absolute error grows with its value: use its ulps. Softplus and
Elu (float32 only: onnxruntime has no float64 kernel) are the larger of Eigen's two
paths, packets (Softplus 4.8 ulps at -2.04, Elu 6.9e-8 absolute) and the C library's
(1.54 ulps; 4.5e-8). Softplus's absolute error is half an ulp of values near 8 (its
sum's rounding), its relative one small everywhere: use its ulps. Elu's ``e^x - 1``
rounds to 0 for ``|x| < 2^-25`` (2^24 ulps of the exact ``x``): use its absolute bound
near 0."""

_SUPREMUM = {"Tanh": 1.0, "Sigmoid": 1.0, "Elu": 1.0}
"""The largest |f(x)| per op where it has an error (Exp, Softplus: the largest finite
value of the precision; Elu: 1, its output for ``x >= 0`` being ``x`` itself, exactly)."""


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


def elu_bound(ulps: float, absolute: float, alpha: float) -> tuple[float, float]:
    """Elu's float32 error for ``alpha`` from its error at ``alpha = 1``.

    onnxruntime computes ``fl(alpha d)`` with ``d = fl(fl(exp x) - 1)`` for ``x < 0`` (and
    ``x`` itself, exactly, above). At ``alpha = 1`` that is ``d``, so ``(ulps, absolute)``
    (``error_bound("Elu")``) bound ``|d - g1|``, ``g1 = e^x - 1``. With ``g = alpha g1``,
    ``K = max(1, |alpha|)`` and ``s(g) = max(|g| 2^-23, 2^-149)`` (at least ``ulp_at(g)``)::

        |fl(alpha d) - g| <= |alpha| |d - g1| (1 + 2^-24) + 2^-24 |g| + 2^-150
                          <= min((K ulps (1 + 2^-24) + 1) s(g),
                                 |alpha| absolute (1 + 2^-24) + 2^-24 |alpha| + 2^-150),

    the product's rounding being at most ``2^-24`` of it or half the subnormal spacing,
    ``|d| <= |g1| + |d - g1|``, ``|alpha| ulp_at(g1) <= K s(g)`` and ``|g| < |alpha|``.
    Returned rounded up; ``alpha = 1`` returns the arguments (``ulp_at`` form)."""
    if alpha == 1.0:
        return ulps, absolute
    a = abs(alpha)
    grow = 1.0 + 2.0**-24
    new_ulps = max(1.0, a) * ulps * grow + 1.0
    new_absolute = a * absolute * grow + 2.0**-24 * a + 2.0**-150
    return new_ulps * (1.0 + 2.0**-50), new_absolute * (1.0 + 2.0**-50)


def libc_version() -> str:
    """The C library this process runs on, e.g. ``glibc 2.36``; "" where unknown."""
    try:
        return os.confstr("CS_GNU_LIBC_VERSION") or ""
    except (AttributeError, OSError, ValueError):
        return ""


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


def check_runtime(
    version: str | None = None,
    features: frozenset[str] | None = None,
    ops: frozenset[str] | set[str] | None = None,
    libc: str | None = None,
) -> str | None:
    """A warning when the running onnxruntime (``version``) or the CPU (``features``)
    is not a setup of ``MEASURED_ON``, or, where ``ops`` (the ops a model uses; None:
    all of ``MEASURED``'s) include ``LIBM_OPS``, the C library (``libc``) is not its;
    None when it is. Defaults: the running ones."""
    if version is None:
        import onnxruntime

        version = onnxruntime.__version__
    if features is None:
        features = cpu_features()
    ops = frozenset(op for op, _ in MEASURED) if ops is None else frozenset(ops)
    needs_libc = bool(ops & LIBM_OPS)
    if needs_libc and libc is None:
        libc = libc_version()

    def matches(s: Setup) -> bool:
        same_libc = not needs_libc or (s.libc != "" and s.libc == libc)
        return s.onnxruntime == version and s.cpu_features == features and same_libc

    if any(matches(s) for s in MEASURED_ON):
        return None
    running = "unknown CPU features" if features is None else _features(features)
    measured = "; ".join(f"{s.onnxruntime} with {_features(s.cpu_features)}" for s in MEASURED_ON)
    if needs_libc:
        running += f" and {libc or 'an unknown C library'}"
        measured = "; ".join(
            f"{s.onnxruntime} with {_features(s.cpu_features)} and {s.libc or 'none'}"
            for s in MEASURED_ON
        )
    names = ", ".join(op for op in _ORDER if op in ops) or "the approximated ops"
    return (
        f"onnxruntime {version} with {running} is not a setup the error bounds of "
        f"{names} were measured on ({measured}); the bounds assume its "
        "error is no larger: run `python -m pytest tests/network/test_ort_error.py` to "
        "test it, `python bench/ort_activation_error.py --write` to measure it"
    )


def _features(features: frozenset[str]) -> str:
    have = [f for f in FEATURES if f in features]
    lacks = [f for f in FEATURES if f not in features]
    text = ", ".join(have) if have else "none of " + ", ".join(FEATURES)
    return text + (f" (no {', '.join(lacks)})" if have and lacks else "")
