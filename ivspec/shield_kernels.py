"""The shield's compiled loops: a k-d tree over closed, labelled boxes.

A box index answers "which labels have a box containing x?" for a point x.
The tree splits a node's boxes on one dimension at a value ``s``:

    left  = boxes with lo < s, or lo == hi == s     (they meet {x < s}, or sit on s)
    right = boxes with hi > s                        (they meet {x > s})

so only boxes straddling ``s`` (lo < s < hi) are stored twice. A query with
``x[d] < s`` descends left, ``x[d] > s`` right, and ``x[d] == s`` both: every
box containing x is then in a visited leaf, which is scanned with the exact
closed test ``lo <= x <= hi`` in float64. Points on a face shared by two boxes
belong to both.

The kernels are private; :class:`BoxIndex` validates its input and wraps them.
:func:`hits_reference` is the obviously correct numpy twin (a linear scan),
and :func:`_scan_one` the same scan compiled, for the benchmark.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

LEAF_SIZE = 8
"""Default leaf size: a node of at most this many boxes is not split."""
MAX_DEPTH = 60
"""Deepest tree built; queries keep a stack of this many pending nodes."""
_STACK = MAX_DEPTH + 2
_SAMPLE = 255
"""Split candidates are medians of about this many evenly spaced boxes of a node."""


# ---------------------------------------------------------------- kernels


@numba.njit(cache=True)
def _split_counts(a: np.ndarray, b: np.ndarray, m: int, s: np.ndarray, nl: np.ndarray,
                  nr: np.ndarray) -> None:
    """Boxes going left (``nl[c]``) and right (``nr[c]``) when boxes [a[j], b[j]] (one
    dimension) split at the candidates ``s[0..2]``: one pass for all three."""
    s0, s1, s2 = s[0], s[1], s[2]
    l0 = l1 = l2 = r0 = r1 = r2 = 0
    for j in range(m):
        x = a[j]
        y = b[j]
        l0 += (x < s0) | (y <= s0)
        l1 += (x < s1) | (y <= s1)
        l2 += (x < s2) | (y <= s2)
        r0 += y > s0
        r1 += y > s1
        r2 += y > s2
    nl[0], nl[1], nl[2] = l0, l1, l2
    nr[0], nr[1], nr[2] = r0, r1, r2


@numba.njit(cache=True)
def _select(buf: np.ndarray, k: int, target: int) -> float:
    """The ``target``-th smallest of ``buf[:k]`` (quickselect, reorders ``buf`` in place)."""
    left = 0
    right = k - 1
    while left < right:
        pivot = buf[(left + right) // 2]
        i = left
        j = right
        while i <= j:
            while buf[i] < pivot:
                i += 1
            while buf[j] > pivot:
                j -= 1
            if i <= j:
                buf[i], buf[j] = buf[j], buf[i]
                i += 1
                j -= 1
        if target <= j:
            right = j
        elif target >= i:
            left = i
        else:
            break
    return buf[target]


@numba.njit(cache=True)
def _build(lo: np.ndarray, hi: np.ndarray, leaf_size: int, max_depth: int, max_items: int):
    """Nodes (m, 3) int64 [dim or -1, left or leaf start, right or leaf count], splits, items."""
    n, d = lo.shape
    cap = 64
    node_i = np.empty((cap, 3), dtype=np.int64)
    node_s = np.zeros(cap, dtype=np.float64)
    n_nodes = 1
    stack_node = [0]
    stack_depth = [0]
    stack_idx = [np.arange(n)]
    leaves = [np.arange(0)]
    leaves.pop()
    n_items = 0
    total = n  # boxes held by leaves and pending nodes: bounds the duplication
    cols_lo = np.empty((d, n), dtype=np.float64)  # the node's boxes, one row per dimension
    cols_hi = np.empty((d, n), dtype=np.float64)
    cand = np.empty(3, dtype=np.float64)
    n_left = np.empty(3, dtype=np.int64)
    n_right = np.empty(3, dtype=np.int64)
    sample = np.empty(2 * _SAMPLE + 2, dtype=np.float64)
    while len(stack_node) > 0:
        node = stack_node.pop()
        depth = stack_depth.pop()
        idx = stack_idx.pop()
        m = idx.size
        best_dim = -1
        best_s = 0.0
        best_max = m
        best_sum = 2 * m + 1
        if m > leaf_size and depth < max_depth:
            for j in range(m):
                row = idx[j]
                for dim in range(d):
                    cols_lo[dim, j] = lo[row, dim]
                    cols_hi[dim, j] = hi[row, dim]
            step = max(1, m // _SAMPLE)
            for dim in range(d):
                col_lo = cols_lo[dim]
                col_hi = cols_hi[dim]
                for kind in range(3):  # medians of sampled centres, lower and upper faces
                    k = 0
                    for j in range(0, m, step):
                        if kind == 0:
                            sample[k] = 0.5 * col_lo[j] + 0.5 * col_hi[j]
                        elif kind == 1:
                            sample[k] = col_lo[j]
                        else:
                            sample[k] = col_hi[j]
                        k += 1
                    cand[kind] = _select(sample, k, k // 2)
                _split_counts(col_lo, col_hi, m, cand, n_left, n_right)
                for kind in range(3):
                    nl = n_left[kind]
                    nr = n_right[kind]
                    worst = max(nl, nr)
                    if worst < best_max or (worst == best_max and nl + nr < best_sum):
                        if worst < m and total + nl + nr - m <= max_items:
                            best_dim = dim
                            best_s = cand[kind]
                            best_max = worst
                            best_sum = nl + nr
        if best_dim < 0:
            node_i[node, 0] = -1
            node_i[node, 1] = n_items
            node_i[node, 2] = m
            leaves.append(idx)
            n_items += m
            continue
        left = np.empty(m, dtype=np.int64)
        right = np.empty(m, dtype=np.int64)
        nl = 0
        nr = 0
        for j in range(m):
            a = lo[idx[j], best_dim]
            b = hi[idx[j], best_dim]
            if a < best_s or b <= best_s:
                left[nl] = idx[j]
                nl += 1
            if b > best_s:
                right[nr] = idx[j]
                nr += 1
        total += nl + nr - m
        if n_nodes + 2 > cap:
            cap *= 2
            grown_i = np.empty((cap, 3), dtype=np.int64)
            grown_i[:n_nodes] = node_i[:n_nodes]
            grown_s = np.zeros(cap, dtype=np.float64)
            grown_s[:n_nodes] = node_s[:n_nodes]
            node_i = grown_i
            node_s = grown_s
        node_i[node, 0] = best_dim
        node_i[node, 1] = n_nodes
        node_i[node, 2] = n_nodes + 1
        node_s[node] = best_s
        stack_node.append(n_nodes + 1)
        stack_depth.append(depth + 1)
        stack_idx.append(right[:nr].copy())
        stack_node.append(n_nodes)
        stack_depth.append(depth + 1)
        stack_idx.append(left[:nl].copy())
        n_nodes += 2
    items = np.empty(n_items, dtype=np.int64)
    k = 0
    for leaf in leaves:
        items[k : k + leaf.size] = leaf
        k += leaf.size
    return node_i[:n_nodes].copy(), node_s[:n_nodes].copy(), items


@numba.njit(cache=True)
def _mark_one(nodes, boxes, x, out, value) -> int:
    """``out[:] = not value``, then ``out[label] = value`` for every box containing x.

    ``nodes`` (m, 4): [dim or -1, left child or leaf start, right child or leaf count, split];
    ``boxes`` (items, 2d + 1): [lo, hi, label] per stored box. Returns -1 if x has a NaN.
    """
    d = x.size
    for k in range(out.size):
        out[k] = not value
    for k in range(d):
        if x[k] != x[k]:
            return -1
    stack = np.empty(_STACK, dtype=np.int64)
    stack[0] = 0
    top = 1
    while top > 0:
        top -= 1
        node = stack[top]
        dim = int(nodes[node, 0])
        while dim >= 0:
            v = x[dim]
            s = nodes[node, 3]
            if v < s:
                node = int(nodes[node, 1])
            elif v > s:
                node = int(nodes[node, 2])
            else:
                stack[top] = int(nodes[node, 2])
                top += 1
                node = int(nodes[node, 1])
            dim = int(nodes[node, 0])
        start = int(nodes[node, 1])
        for i in range(start, start + int(nodes[node, 2])):
            inside = True
            for k in range(d):
                if x[k] < boxes[i, k] or x[k] > boxes[i, d + k]:
                    inside = False
                    break
            if inside:
                out[int(boxes[i, 2 * d])] = value
    return 0


@numba.njit(cache=True)
def _mark_batch(nodes, boxes, xs, out, value) -> int:
    """:func:`_mark_one` per row of ``xs`` into the rows of ``out``; -1 if a row has a NaN."""
    status = 0
    for r in range(xs.shape[0]):
        if _mark_one(nodes, boxes, xs[r], out[r], value) < 0:
            status = -1
    return status


@numba.njit(cache=True)
def _scan_one(lo, hi, lab, x, out, value) -> int:
    """The linear search the paper's shield does, compiled: every box is tested."""
    d = x.size
    for k in range(out.size):
        out[k] = not value
    for i in range(lo.shape[0]):
        inside = True
        for k in range(d):
            if x[k] < lo[i, k] or x[k] > hi[i, k]:
                inside = False
                break
        if inside:
            out[lab[i]] = value
    return 0


