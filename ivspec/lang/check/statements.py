"""Statements: declarations, constants, families and properties, in the order a check
meets them; and :func:`check`, which runs it and gathers the diagnostics."""

from __future__ import annotations

import itertools
import math

from ivspec.errors import Severity, SpecError, in_source_order
from ivspec.lang import ast
from ivspec.lang.check.model import (
    BYTES_PER_BOX,
    MAX_BOUNDS,
    MAX_ELEMENTS,
    MAX_FILE_BOXES,
    MAX_INSTANCES,
    CheckedProperty,
    Group,
    Spec,
)
from ivspec.lang.check.post import Postconditions
from ivspec.lang.check.pre import Preconditions
from ivspec.lang.check.values import Bail, Scope, num


class Checker:
    """One file's check: its statements in order, each property expanded, typed and judged."""

    def __init__(self, spec_file: ast.SpecFile, file: str, size: int = 0) -> None:
        """``size``: the length of the file's text, which raises the box budget."""
        self.file = file
        self.max_boxes = MAX_FILE_BOXES + size // BYTES_PER_BOX
        self.max_bounds = MAX_BOUNDS + size * BYTES_PER_BOX
        self.ast = spec_file
        self.scope = Scope()
        self.pre = Preconditions(self.scope)
        self.post = Postconditions(self.scope)
        self.properties: list[CheckedProperty] = []
        self.property_names: dict[str, object] = {}
        self.instances = 0
        """Properties the families made so far; -1 once past MAX_INSTANCES or MAX_BOUNDS
        (reported): no more properties are made or checked."""
        self.boxes = 0
        """Boxes of the properties checked so far (at most ``max_boxes``)."""

    def run(self) -> None:
        s = self.scope
        for stmt in self.ast.statements:  # constants are named first, evaluated on use
            if isinstance(stmt, ast.Let):
                self.define_let(stmt)
        for stmt in self.ast.statements:
            match stmt:
                case ast.Inputs():
                    for decl in stmt.groups:
                        self.declare(decl, "input")
                case ast.Outputs():
                    for decl in stmt.groups:
                        self.declare(decl, "output")
        self.check_ambiguity()
        for name in s.lets:
            try:
                s.let_value(name)
            except Bail:
                pass
        for stmt in self.ast.statements:
            if isinstance(stmt, ast.Property | ast.Family):
                self.statement(stmt)

    # -- declarations
    def declare(self, decl: ast.GroupDecl, kind: str) -> None:
        s = self.scope
        if decl.name in s.groups:
            s.error("E202", f"'{decl.name}' is declared twice", decl,
                    help="each group is declared once")  # fmt: skip
            return
        if decl.name in s.lets:
            spans = [sp for sp in (decl.span, s.lets[decl.name].span) if sp is not None]
            later = max(spans, key=lambda sp: (sp.line, sp.column)) if spans else None
            s.error(
                "E202",
                f"'{decl.name}' is already defined",
                later,
                help="groups, constants and family variables share one namespace",
            )
            s.broken.add(decl.name)
            return
        family = s.inputs if kind == "input" else s.outputs
        offset = sum(g.length for g in family)
        size = None
        try:
            if decl.size is not None:
                size = s.integer(decl.size, "a group size", minimum=1)
        except Bail:
            s.broken.add(decl.name)  # uses of it would only repeat the error
            return
        n = 1 if size is None else size
        if offset + n > MAX_ELEMENTS:
            s.error(
                "E321",
                f"the {kind}s would have {offset + n:,} elements, more than the "
                f"{MAX_ELEMENTS:,} allowed",
                decl.size or decl,
                help="no network this tool checks has that many; is the size a typo?",
            )
            s.broken.add(decl.name)
            return
        try:
            domains = scales = None
            if decl.domain is not None:
                domains = tuple((iv.lo, iv.hi) for iv in s.intervals(decl.domain, n))
            if decl.scale is not None:
                scales = self.scaling(decl, domains, n)
        except Bail:
            domains = scales = None
            s.broken.add(decl.name)
        group = Group(decl.name, size, kind, offset, domains, scales, span=decl.span)
        s.groups[decl.name] = group
        family.append(group)

    def scaling(self, decl: ast.GroupDecl, domains, n: int) -> tuple[tuple[float, float], ...]:
        """(factor, offset) per element that map the raw domain onto ``-> [a, b]``."""
        s = self.scope
        targets = s.intervals(decl.scale, n)
        if domains is None:
            s.fail(
                "E315",
                f"'{decl.name}' is scaled but has no domain",
                decl.scale,
                help="write the raw domain first: name[n] in [lo, hi] -> [a, b]",
            )
        scales = []
        for (lo, hi), target in zip(domains, targets, strict=True):
            if hi == lo or target.hi == target.lo:
                s.fail(
                    "E315",
                    f"the scaling of '{decl.name}' is degenerate",
                    decl.scale,
                    help="both intervals need two different ends",
                )
            factor = (target.hi - target.lo) / (hi - lo)
            shift = target.lo - factor * lo
            if not (math.isfinite(factor) and factor != 0 and math.isfinite(shift)):
                s.fail(
                    "E315",
                    f"the scaling of '{decl.name}' overflows (its factor is {factor:g})",
                    decl.scale,
                    help="the two intervals' widths must have a finite, non-zero ratio",
                )
            scales.append((factor, shift))
        return tuple(scales)

    def check_ambiguity(self) -> None:
        for a, b in itertools.permutations(self.scope.groups.values(), 2):
            if b.name.startswith(a.name) and b.name[len(a.name) :].isdigit() and a.size is not None:
                self.scope.error(
                    "E204", f"groups '{a.name}' and '{b.name}' make '{b.name}' ambiguous", b,
                    help=f"'{b.name}' could be element {b.name[len(a.name):]} of '{a.name}'; "
                    "rename one of the groups")  # fmt: skip

    def define_let(self, stmt: ast.Let) -> None:
        s = self.scope
        if stmt.name in s.lets:
            s.error(
                "E202",
                f"'{stmt.name}' is already defined",
                stmt,
                help="groups, constants and family variables share one namespace",
            )
            return
        s.lets[stmt.name] = stmt

    # -- families
    def statement(self, stmt: ast.Property | ast.Family) -> None:
        match stmt:
            case ast.Property():
                try:
                    self.property(stmt)
                except Bail:
                    pass
            case ast.Family():
                self.family(stmt)

    def family(self, stmt: ast.Family) -> None:
        s = self.scope
        if stmt.var in s.groups or stmt.var in s.lets or stmt.var in s.env:
            s.error(
                "E202",
                f"family variable '{stmt.var}' is already defined",
                stmt,
                help="groups, constants and family variables share one namespace",
            )
            return
        dom = stmt.domain
        if not isinstance(dom, ast.Range):
            s.error("E318", "a family runs over a range of integers, like 0..5", dom)
            return
        try:
            lo = s.integer(dom.lo, "a family bound")
            hi = s.integer(dom.hi, "a family bound")
        except Bail:
            return
        if self.instances < 0:  # the limit was hit and reported: make nothing more
            return
        self.instances += max(0, hi - lo + 1)
        if self.instances > MAX_INSTANCES:
            self.instances = -1
            s.error(
                "E321",
                f"the families make more than {MAX_INSTANCES:,} properties",
                dom,
                help="split the file, or use shorter ranges",
            )
            return
        if hi < lo:
            s.warn("W303", f"the family over {stmt.var} in {lo}..{hi} makes no property", dom,
                   help="the range is inclusive and runs upwards")  # fmt: skip
        for v in range(lo, hi + 1):
            if self.instances < 0:
                return
            s.env[stmt.var] = v
            try:
                self.statement(stmt.body)
            finally:
                del s.env[stmt.var]

    # -- properties
    def property(self, prop: ast.Property) -> None:
        s = self.scope
        name = s.name_text(prop.name)
        doc = ""
        if prop.doc is not None:
            doc = "".join(p if isinstance(p, str) else num(s.const(p)) for p in prop.doc.parts)
        if name in self.property_names:
            s.error(
                "E206",
                f"property '{name}' is defined twice",
                prop.name,
                help="property names must be unique (after family expansion)",
            )
            return
        self.property_names[name] = prop.name.span
        if self.instances < 0:  # a limit was hit and reported: check nothing more
            raise Bail
        boxes = None
        try:  # PRE and POST are checked apart, so both report their errors
            boxes = self.pre.boxes(prop.pre)
        except Bail:
            pass
        if boxes is not None:
            self.count(boxes, prop)
        post, written = self.post.read(prop.post)
        if boxes is None:
            raise Bail
        judged = self.pre.judge(name, boxes, prop)
        self.properties.append(
            CheckedProperty(name, doc, judged, post, span=prop.span, written=written)
        )

    def count(self, boxes: list, prop: ast.Property) -> None:
        """E321 once the file's properties make more boxes (or box bounds) than allowed."""
        self.boxes += len(boxes)
        n = self.scope.n_inputs
        over = f"{self.max_boxes:,} boxes" if self.boxes > self.max_boxes else \
            f"{self.max_bounds:,} box bounds (boxes times inputs)" \
            if self.boxes * n > self.max_bounds else None  # fmt: skip
        if over:
            self.instances = -1
            self.scope.fail("E321", f"the properties of the file make more than {over}",
                            prop.pre, help="families times the boxes of their preconditions "
                            "multiply: split the file, or write fewer 'or's")  # fmt: skip


def check(spec_file: ast.SpecFile, source: str | None = None, file: str = "<string>") -> Spec:
    """Check a parsed file; raise :class:`SpecError` with every error, or return the Spec."""
    checker = Checker(spec_file, file, len(source or ""))
    checker.run()
    diagnostics = in_source_order(checker.scope.diagnostics)
    errors = [d for d in diagnostics if d.severity is Severity.ERROR]
    sources = {file: source} if source is not None else {}
    if errors:
        raise SpecError(errors + [d for d in diagnostics if d not in errors], sources)
    s = checker.scope
    return Spec(
        spec_file,
        tuple(s.inputs),
        tuple(s.outputs),
        tuple(checker.properties),
        tuple(diagnostics),
        source,
        file,
    )
