"""The picture of a scenario and of paths over it: the map from above, altitude below.

:func:`plot_scenario` draws the map from above (terrain shading and contours, each
threat's R_max circle coloured by type with its heading, S and T, and the WGS84 lat/lon
graticule of :func:`~uah_jax.plot.graticule.geo_graticule` when the scenario is
georeferenced) with any number of paths, e.g. decoded waypoints (eq. 1), and beneath it
the altitude profile of each path over the terrain it crosses, with the terrain + H_safe
floor below which the collision penalty g3 counts (eq. 37; ``docs/model.md`` §5.8). It
only draws: the ground under a path is sampled from the scenario's height grid with NumPy.
"""

from __future__ import annotations

import numpy as np

from uah_jax.plot.graticule import geo_graticule
from uah_jax.plot.style import (
    PATH_COLOURS,
    THREAT_COLOURS,
    draw_terrain,
    finish_map_axes,
    ground_height,
    map_extent,
    pyplot,
)

__all__ = ["plot_scenario"]

#: Points per path segment in the altitude profile (the segment's start included).
_PROFILE_SAMPLES = 11


def plot_scenario(scenario, paths=None, labels=None, title=None, fig=None):
    """Top view and altitude profile of a scenario with optional paths.

    Args:
        scenario: a :class:`~uah_jax.Scenario`.
        paths: a list of waypoint arrays ``[m, 3]`` (x km, y km, z m), e.g.
            ``numpy.asarray(uah_jax.decode(problem, E))``.
        labels: one legend label per path (default ``path 1``, ``path 2``, ...).
        title: figure title (default: the scenario's name).
        fig: a matplotlib figure to draw into (default: a new 9 × 11 in figure).

    Returns:
        The matplotlib ``Figure``: the map axes first, the profile axes second. Path ``i``
        is the map line labelled ``labels[i]`` whose vertices are its waypoints. With
        ``scenario.geo`` set, the map also has the lat/lon graticule of
        :func:`~uah_jax.plot.graticule.geo_graticule` (lines and secondary axes that
        belong to the map axes, ``fig.axes`` is unchanged); without it, nothing is added.

    Raises:
        ValueError: if a path is not ``[m, 3]`` with ``m >= 2``, or the number of labels
            differs from the number of paths.
    """
    plt = pyplot()
    paths = [] if paths is None else [np.asarray(p, np.float64) for p in paths]
    for i, p in enumerate(paths):
        if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 2:
            raise ValueError(f"`paths[{i}]` must be [m, 3] waypoints with m >= 2, "
                             f"got shape {p.shape}")
    labels = list(labels) if labels is not None else [f"path {i + 1}" for i in range(len(paths))]
    if len(labels) != len(paths):
        raise ValueError(f"`labels` has {len(labels)} entries for {len(paths)} paths")
    if fig is None:
        fig = plt.figure(figsize=(9, 11), constrained_layout=True)
    gs = fig.add_gridspec(2, 1, height_ratios=[3, 1.1])
    ax = fig.add_subplot(gs[0])
    prof = fig.add_subplot(gs[1])

    h = np.asarray(scenario.heights(), np.float64)
    ext = map_extent(scenario)
    im = draw_terrain(ax, h, ext)
    fig.colorbar(im, ax=ax, shrink=0.8, label="terrain height (m)")
    seen = set()
    for t in scenario.threats:
        colour = THREAT_COLOURS[t.kind]
        lab = t.kind if t.kind not in seen else None
        seen.add(t.kind)
        ax.add_patch(plt.Circle((t.x, t.y), t.radius_km, fill=True, alpha=0.15, color=colour))
        ax.add_patch(plt.Circle((t.x, t.y), t.radius_km, fill=False, lw=1.5, color=colour,
                                label=lab))
        ang = np.radians(t.heading_deg)
        ax.annotate("", xy=(t.x + 0.3 * t.radius_km * np.cos(ang),
                            t.y + 0.3 * t.radius_km * np.sin(ang)), xytext=(t.x, t.y),
                    arrowprops=dict(arrowstyle="->", color=colour, lw=1.5))
        ax.plot(t.x, t.y, marker="^", color=colour, ms=7, mec="k")
    ax.plot(*scenario.start[:2], marker="o", color="lime", ms=10, mec="k", label="start S",
            ls="none")
    ax.plot(*scenario.target[:2], marker="*", color="gold", ms=15, mec="k", label="target T",
            ls="none")
    seg = np.linspace(0.0, 1.0, _PROFILE_SAMPLES + 1)[:-1]
    for i, (p, lab) in enumerate(zip(paths, labels)):
        colour = PATH_COLOURS[i % len(PATH_COLOURS)]
        # past the colours, the same colours dashed: up to 3x as many paths stay distinct
        ls = ("-", "--", ":")[(i // len(PATH_COLOURS)) % 3]
        ax.plot(p[:, 0], p[:, 1], marker="o", ls=ls, ms=3, lw=2, color=colour, label=lab)
        # Profile: densify each segment to show the terrain under the path.
        dense = (p[:-1, None] + seg[:, None] * (p[1:, None] - p[:-1, None])).reshape(-1, 3)
        dense = np.concatenate([dense, p[-1:]])
        dist = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(dense[:, :2], axis=0).T))])
        ground = ground_height(h, dense[:, 0], dense[:, 1], x_min=ext[0], y_min=ext[2],
                               cell_km=scenario.cell_km)
        if i == 0:
            prof.fill_between(dist, 0, ground, color="saddlebrown", alpha=0.4, label="terrain")
            prof.plot(dist, ground + scenario.uah.h_safe, "k:", lw=0.8, label="terrain + H_safe")
        prof.plot(dist, dense[:, 2], color=colour, ls=ls, lw=1.8, label=lab)
    finish_map_axes(ax, ext)
    geo_graticule(ax, getattr(scenario, "geo", None))  # lat/lon when georeferenced
    ax.set_title(title or f"{scenario.name}: terrain, threats (R_max), S and T")
    prof.set_xlabel("horizontal distance along the path (km)")
    prof.set_ylabel("altitude (m)")
    if paths:
        prof.legend(loc="upper right", fontsize=8)
    else:
        prof.text(0.5, 0.5, "no path", ha="center", va="center", transform=prof.transAxes)
    prof.set_ylim(scenario.bounds[4], scenario.bounds[5])
    return fig
