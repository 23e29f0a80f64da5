"""Verdict maps: a 2-D slice of a property's region coloured by sub-area verdict.

The sub-areas partition the region, and a result lists those not proven safe; so the
region's boxes are drawn green (safe) and the listed sub-areas that meet the slice are
drawn over them, red where proven unsafe and grey where undecided. Counterexamples lying
in a drawn sub-area are marked. Axes are in the spec's element names and raw units.
matplotlib is imported on first use (the ``plot`` extra), with the Agg backend.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ivspec.engine.result import PropertyResult
from ivspec.errors import Diagnostic, IvspecError
from ivspec.report.common import percent

SAFE, UNSAFE, UNDECIDED = "#4caf50", "#e53935", "#9e9e9e"


@dataclass(frozen=True)
class Slice:
    """What a verdict map draws, in network units."""

    dims: tuple[int, int]
    at: dict[int, float]
    """Network-unit value of every input not plotted."""
    region_lo: np.ndarray
    """(r, n) the property's boxes that meet the slice."""
    region_hi: np.ndarray
    lo: np.ndarray
    """(k, n) the sub-areas not proven safe that meet the slice."""
    hi: np.ndarray
    proven: np.ndarray
    """(k,) bool: proven unsafe (else undecided)."""
    points: np.ndarray
    """(c, n) counterexamples inside a drawn sub-area."""


def region_centre(result: PropertyResult) -> np.ndarray:
    """Centre of the bounding box of the property's region, network units."""
    lo = np.concatenate([case.lo for case in result.problem.cases]).min(axis=0)
    hi = np.concatenate([case.hi for case in result.problem.cases]).max(axis=0)
    return (lo + hi) / 2


