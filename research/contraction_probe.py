"""Probe: split a partly credited box where its safe halfspace leaves the box, not at the
midpoint (issue 20). Deterministic runs at a fixed number of sub-areas, model B.

    .venv/bin/python research/contraction_probe.py --subareas 80000 --thresh 0.25
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from ivspec.api import check  # noqa: E402
from ivspec.engine import measure as ms  # noqa: E402
from ivspec.engine.volume import positive_share  # noqa: E402

ORIGINAL = ms.children
THRESH = [0.25]


def contraction(lo, hi, c, k):
    """(dim, point, fraction): along each input, where the halfspace c.x + k > 0 covers a
    whole slab [t, hi] (c_d > 0) or [lo, t] (c_d < 0) of the box; the largest slab."""
    lo_t, hi_t = c * lo, c * hi
    mins = np.minimum(lo_t, hi_t)
    total = mins.sum(axis=1, keepdims=True) + k[:, None]
    rest = total - mins  # the minimum of the other terms, plus k
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -rest / c  # c_d x_d + rest > 0 past t
        width = hi - lo
        frac = np.where(c > 0, (hi - t) / width, np.where(c < 0, (t - lo) / width, 0.0))
    frac = np.nan_to_num(np.clip(frac, 0.0, 1.0))
    frac[width <= 0] = 0.0
    d = np.argmax(frac, axis=1)
    rows = np.arange(lo.shape[0])
    return d, t[rows, d], frac[rows, d], c[rows, d] > 0


def children(box, dims):
    n = box["lo"].shape[0]
    if n == 0:
        return ORIGINAL(box, dims)
    lo, hi = box["lo"], box["hi"]
    has = box["safe"] > 0
    d, t, frac, pos = contraction(lo, hi, box["sc"], box["sk"])
    use = has & (frac >= THRESH[0]) & (frac < 1.0)
    kids = ORIGINAL(box, dims)
    rows = np.flatnonzero(use)
    if not rows.size:
        return kids
    # redo these boxes' children: split on d at t (the H side a whole slab)
    clo, chi = kids["lo"], kids["hi"]
    a, b = 2 * rows, 2 * rows + 1
    clo[a], chi[a] = lo[rows], hi[rows]
    clo[b], chi[b] = lo[rows], hi[rows]
    dd = d[rows]
    tt = t[rows]
    chi[a, dd] = tt
    clo[b, dd] = tt
    width = hi[rows, dd] - lo[rows, dd]
    f_low = (tt - lo[rows, dd]) / width
    w = box["weight"][rows]
    kids["weight"][a] = w * f_low
    kids["weight"][b] = w * (1.0 - f_low)
    kids["depth"][a] = box["depth"][rows] + 1
    kids["depth"][b] = box["depth"][rows] + 1
    for i in (a, b):
        kids["safe"][i] = box["safe"][rows]
        share = positive_share(box["sc"][rows], box["sk"][rows], clo[i], chi[i])
        kids["safe"][i] = np.minimum(kids["weight"][i] * share * ms.CREDIT_SLACK, box["safe"][rows])
    kids["unsafe"][a] = 0.0
    kids["unsafe"][b] = 0.0
    return kids


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--subareas", type=int, default=80000)
    ap.add_argument("--thresh", type=float, nargs="+", default=[0.25])
    ap.add_argument("--props", nargs="+", default=["theta_0L", "theta_4L", "theta_2R", "theta_5L"])
    args = ap.parse_args()
    model, spec = REPO / "examples/panda/model_b.onnx", REPO / "specs/panda_workspace.ivs"
    for th in [None, *args.thresh]:
        ms.children = ORIGINAL if th is None else children
        THRESH[0] = th if th is not None else 0.0
        row = []
        t0 = time.perf_counter()
        for p in args.props:
            r = check(
                model,
                spec,
                mode="measure",
                max_subareas=args.subareas,
                properties=[p],
                timeout=600,
                estimate=0,
            )
            res = r.properties[0]
            row.append(f"{p} {100 * res.volume.safe:.1f}%")
        print(
            "midpoint" if th is None else f"contract>={th}",
            " ".join(row),
            f"({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )


if __name__ == "__main__":
    main()