# ---------------------------------------------------------------- twin


def hits_reference(
    lo: np.ndarray, hi: np.ndarray, labels: np.ndarray, n_labels: int, x: np.ndarray
) -> np.ndarray:
    """(n_labels,) or (B, n_labels) bool: True where some box with that label contains x."""
    x = np.asarray(x, dtype=np.float64)
    single = x.ndim == 1
    xs = np.atleast_2d(x)
    inside = ((xs[:, None, :] >= lo[None]) & (xs[:, None, :] <= hi[None])).all(axis=2)
    out = np.zeros((xs.shape[0], n_labels), dtype=bool)
    rows, boxes = np.nonzero(inside)
    out[rows, labels[boxes]] = True
    return out[0] if single else out


# ---------------------------------------------------------------- wrapper


@dataclass(frozen=True, eq=False)
class BoxIndex:
    """A k-d tree over closed boxes, each carrying a label in ``range(n_labels)``."""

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
    """(items, 2d + 1) float64 [lo, hi, label] in leaf order (a straddling box once per leaf)."""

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
    ) -> BoxIndex:
        """Index the boxes ``[lo[i], hi[i]]``; ``max_duplication`` caps stored boxes per box."""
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
        max_items = int(max_duplication * lo.shape[0]) + 1024
        node_i, node_s, items = _build(lo, hi, int(leaf_size), MAX_DEPTH, max_items)
        nodes = np.column_stack([node_i.astype(np.float64), node_s])
        boxes = np.column_stack([lo[items], hi[items], labels[items].astype(np.float64)])
        return cls(lo, hi, labels, int(n_labels), np.ascontiguousarray(nodes),
                   np.ascontiguousarray(boxes))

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
            raise ValueError(f"expected a point of shape ({self.dim},) or (B, {self.dim}), "
                             f"got {shape}")
        return x

    def _run(self, x: np.ndarray, out: np.ndarray, value: bool) -> np.ndarray:
        """The kernel on points already checked by :meth:`points`; fills all of ``out``."""
        kernel = _mark_one if x.ndim == 1 else _mark_batch
        if kernel(self._nodes, self._boxes, x, out, value) < 0:
            raise ValueError("the point has a NaN coordinate")
        return out

    def mark(self, x: np.ndarray, out: np.ndarray, value: bool) -> np.ndarray:
        """Fill ``out`` with ``not value``, then ``value`` for each label with a box containing
        x; returns out."""
        x = self.points(x)
        if out.shape != x.shape[:-1] + (self.n_labels,) or out.dtype != np.bool_:
            raise ValueError(f"out must be bool of shape {x.shape[:-1] + (self.n_labels,)}")
        return self._run(x, out, value)

    def hits(self, x: np.ndarray) -> np.ndarray:
        """(n_labels,) or (B, n_labels) bool: True where a box with that label contains x."""
        x = self.points(x)
        return self._run(x, np.empty(x.shape[:-1] + (self.n_labels,), dtype=bool), True)

    def hits_linear(self, x: np.ndarray) -> np.ndarray:
        """The same answer for one point by testing every box (the paper's linear search)."""
        x = self.points(x)
        if x.ndim != 1:
            raise ValueError("hits_linear takes one point")
        if np.isnan(x).any():
            raise ValueError("the point has a NaN coordinate")
        out = np.empty(self.n_labels, dtype=bool)
        _scan_one(self.lo, self.hi, self.labels, x, out, True)
        return out
