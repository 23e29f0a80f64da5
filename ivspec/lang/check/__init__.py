"""The semantic check: a :class:`~ivspec.lang.ast.SpecFile` -> a checked :class:`Spec`.

Resolves names, evaluates constants, expands families, types PRE (a union of boxes over
inputs, raw units) and POST (the formula of ``problem.py``, in negation normal form over
:class:`~ivspec.problem.Atom` on outputs, raw units), and judges each box against the
domains. Every diagnostic is collected; errors raise one :class:`SpecError` at the end,
warnings stay on ``Spec.warnings``. Codes are listed in docs/language.md.

In parts: ``values`` (names, constants, the value of an expression), ``pre``
(preconditions -> boxes), ``post`` (postconditions -> the formula), ``statements``
(declarations, families, properties, :func:`check`) and ``model`` (what a check returns).
"""

from ivspec.lang.check.model import (
    BYTES_PER_BOX,
    MAX_BOUNDS,
    MAX_BOXES,
    MAX_ELEMENTS,
    MAX_FILE_BOXES,
    MAX_INSTANCES,
    CheckedProperty,
    Group,
    Spec,
)
from ivspec.lang.check.statements import check

__all__ = [
    "BYTES_PER_BOX",
    "MAX_BOUNDS",
    "MAX_BOXES",
    "MAX_ELEMENTS",
    "MAX_FILE_BOXES",
    "MAX_INSTANCES",
    "CheckedProperty",
    "Group",
    "Spec",
    "check",
]
