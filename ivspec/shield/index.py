"""The spatial index of the shield: :class:`BoxIndex`, a k-d tree over closed, labelled boxes.

The tree and its queries are the kernels of ``kernels.py`` (see there); this module
validates what goes in and wraps them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ivspec.shield import kernels

LEAF_SIZE = 8
"""Default leaf size: a node of at most this many boxes is not split."""


@dataclass(frozen=True, eq=False)
class BoxIndex:
    """A k-d tree over closed boxes, each carrying a label in ``range(n_labels)`` and maybe
    a halfspace ``safe_coef . x + safe_const > 0`` inside which it does not count."""

    lo: np.ndarray
    """(n, d) float64 lower corners, as given."""
    hi: np.ndarray
    """(n, d) float64 upper corners."""
    labels: np.ndarray
    """(n,) int64 label of each box."""
    n_labels: int
    """Length of the masks :meth:`hits` returns."""
    _nodes: np.ndarray
    """(m, 4) float64 tree nodes: [dim or -1, left or leaf start, right or leaf count, split]."""
    _boxes: np.ndarray
    """(items, 2d + 2) float64 [lo, hi, label, halfspace row or -1] in leaf order (a
    straddling box once per leaf)."""
    _halfspaces: np.ndarray
    """(h, d + 1) float64 [coef, const] of the boxes that have a halfspace."""
    _which: np.ndarray
    """(n,) int64 each box's row in ``_halfspaces``, -1 for none."""

    @classmethod
    def build(
        cls,
        lo: np.ndarray,
        hi: np.ndarray,
        labels: np.ndarray,
        n_labels: int,
        *,
        leaf_size: int = LEAF_SIZE,
        max_duplication: float = 4.0,
        safe_coef: np.ndarray | None = None,
        safe_const: np.ndarray | None = None,
        max_stored: int | None = None,
    ) -> BoxIndex | None:
        """Index the boxes ``[lo[i], hi[i]]``; ``max_duplication`` caps stored boxes per box.

        ``safe_coef`` (n, d), ``safe_const`` (n,): box i does not count at the points x of
        its halfspace ``safe_coef[i] . x + safe_const[i] > 0`` that a query with credit
        proves there (``kernels._proven_safe``); a constant of -inf is no halfspace.
        ``max_stored``: None instead of an index whose leaves would store more boxes
        (straddling boxes counted once per leaf), before those copies are made.
        """
        lo = np.ascontiguousarray(lo, dtype=np.float64)
        hi = np.ascontiguousarray(hi, dtype=np.float64)
        labels = np.ascontiguousarray(labels, dtype=np.int64).reshape(-1)
        if lo.ndim != 2 or lo.shape != hi.shape:
            raise ValueError(f"lo and hi must be (n, d) of one shape, got {lo.shape}, {hi.shape}")
        if labels.shape != (lo.shape[0],):
            raise ValueError(f"need one label per box, got {labels.shape} for {lo.shape[0]}")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))) or np.any(lo > hi):
            raise ValueError("every box needs finite lo <= hi")
        if n_labels < 0 or (labels.size and (labels.min() < 0 or labels.max() >= n_labels)):
            raise ValueError(f"labels must lie in range({n_labels})")
        if leaf_size < 1 or max_duplication < 1:
            raise ValueError("leaf_size and max_duplication must be at least 1")
        which, halfspaces = _halfspace_rows(safe_coef, safe_const, lo.shape)
        max_items = int(max_duplication * lo.shape[0]) + 1024
        node_i, node_s, items = kernels._build(lo, hi, int(leaf_size), kernels.MAX_DEPTH, max_items)
        if max_stored is not None and items.size > max_stored:
            return None
        nodes = np.column_stack([node_i.astype(np.float64), node_s])
        d = lo.shape[1]
        boxes = np.empty((items.size, 2 * d + 2))
        for start in range(0, items.size, 1 << 16):  # in blocks: no full-size temporaries
            rows = items[start : start + (1 << 16)]
            block = boxes[start : start + rows.size]
            block[:, :d], block[:, d : 2 * d] = lo[rows], hi[rows]
            block[:, 2 * d], block[:, 2 * d + 1] = labels[rows], which[rows]
        return cls(
            lo,
            hi,
            labels,
            int(n_labels),
            np.ascontiguousarray(nodes),
            boxes,
            halfspaces,
            which,
        )

    @property
    def dim(self) -> int:
        return self.lo.shape[1]

    @property
    def stats(self) -> dict[str, int]:
        """Boxes, boxes stored in leaves (with duplicates), nodes and leaves of the tree."""
        return {
            "boxes": int(self.lo.shape[0]),
            "stored": int(self._boxes.shape[0]),
            "nodes": int(self._nodes.shape[0]),
            "leaves": int(np.count_nonzero(self._nodes[:, 0] < 0)),
        }

    def points(self, x: np.ndarray) -> np.ndarray:
        """``x`` as contiguous float64 of shape (d,) or (B, d); ValueError otherwise."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        shape = x.shape
        if not ((len(shape) == 1 or len(shape) == 2) and shape[-1] == self.lo.shape[1]):
            raise ValueError(
                f"expected a point of shape ({self.dim},) or (B, {self.dim}), got {shape}"
            )
        return x

    @property
    def safe_coef(self) -> np.ndarray:
        """(n, d) float64 each box's halfspace coefficients (0 for none)."""
        coef = np.zeros(self.lo.shape)
        has = self._which >= 0
        coef[has] = self._halfspaces[self._which[has], :-1]
        return coef

    @property
    def safe_const(self) -> np.ndarray:
        """(n,) float64 each box's halfspace constant (-inf for none)."""
        const = np.full(self.lo.shape[0], -np.inf)
        has = self._which >= 0
        const[has] = self._halfspaces[self._which[has], -1]
        return const

    def _run(self, x: np.ndarray, out: np.ndarray, value: bool, credit: bool = True) -> np.ndarray:
        """The kernel on points already checked by :meth:`points`; fills all of ``out``.
        ``credit``: boxes do not count where their halfspace proves x safe."""
        kernel = kernels._mark_one if x.ndim == 1 else kernels._mark_batch
        if kernel(self._nodes, self._boxes, self._halfspaces, x, out, value, credit) < 0:
            raise ValueError("the point has a NaN coordinate")
        return out

    def mark(self, x: np.ndarray, out: np.ndarray, value: bool, credit: bool = True) -> np.ndarray:
        """Fill ``out`` with ``not value``, then ``value`` for each label with a box containing
        x (with ``credit``: whose halfspace does not prove x safe); returns out."""
        x = self.points(x)
        if out.shape != x.shape[:-1] + (self.n_labels,) or out.dtype != np.bool_:
            raise ValueError(f"out must be bool of shape {x.shape[:-1] + (self.n_labels,)}")
        return self._run(x, out, value, credit)

    def hits(self, x: np.ndarray, credit: bool = True) -> np.ndarray:
        """(n_labels,) or (B, n_labels) bool: True where a box with that label contains x
        (with ``credit``: and its halfspace does not prove x safe)."""
        x = self.points(x)
        return self._run(x, np.empty(x.shape[:-1] + (self.n_labels,), dtype=bool), True, credit)

    def hits_linear(self, x: np.ndarray) -> np.ndarray:
        """The same answer for one point by testing every box (the paper's linear search)."""
        x = self.points(x)
        if x.ndim != 1:
            raise ValueError("hits_linear takes one point")
        if np.isnan(x).any():
            raise ValueError("the point has a NaN coordinate")
        out = np.empty(self.n_labels, dtype=bool)
        kernels._scan_one(
            self.lo, self.hi, self.labels, self._which, self._halfspaces, x, out, True
        )
        return out


