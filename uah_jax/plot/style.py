"""The one place for the look of every picture: colours, labels, layouts, terrain, files.

Threat colours are keyed by :data:`uah_jax.scenario.THREAT_KINDS`; paths cycle through
:data:`PATH_COLOURS`. :func:`pyplot` picks the non-interactive Agg backend unless pyplot
is already in use. :func:`map_and_panels` lays out the whole map with zoomed panels
below it (zones are a few km across on maps of hundreds of km), :func:`finish_map_axes`
finishes a map view, :func:`draw_relief` and :func:`draw_terrain` draw the height map,
:func:`ground_height` samples it bilinearly with NumPy (as :meth:`uah_jax.Terrain.height`
does with JAX), and :func:`save_figure` writes a PNG atomically. Everything here takes
NumPy arrays; nothing runs JAX.
"""

from __future__ import annotations

import os
import sys

import numpy as np

from uah_jax._io import atomic_write
from uah_jax.scenario import THREAT_KINDS
from uah_jax.terrain import ground_height  # re-exported: the plots sample the relief with it

__all__ = [
    "THREAT_COLOURS", "THREAT_CYCLE", "PATH_COLOURS", "pyplot", "finish_map_axes",
    "map_and_panels", "draw_relief", "draw_terrain", "threat_label", "map_extent",
    "ground_height", "save_figure",
]

#: Colour of each threat type, keyed by the names of ``uah_jax.scenario.THREAT_KINDS``.
THREAT_COLOURS = dict(zip(THREAT_KINDS, ("tab:blue", "tab:red", "tab:orange")))
#: Colours of threats without a known type (by index).
THREAT_CYCLE = ("tab:blue", "tab:red", "tab:orange", "tab:green", "tab:purple", "tab:brown",
                "tab:pink", "tab:olive", "tab:cyan", "tab:gray")
#: Colours of paths, in the order they are drawn.
PATH_COLOURS = ("magenta", "black", "cyan", "tab:purple", "tab:brown", "tab:gray")


def pyplot():
    """``matplotlib.pyplot``, on the Agg backend unless a backend is already chosen.

    Agg is selected only when pyplot has not been imported yet and ``MPLBACKEND`` is not
    set, so an interactive session (a notebook, a GUI) keeps its own backend and figures.

    Returns:
        The ``matplotlib.pyplot`` module.
    """
    if "matplotlib.pyplot" not in sys.modules and not os.environ.get("MPLBACKEND"):
        import matplotlib

        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def finish_map_axes(ax, extent):
    """Finishes a map view in km: limits, equal aspect, axis labels, legend upper left.

    Args:
        ax: a matplotlib ``Axes``.
        extent: ``(x_min, x_max, y_min, y_max)`` km.
    """
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (km)")
    ax.set_ylabel("y (km)")
    ax.legend(loc="upper left", fontsize=8, framealpha=0.85)


def map_and_panels(plt, n_panels: int, fig=None):
    """A figure with the whole map on top and up to 6 zoomed panels per row below.

    Args:
        plt: the pyplot module (see :func:`pyplot`).
        n_panels: number of zoomed panels.
        fig: a figure to lay out (default: a new one sized for the panels).

    Returns:
        ``(fig, gridspec, map_axes, n_columns)``; panel ``n`` goes in
        ``gridspec[1 + n // n_columns, n % n_columns]``.
    """
    ncol = max(1, min(n_panels, 6))
    nrow = int(np.ceil(n_panels / ncol))
    if fig is None:
        fig = plt.figure(figsize=(max(9.0, 2.4 * ncol), 9.0 + 2.6 * nrow),
                         constrained_layout=True)
    gs = fig.add_gridspec(1 + nrow, ncol, height_ratios=[3.4] + [1.0] * nrow)
    return fig, gs, fig.add_subplot(gs[0, :]), ncol


def draw_relief(ax, heights, extent):
    """Light grey relief with contours, so coloured overlays stand out on it.

    Args:
        ax: a matplotlib ``Axes``.
        heights: ``[H, W]`` terrain heights, m (row = y).
        extent: ``(x_min, x_max, y_min, y_max)`` km.
    """
    h = np.asarray(heights, np.float64)
    lo, hi = min(0.0, h.min()), max(h.max(), 1.0)
    ax.imshow(h, origin="lower", extent=extent, cmap="Greys", vmin=lo - 0.15 * (hi - lo),
              vmax=lo + 1.9 * (hi - lo), interpolation="bilinear")
    if np.ptp(h) > 0:
        ax.contour(h, levels=8, origin="lower", extent=extent, colors="k", linewidths=0.3,
                   alpha=0.45)


def draw_terrain(ax, heights, extent):
    """Coloured height map with contours (the scenario picture's background).

    Args:
        ax: a matplotlib ``Axes``.
        heights: ``[H, W]`` terrain heights, m (row = y).
        extent: ``(x_min, x_max, y_min, y_max)`` km.

    Returns:
        The ``AxesImage`` (for a colour bar).
    """
    h = np.asarray(heights, np.float64)
    im = ax.imshow(h, origin="lower", extent=extent, cmap="terrain", vmin=min(0.0, h.min()),
                   vmax=max(h.max() * 1.15, 1.0), interpolation="bilinear")
    if np.ptp(h) > 0:
        ax.contour(h, levels=8, origin="lower", extent=extent, colors="k", linewidths=0.3,
                   alpha=0.5)
    return im


def threat_label(k: int, kinds=None) -> tuple[str, str]:
    """Legend label and colour of threat ``k``.

    Args:
        k: threat index (0-based; labels count from 1).
        kinds: ``[K]`` type names or integer codes (indices into ``THREAT_KINDS``), or
            ``None`` for unnamed threats.

    Returns:
        ``(label, colour)``.
    """
    if kinds is None:
        return f"threat {k + 1}", THREAT_CYCLE[k % len(THREAT_CYCLE)]
    kind = kinds[k] if isinstance(kinds[k], str) else THREAT_KINDS[int(kinds[k])]
    return f"{k + 1}: {kind}", THREAT_COLOURS.get(kind, THREAT_CYCLE[k % len(THREAT_CYCLE)])


def map_extent(scenario) -> tuple[float, float, float, float]:
    """``(x_min, x_max, y_min, y_max)`` km of a scenario's map (its terrain nodes)."""
    x0, x1, y0, y1, _, _ = scenario.bounds
    return (x0, x1, y0, y1)


def save_figure(fig, path, *, dpi: int = 110) -> str:
    """Writes ``fig`` as a PNG at ``path`` atomically.

    The picture goes to a temporary file in the same folder, then ``os.replace`` moves it
    into place (:func:`uah_jax._io.atomic_write`), so ``path`` is either the complete new
    picture or untouched.

    Args:
        fig: a matplotlib ``Figure``.
        path: destination file (its folder must exist).
        dpi: resolution.

    Returns:
        ``path``.

    Raises:
        OSError: if the folder cannot be written.
    """
    return atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=dpi))
