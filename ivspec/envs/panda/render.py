"""rgb_array rendering of the Panda reaching task with matplotlib (imported lazily)."""

from __future__ import annotations

import numpy as np

from ivspec.envs.panda.constants import WORKSPACE_HIGH, WORKSPACE_LOW
from ivspec.envs.panda.kinematics import frame_origins

_SIZE_IN = 4.0
_DPI = 80


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        from matplotlib.figure import Figure
    except ImportError as exc:  # pragma: no cover - depends on the installation
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            "rendering the Panda env needs matplotlib: pip install 'ivspec[plot]'"
        ) from exc
    return Figure


def render_rgb(q_deg: np.ndarray, target: np.ndarray, trail: np.ndarray) -> np.ndarray:
    """The arm (joint frames as a polyline), the target and the flange's trail so far, as an
    ``(H, W, 3)`` uint8 image."""
    figure_cls = _pyplot()
    fig = figure_cls(figsize=(_SIZE_IN, _SIZE_IN), dpi=_DPI)
    ax = fig.add_subplot(projection="3d")
    arm = frame_origins(np.radians(np.asarray(q_deg, dtype=np.float64)))
    ax.plot(arm[:, 0], arm[:, 1], arm[:, 2], "-o", color="tab:blue", lw=3, ms=3)
    if len(trail) > 1:
        ax.plot(trail[:, 0], trail[:, 1], trail[:, 2], "-", color="tab:gray", lw=1)
    ax.scatter([target[0]], [target[1]], [target[2]], color="tab:red", s=30)
    ax.set_xlim(WORKSPACE_LOW[0], WORKSPACE_HIGH[0])
    ax.set_ylim(WORKSPACE_LOW[1], WORKSPACE_HIGH[1])
    ax.set_zlim(WORKSPACE_LOW[2], WORKSPACE_HIGH[2])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    canvas = _agg_canvas(fig)
    canvas.draw()
    image = np.asarray(canvas.buffer_rgba())[..., :3].copy()
    return image


def _agg_canvas(fig):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    return FigureCanvasAgg(fig)
