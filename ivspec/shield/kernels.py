"""The shield's numba kernels: a k-d tree over closed, labelled boxes.

A box index answers "which labels have a box containing x?" for a point x.
The tree splits a node's boxes on one dimension at a value ``s``:

    left  = boxes with lo < s, or lo == hi == s     (they meet {x < s}, or sit on s)
    right = boxes with hi > s                        (they meet {x > s})

so only boxes straddling ``s`` (lo < s < hi) are stored twice. A query with
``x[d] < s`` descends left, ``x[d] > s`` right, and ``x[d] == s`` both: every
box containing x is then in a visited leaf, which is scanned with the exact
closed test ``lo <= x <= hi`` in float64. Points on a face shared by two boxes
belong to both.

A box may carry a halfspace ``c . x + k > 0`` where it does not count (a sub-area measure
mode credited in part: that part is proven safe). A query with ``credit`` set skips a box
containing x when :func:`_proven_safe` proves x in its halfspace: the float64 sum, less
a bound on its rounding error and on one rounding of each x_j, still above zero
(docs/shield.md, "Partly credited sub-areas").

The only shield module that imports numba. Kernels are private (``_name``), take
arrays and scalars only, and never use ``fastmath``; ``index.BoxIndex`` validates
its input and calls them. Their numpy twins are in ``reference.py``: ``hits`` (a
linear scan, the answer of ``_mark_one``, ``_mark_batch`` and ``_scan_one``),
``proven_safe`` (of ``_proven_safe``) and ``select`` (of ``_select``); the tests compare
them.
"""

from __future__ import annotations

import numba
import numpy as np

MAX_DEPTH = 60
"""Deepest tree built; queries keep a stack of this many pending nodes."""
_STACK = MAX_DEPTH + 2
_SAMPLE = 255
"""Split candidates are medians of about this many evenly spaced boxes of a node."""
ERROR_UNIT = 2.0**-52
"""Twice float64's unit roundoff: ``(d + 2) * ERROR_UNIT`` bounds, relative to the summed
magnitudes, the rounding of a d-term dot product plus a constant and of one rounding of
each input (docs/shield.md)."""
ERROR_FLOOR = 2.0**-1000
"""What a halfspace's value, less its error bound, must exceed: far above the underflow of
the d products (at most d * 2^-1074)."""


@numba.njit(cache=True)
def _proven_safe(halfspace: np.ndarray, x: np.ndarray) -> bool:
    """True when ``halfspace[:d] . x + halfspace[d] > 0`` holds exactly at x (d = x.size)
    and at every point within one float64 rounding of each x_j: the sum, taken left to
    right from the constant, less ``(d + 2) * ERROR_UNIT`` times the sum of the magnitudes
    of its terms, exceeds ``ERROR_FLOOR``. A constant of -inf (no halfspace), an overflow
    or a NaN gives False."""
    d = x.size
    s = halfspace[d]
    if not s > -np.inf:
        return False
    a = abs(s)
    for j in range(d):
        p = halfspace[j] * x[j]
        s += p
        a += abs(p)
    return s - (d + 2) * ERROR_UNIT * a > ERROR_FLOOR


@numba.njit(cache=True)
def _split_counts(
    a: np.ndarray, b: np.ndarray, m: int, s: np.ndarray, nl: np.ndarray, nr: np.ndarray
) -> None:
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
def _mark_one(nodes, boxes, halfspaces, x, out, value, credit) -> int:
    """``out[:] = not value``, then ``out[label] = value`` for every box containing x (with
    ``credit``: unless its halfspace proves x safe).

    ``nodes`` (m, 4): [dim or -1, left child or leaf start, right child or leaf count, split];
    ``boxes`` (items, 2d + 2): [lo, hi, label, halfspace row or -1] per stored box;
    ``halfspaces`` (h, d + 1): [c, k] per row. Returns -1 if x has a NaN.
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
                row = int(boxes[i, 2 * d + 1])
                if credit and row >= 0 and _proven_safe(halfspaces[row], x):
                    continue
                out[int(boxes[i, 2 * d])] = value
    return 0


@numba.njit(cache=True)
def _mark_batch(nodes, boxes, halfspaces, xs, out, value, credit) -> int:
    """:func:`_mark_one` per row of ``xs`` into the rows of ``out``; -1 if a row has a NaN."""
    status = 0
    for r in range(xs.shape[0]):
        if _mark_one(nodes, boxes, halfspaces, xs[r], out[r], value, credit) < 0:
            status = -1
    return status


@numba.njit(cache=True)
def _scan_one(lo, hi, lab, which, halfspaces, x, out, value) -> int:
    """The linear search the paper's shield does, compiled: every box is tested (a box
    whose halfspace row ``which[i] >= 0`` proves x safe does not count)."""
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
            if which[i] >= 0 and _proven_safe(halfspaces[which[i]], x):
                continue
            out[lab[i]] = value
    return 0
