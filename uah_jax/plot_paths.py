"""Pictures of a scenario and of paths over it (matplotlib only; takes NumPy).

``plot_scenario`` draws the map from above (terrain shading and contours, each threat's
R_max circle coloured by type, S and T) with any number of paths, and beneath it the
altitude profile of each path over the terrain it crosses, with the H_safe floor.
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_scenario", "finish_map_axes", "THREAT_COLOURS"]

THREAT_COLOURS = {"radar": "tab:blue", "missile": "tab:red", "gun": "tab:orange"}
PATH_COLOURS = ("magenta", "black", "cyan", "tab:purple", "tab:brown", "tab:gray")


def finish_map_axes(ax, extent):
    """Map-view axes in km: limits to ``extent = (x0, x1, y0, y1)``, equal aspect, labels,
    legend in the upper left."""
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (km)")
    ax.set_ylabel("y (km)")
    ax.legend(loc="upper left", fontsize=8, framealpha=0.85)


def _terrain_extent(scenario):
    x0, x1, y0, y1, _, _ = scenario.bounds
    return (x0, x1, y0, y1)


def plot_scenario(scenario, paths=None, labels=None, title=None, fig=None):
    """Top view and altitude profile of a scenario with optional paths.

    Args:
        scenario: a :class:`~uah_jax.Scenario`.
        paths: a list of waypoint arrays ``[m, 3]`` (x km, y km, z m), e.g. from
            :func:`~uah_jax.decode`.
        labels: one legend label per path.
        title: figure title (default: the scenario's name).
        fig: a matplotlib figure to draw into (default: a new 9 × 11 in figure).

    Returns:
        The matplotlib ``Figure``.
    """
    import matplotlib

    if fig is None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    paths = [] if paths is None else [np.asarray(p, np.float64) for p in paths]
    labels = labels or [f"path {i + 1}" for i in range(len(paths))]
    if fig is None:
        fig = plt.figure(figsize=(9, 11), constrained_layout=True)
    gs = fig.add_gridspec(2, 1, height_ratios=[3, 1.1])
    ax = fig.add_subplot(gs[0])
    prof = fig.add_subplot(gs[1])

    h = np.asarray(scenario.heights())
    ext = _terrain_extent(scenario)
    im = ax.imshow(h, origin="lower", extent=ext, cmap="terrain", vmin=min(0.0, h.min()),
                   vmax=max(h.max() * 1.15, 1.0), interpolation="bilinear")
    ax.contour(h, levels=8, origin="lower", extent=ext, colors="k", linewidths=0.3, alpha=0.5)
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
    terrain = scenario.terrain_model()
    for i, (p, lab) in enumerate(zip(paths, labels)):
        colour = PATH_COLOURS[i % len(PATH_COLOURS)]
        ax.plot(p[:, 0], p[:, 1], "-o", ms=3, lw=2, color=colour, label=lab)
        # Profile: densify each segment to show the terrain under the path.
        seg = np.linspace(0, 1, 12)[:-1]
        dense = np.concatenate([p[k] + seg[:, None] * (p[k + 1] - p[k])
                                for k in range(len(p) - 1)] + [p[-1:]])
        dist = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(dense[:, :2], axis=0).T))])
        ground = np.asarray(terrain.height(dense[:, 0], dense[:, 1]))
        if i == 0:
            prof.fill_between(dist, 0, ground, color="saddlebrown", alpha=0.4, label="terrain")
            prof.plot(dist, ground + scenario.uah.h_safe, "k:", lw=0.8, label="terrain + H_safe")
        prof.plot(dist, dense[:, 2], color=colour, lw=1.8, label=lab)
    finish_map_axes(ax, ext)
    ax.set_title(title or f"{scenario.name}: terrain, threats (R_max), S and T")
    prof.set_xlabel("horizontal distance along the path (km)")
    prof.set_ylabel("altitude (m)")
    if paths:
        prof.legend(loc="upper right", fontsize=8)
    else:
        prof.text(0.5, 0.5, "no path", ha="center", va="center", transform=prof.transAxes)
    prof.set_ylim(scenario.bounds[4], scenario.bounds[5])
    return fig