def _halfspace_rows(
    coef: np.ndarray | None, const: np.ndarray | None, shape: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """(which (n,), halfspaces (h, d + 1)) from per-box coefficients and constants; only
    the boxes with a finite constant get a row. ValueError for bad shapes or values."""
    n, d = shape
    if coef is None and const is None:
        return np.full(n, -1, dtype=np.int64), np.zeros((0, d + 1))
    if coef is None or const is None:
        raise ValueError("safe_coef and safe_const come together")
    coef = np.asarray(coef, dtype=np.float64)
    const = np.asarray(const, dtype=np.float64)
    if coef.size == 0 and n == 0:
        coef = coef.reshape(0, d)
    if coef.shape != (n, d) or const.shape != (n,):
        raise ValueError(
            f"need safe_coef ({n}, {d}) and safe_const ({n},), got {coef.shape}, {const.shape}"
        )
    if not np.all(np.isfinite(coef)) or not np.all(np.isfinite(const) | (const == -np.inf)):
        raise ValueError("safe_coef must be finite and safe_const finite or -inf")
    has = np.flatnonzero(np.isfinite(const))
    which = np.full(n, -1, dtype=np.int64)
    which[has] = np.arange(has.size)
    halfspaces = np.ascontiguousarray(np.column_stack([coef[has], const[has]]))
    return which, halfspaces