def slice_of(result: PropertyResult, dims: tuple[int, int], at: Mapping[int, float]) -> Slice:
    """The boxes, sub-areas and counterexamples of ``result`` that meet the slice.

    ``at`` gives the other inputs' network-unit values; missing ones take the region's centre.
    """
    n = result.problem.n_inputs
    centre = region_centre(result)
    fixed = {d: float(at.get(d, centre[d])) for d in range(n) if d not in dims}
    other = np.array(sorted(fixed), dtype=np.int64)
    values = np.array([fixed[d] for d in other], dtype=np.float64)

    def meets(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        if len(other) == 0:
            return np.ones(len(lo), dtype=bool)
        return np.all((lo[:, other] <= values) & (values <= hi[:, other]), axis=1)

    region_lo = np.concatenate([case.lo for case in result.problem.cases])
    region_hi = np.concatenate([case.hi for case in result.problem.cases])
    keep = meets(region_lo, region_hi)
    lo = np.asarray(result.unsafe_lo, dtype=np.float64).reshape(-1, n)
    hi = np.asarray(result.unsafe_hi, dtype=np.float64).reshape(-1, n)
    drawn = meets(lo, hi)
    lo, hi = lo[drawn], hi[drawn]
    proven = np.asarray(result.unsafe_proven, dtype=bool).reshape(-1)[drawn]
    points = np.array([c.input for c in result.counterexamples], dtype=np.float64).reshape(-1, n)
    if len(points) and len(lo):
        inside = np.all((points[:, None, :] >= lo[None]) & (points[:, None, :] <= hi[None]), axis=2)
        points = points[inside.any(axis=1)]
    else:
        points = points[:0]
    return Slice(dims, fixed, region_lo[keep], region_hi[keep], lo, hi, proven, points)


def _raw_rects(result: PropertyResult, lo: np.ndarray, hi: np.ndarray, dims: tuple[int, int]):
    a, b = result.problem.raw_inputs(lo), result.problem.raw_inputs(hi)
    rlo, rhi = np.minimum(a, b)[:, list(dims)], np.maximum(a, b)[:, list(dims)]
    return [
        [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
        for (x0, y0), (x1, y1) in zip(rlo.tolist(), rhi.tolist(), strict=True)
    ]


def _label(result: PropertyResult, d: int) -> str:
    problem = result.problem
    units = problem.input_units
    unit = units[d] if len(units) == problem.n_inputs and units[d] else ""
    return f"{problem.input_names[d]} ({unit})" if unit else problem.input_names[d]


def _pyplot():
    """matplotlib.pyplot on the Agg backend, or an IvspecError naming the ``plot`` extra."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:
        raise IvspecError(
            f"plotting needs matplotlib ({exc}); install it with: pip install 'ivspec[plot]'"
        ) from exc
    return plt


def image_formats() -> tuple[str, ...]:
    """The file suffixes (without the dot) matplotlib can save to, sorted."""
    plt = _pyplot()
    fig = plt.figure()
    try:
        return tuple(sorted(fig.canvas.get_supported_filetypes()))
    finally:
        plt.close(fig)


def check_image_path(path: str | Path) -> None:
    """Raise an IvspecError unless ``path`` can take an image: a supported suffix (E907),
    not a folder, in an existing writable folder (E906). Call it before a long run."""
    path = Path(path)
    if path.is_dir():
        raise IvspecError(
            Diagnostic(
                "E906",
                f"cannot write {path}: it is a folder",
                help="give the image's file name, e.g. map.png",
            )
        )
    formats = image_formats()
    suffix = path.suffix.lower().lstrip(".")
    if suffix not in formats:
        got = f"suffix {path.suffix!r}" if path.suffix else "no suffix"
        raise IvspecError(
            Diagnostic(
                "E907",
                f"cannot tell the image type of {path}: {got}",
                help=f"end the name with one of: {', '.join('.' + f for f in formats)}",
            )
        )
    parent = path.parent
    if not parent.is_dir():
        raise IvspecError(Diagnostic("E906", f"cannot write {path}: no folder {parent}"))
    if not os.access(parent, os.W_OK):
        raise IvspecError(
            Diagnostic("E906", f"cannot write {path}: folder {parent} is not writable")
        )


def plot_verdict_map(
    result: PropertyResult,
    dims: tuple[int, int],
    path: str | Path,
    *,
    at: Mapping[int, float] | None = None,
    title: str | None = None,
) -> Slice:
    """Draw the verdict map of ``result`` on inputs ``dims`` at ``at`` and save it to ``path``.

    The image format follows the file's suffix (PNG, SVG, PDF). Returns what was drawn.
    """
    plt = _pyplot()
    from matplotlib.collections import PolyCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    shown = slice_of(result, dims, at or {})
    problem = result.problem
    fig, ax = plt.subplots(figsize=(6.4, 5.6), dpi=120)
    edge = {"edgecolors": "white", "linewidths": 0.3}
    ax.add_collection(
        PolyCollection(
            _raw_rects(result, shown.region_lo, shown.region_hi, dims),
            facecolors=SAFE,
            edgecolors="none",
        )
    )
    colours = np.where(shown.proven, UNSAFE, UNDECIDED).tolist()
    ax.add_collection(
        PolyCollection(_raw_rects(result, shown.lo, shown.hi, dims), facecolors=colours, **edge)
    )
    if len(shown.points):
        raw = problem.raw_inputs(shown.points)
        ax.scatter(
            raw[:, dims[0]], raw[:, dims[1]], marker="x", c="black", s=36, linewidths=1.5, zorder=3
        )

    boxes = _raw_rects(result, shown.region_lo, shown.region_hi, dims)
    if boxes:
        corners = np.array(boxes).reshape(-1, 2)
        (x0, y0), (x1, y1) = corners.min(axis=0), corners.max(axis=0)
        pad_x = (x1 - x0) * 0.03 or 0.5
        pad_y = (y1 - y0) * 0.03 or 0.5
        ax.set_xlim(x0 - pad_x, x1 + pad_x)
        ax.set_ylim(y0 - pad_y, y1 + pad_y)
    ax.set_xlabel(_label(result, dims[0]))
    ax.set_ylabel(_label(result, dims[1]))
    raw_centre = problem.raw_inputs(
        np.array([shown.at.get(d, 0.0) for d in range(problem.n_inputs)])
    )
    fixed = ", ".join(f"{problem.input_names[d]}={raw_centre[d]:.4g}" for d in sorted(shown.at))
    volume = result.volume
    head = title or (
        f"{result.name}: {result.verdict.name} (safe {percent(volume.safe)}, "
        f"unsafe {percent(volume.unsafe)}, undecided {percent(volume.undecided)})"
    )
    ax.set_title(f"{head}\n{fixed}" if fixed else head, fontsize=10)
    handles = [
        Patch(facecolor=SAFE, label="proven safe"),
        Patch(facecolor=UNSAFE, label="proven unsafe"),
        Patch(facecolor=UNDECIDED, label="undecided"),
        Line2D([], [], marker="x", color="black", linestyle="none", label="counterexample"),
    ]
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.12),
        ncol=4,
        fontsize=8,
        frameon=False,
    )
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return shown
