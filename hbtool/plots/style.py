"""Shared figure helpers: headless backend, figure creation, saving."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402


def new_axes(nrows: int = 1, ncols: int = 1, figsize: tuple[float, float] = (7.0, 4.5), **kw):
    """A new figure and its axes (no pyplot state is kept after saving).

    Examples
    --------
    >>> import matplotlib.pyplot as plt
    >>> from hbtool.plots.style import new_axes
    >>> fig, axes = new_axes(1, 2, figsize=(6.0, 3.0))
    >>> len(fig.axes), axes.shape, fig.get_size_inches().tolist()
    (2, (2,), [6.0, 3.0])
    >>> plt.close(fig)
    """
    fig, ax = plt.subplots(nrows, ncols, figsize=figsize, **kw)
    return fig, ax


def figure_for(ax, **kw):
    """(figure, axes): a new figure when ``ax`` is None, else the figure ``ax`` belongs to.

    Examples
    --------
    >>> import matplotlib.pyplot as plt
    >>> from hbtool.plots.style import figure_for
    >>> fig, ax = figure_for(None)                 # a new figure
    >>> same_fig, same_ax = figure_for(ax)         # the figure of an existing axes
    >>> same_fig is fig, same_ax is ax
    (True, True)
    >>> plt.close(fig)
    """
    if ax is None:
        return new_axes(**kw)
    return ax.figure, ax


def save_figure(fig, path: str | Path) -> Path:
    """Save ``fig`` as PNG (parent folders created) and close it.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> import matplotlib.pyplot as plt
    >>> from hbtool.plots.style import new_axes, save_figure
    >>> fig, ax = new_axes()
    >>> _ = ax.plot([0, 1], [0, 1])
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = save_figure(fig, Path(tmp) / "figures" / "line.png")
    ...     saved = path.name, path.stat().st_size > 0
    >>> saved, plt.fignum_exists(fig.number)       # the figure is closed
    (('line.png', True), False)
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if fig.get_layout_engine() is None:  # a figure made with a layout engine keeps it
        fig.tight_layout()
    fig.savefig(p, dpi=120)
    plt.close(fig)
    return p
