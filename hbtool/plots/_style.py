"""Shared figure helpers: headless backend, figure creation, saving."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402


def new_axes(nrows: int = 1, ncols: int = 1, figsize: tuple[float, float] = (7.0, 4.5), **kw):
    """A new figure and its axes (no pyplot state is kept after saving)."""
    fig, ax = plt.subplots(nrows, ncols, figsize=figsize, **kw)
    return fig, ax


def figure_for(ax, **kw):
    """(figure, axes): a new figure when ``ax`` is None, else the figure ``ax`` belongs to."""
    if ax is None:
        return new_axes(**kw)
    return ax.figure, ax


def save_figure(fig, path: str | Path) -> Path:
    """Save ``fig`` as PNG (parent folders created) and close it."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if fig.get_layout_engine() is None:  # a figure made with a layout engine keeps it
        fig.tight_layout()
    fig.savefig(p, dpi=120)
    plt.close(fig)
    return p
