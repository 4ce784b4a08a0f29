"""Plots for reports and the demo (matplotlib, headless Agg backend)."""
from __future__ import annotations

from pathlib import Path
from typing import Dict, Sequence, Tuple

import numpy as np


def pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plotted_lines(fig) -> Dict[str, np.ndarray]:
    """Every labelled line of ``fig`` as drawn: ``"<axes index>:<label>"`` ->
    ``(n, 2)`` or ``(n, 3)`` points, read back from the artists."""
    lines = {}
    for index, ax in enumerate(fig.axes):
        for line in ax.get_lines():
            label = line.get_label()
            if not label or label.startswith("_"):
                continue
            data = np.column_stack(line.get_data_3d()) if hasattr(line, "get_data_3d") else line.get_xydata()
            lines[f"{index}:{label.replace('/', '|')}"] = np.asarray(data, float)
    return lines


def save_figure(fig, path: Path, dpi: int = 110) -> Dict[str, np.ndarray]:
    """Write ``path`` (PNG) and, beside it, ``<stem>_data.npz`` holding the
    plotted lines (``plotted_lines``), so a figure's numbers can be checked and
    re-plotted; closes the figure and returns the lines."""
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    lines = plotted_lines(fig)
    np.savez(path.with_name(f"{path.stem}_data.npz"), **lines)
    pyplot().close(fig)
    return lines


def draw_obstacle(ax, ob, color="tab:red"):
    u, v = np.mgrid[0:2 * np.pi:24j, 0:np.pi:12j]
    unit = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1)
    dirs = unit.reshape(-1, 3)
    surface = ob.to_world(dirs * ob._ray_length(dirs)[:, None]).reshape(unit.shape)
    ax.plot_surface(surface[..., 0], surface[..., 1], surface[..., 2], color=color, alpha=0.35,
                    linewidth=0)


def plot_paths(path: Path, demo=None, runs: Dict[str, np.ndarray] = None,
               obstacles: Sequence = (), title: str = ""):
    """3-D paths (demo, unrolled DMPs, executed paths) with the obstacles."""
    plt = pyplot()
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    if demo is not None:
        ax.plot(*np.asarray(demo).T, color="0.6", lw=3, label="demonstration")
    for name, y in (runs or {}).items():
        ax.plot(*np.asarray(y).T, lw=1.6, label=name)
    for ob in obstacles:
        draw_obstacle(ax, ob)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize=8)
    try:
        ax.set_box_aspect((1, 1, 1))
        span = max(np.ptp(ax.get_xlim3d()), np.ptp(ax.get_ylim3d()), np.ptp(ax.get_zlim3d()))
        mids = [np.mean(ax.get_xlim3d()), np.mean(ax.get_ylim3d()), np.mean(ax.get_zlim3d())]
        ax.set_xlim3d(mids[0] - span / 2, mids[0] + span / 2)
        ax.set_ylim3d(mids[1] - span / 2, mids[1] + span / 2)
        ax.set_zlim3d(mids[2] - span / 2, mids[2] + span / 2)
    except AttributeError:
        pass
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def plot_clearance(path: Path, series: Dict[str, Tuple[np.ndarray, np.ndarray]],
                   extra: Dict[str, Tuple[np.ndarray, np.ndarray]] = None, extra_label: str = ""):
    """Clearance over time per run (and an optional second panel, e.g. |C_t|)."""
    plt = pyplot()
    rows = 2 if extra else 1
    fig, axes = plt.subplots(rows, 1, figsize=(7, 3.2 * rows), sharex=True, squeeze=False)
    ax = axes[0, 0]
    for name, (t, c) in series.items():
        ax.plot(t, 1000 * np.asarray(c), label=name)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylabel("clearance [mm]")
    ax.legend(fontsize=8)
    if extra:
        for name, (t, c) in extra.items():
            axes[1, 0].plot(t, c, label=name)
        axes[1, 0].set_ylabel(extra_label)
        axes[1, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)
