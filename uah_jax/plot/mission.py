"""Pictures of a mission record (matplotlib; NumPy and the record in, figures out).

* :func:`plot_mission_3d`: terrain, the threats' ranges, the no-fly zones' outlines,
  every plan and the flown track in 3-D (the paper's Figs. 22/27);
* :func:`plot_replanning`: top view of the replanning sequence: plans, the flown track,
  the collision warning points, the threats' true tracks and the no-fly zones' outlines
  (Figs. 21/26);
* :func:`plot_convergence`: best-so-far cost per iteration of the pre-plan and of every
  replan (Figs. 23/28);
* :func:`plot_exposure`: the strategies' true exposure side by side;
* :func:`mission_figures` writes them as PNGs.

The record of a georeferenced scenario (``scenario["terrain"]["geo"]``) gets its WGS84
lat/lon graticule (:func:`~uah_jax.plot.graticule.geo_graticule`): exact lines with
labels on the top and right edges of the top view, the same lines draped over the
terrain and labelled at their east and north ends in 3-D. Nothing here runs JAX: the
record (:class:`~uah_jax.mission.Mission`) holds NumPy arrays.
"""

from __future__ import annotations

import os

import numpy as np

from uah_jax.georef import Geo
from uah_jax.plot.graticule import geo_graticule
from uah_jax.plot.style import (
    draw_relief,
    finish_map_axes,
    ground_height,
    pyplot,
    save_figure,
    threat_label,
)

__all__ = ["plot_mission_3d", "plot_replanning", "plot_convergence", "plot_exposure",
           "plot_paired",
           "mission_figures"]

_PRE = "tab:red"
_FLOWN = "gold"
_WARN = "limegreen"
_ZONE = "crimson"


def _extent(mission):
    b = mission.scenario["bounds"]
    return (b[0], b[1], b[2], b[3])


def _geo(mission):
    """The record's :class:`~uah_jax.geo.Geo` (its scenario dict's ``terrain.geo``), or
    ``None``."""
    g = (mission.scenario.get("terrain") or {}).get("geo")
    if g is None or isinstance(g, Geo):
        return g
    return Geo(**g)


def _plan_colours(n):
    import matplotlib

    cmap = matplotlib.colormaps["cool"]
    return [_PRE] + [cmap(i / max(n - 2, 1)) for i in range(n - 1)]


def _circle(ax, x, y, r, **kw):
    a = np.linspace(0, 2 * np.pi, 90)
    return ax.plot(x + r * np.cos(a), y + r * np.sin(a), **kw)


def _zone_rings(mission):
    """Per zone, ``(label, [rings [R, 2]])`` from the record's scenario (docs/model.md
    §10.5)."""
    zones = mission.scenario.get("zones", ())
    return [(f"no-fly zone {z.get('name') or j + 1}",
             [np.asarray(r, np.float64) for poly in z["polygons"] for r in poly])
            for j, z in enumerate(zones)]


def plot_replanning(mission, heights, *, ax=None):
    """Top view of the replanning sequence (Figs. 21/26).

    Args:
        mission: a :class:`~uah_jax.mission.Mission`.
        heights: ``[H, W]`` terrain heights, m.
        ax: an ``Axes`` to draw on (default: a new figure).

    Returns:
        The ``Figure``; a georeferenced record's map has the lat/lon graticule.
    """
    plt = pyplot()
    if ax is None:
        fig, ax = plt.subplots(figsize=(9.5, 9.0), constrained_layout=True)
    else:
        fig = ax.figure
    ext = _extent(mission)
    draw_relief(ax, heights, ext)
    cols = _plan_colours(len(mission.plans))
    for p, c in zip(mission.plans, cols):
        w = np.asarray(p.waypoints)
        lab = p.label if p.index < 3 or p.index == len(mission.plans) - 1 else None
        ax.plot(w[:, 0], w[:, 1], "--", color=c, lw=1.3 if p.index == 0 else 1.0,
                marker=".", ms=3, label=lab)
    tr = np.asarray(mission.track_xyz)
    ax.plot(tr[:, 0], tr[:, 1], "-", color="k", lw=3.2, alpha=0.6)
    ax.plot(tr[:, 0], tr[:, 1], "-", color=_FLOWN, lw=2.0, label="flown track")
    wp = mission.warning_points
    if len(wp):
        ax.plot(wp[:, 0], wp[:, 1], "o", color=_WARN, mec="k", ms=7,
                label=f"collision warning points ({len(wp)})")
    txy = np.asarray(mission.threat_xy)
    if mission.plans and mission.plans[0].field_kind == "forecast":
        zd = np.asarray(mission.plans[0].zone_disc)  # [K, S, 3]
        picks = sorted({0, zd.shape[1] // 2, zd.shape[1] - 1})
        for k in range(zd.shape[0]):
            _, c = threat_label(k, mission.kinds)
            for j, sl in enumerate(picks):
                cx, cy, rz = zd[k, sl]
                if rz > 0:
                    ax.add_patch(plt.Circle((cx, cy), rz, color=c, alpha=0.12, lw=0,
                                            label="pre-plan forecast zones (start, middle, "
                                            "end)" if k == 0 and j == 0 else None))
    for k in range(txy.shape[0]):
        lab, c = threat_label(k, mission.kinds)
        r = float(mission.radius[k])
        ax.plot(txy[k, :, 0], txy[k, :, 1], "-", color=c, lw=2.0, label=f"{lab} (true track)")
        ax.plot(*txy[k, 0], "^", color=c, mec="k", ms=8)
        ax.plot(*txy[k, -1], "v", color=c, mec="k", ms=8)
        _circle(ax, *txy[k, 0], r, color=c, lw=0.8, ls=":", alpha=0.9)
        _circle(ax, *txy[k, -1], r, color=c, lw=1.3, alpha=0.9)
    for lab, rings in _zone_rings(mission):
        for i, ring in enumerate(rings):
            ax.plot(ring[:, 0], ring[:, 1], "-", color=_ZONE, lw=1.6,
                    label=lab if i == 0 else None)
    s, t = mission.scenario["start"], mission.scenario["target"]
    ax.plot(s[0], s[1], "s", color="white", mec="k", ms=9, label="S")
    ax.plot(t[0], t[1], "*", color="white", mec="k", ms=14, label="T")
    ax.set_title(f"{mission.scenario['name']}: strategy {mission.strategy!r}, "
                 f"{mission.n_replans} replans ({mission.status}); circles: R_max at the "
                 "true start (dotted) and end (solid)", fontsize=9)
    finish_map_axes(ax, ext)
    ax.legend(loc="upper left", fontsize=7, framealpha=0.85, ncol=2)
    geo_graticule(ax, _geo(mission))
    return fig


def plot_mission_3d(mission, heights, *, stride=None):
    """3-D view of terrain, threat ranges, plans and the flown track (Figs. 22/27).

    Args:
        mission: a :class:`~uah_jax.mission.Mission`.
        heights: ``[H, W]`` terrain heights, m.
        stride: terrain subsampling (default: ~60 nodes per side).

    Returns:
        The ``Figure``. A georeferenced record's view has the exact WGS84 parallels and
        meridians draped 5 m over the terrain, each labelled at its east or north end
        (3-D axes have no secondary axes; the km ticks stay).
    """
    plt = pyplot()
    h = np.asarray(heights, np.float64)
    ext = _extent(mission)
    hh, ww = h.shape
    st = stride or max(1, max(hh, ww) // 60)
    xs = np.linspace(ext[0], ext[1], ww)[::st]
    ys = np.linspace(ext[2], ext[3], hh)[::st]
    X, Y = np.meshgrid(xs, ys)
    fig = plt.figure(figsize=(11, 8.5), constrained_layout=True)
    ax = fig.add_subplot(projection="3d")
    ax.plot_surface(X, Y, h[::st, ::st], cmap="terrain", alpha=0.55, linewidth=0,
                    antialiased=False, vmin=min(0.0, h.min()), vmax=max(h.max() * 1.15, 1.0))
    cell = (ext[1] - ext[0]) / (ww - 1)
    gh = lambda x, y: ground_height(h, x, y, x_min=ext[0], y_min=ext[2], cell_km=cell)  # noqa: E731
    txy = np.asarray(mission.threat_xy)
    a = np.linspace(0, 2 * np.pi, 60)
    for k in range(txy.shape[0]):
        lab, c = threat_label(k, mission.kinds)
        r = float(mission.radius[k])
        x, y = txy[k, -1]
        cx, cy = x + r * np.cos(a), y + r * np.sin(a)
        ax.plot(cx, cy, gh(cx, cy) + 5, color=c, lw=1.5, label=f"{lab}: R_max at the end")
        ax.plot(txy[k, :, 0], txy[k, :, 1], gh(txy[k, :, 0], txy[k, :, 1]) + 5, color=c,
                lw=2.5)
    for lab, rings in _zone_rings(mission):
        for i, ring in enumerate(rings):
            ax.plot(ring[:, 0], ring[:, 1], gh(ring[:, 0], ring[:, 1]) + 5, color=_ZONE,
                    lw=1.6, label=lab if i == 0 else None)
    for p, c in zip(mission.plans, _plan_colours(len(mission.plans))):
        w = np.asarray(p.waypoints)
        ax.plot(w[:, 0], w[:, 1], w[:, 2], "--", color=c, lw=1.0,
                label=p.label if p.index < 2 else None)
    tr = np.asarray(mission.track_xyz)
    ax.plot(tr[:, 0], tr[:, 1], tr[:, 2], "-", color="k", lw=2.4, label="flown track")
    wp = mission.warning_points
    if len(wp):
        ax.scatter(wp[:, 0], wp[:, 1], wp[:, 2], color=_WARN, edgecolor="k", s=30,
                   depthshade=False, label="warning points")
    s, t = mission.scenario["start"], mission.scenario["target"]
    ax.scatter([s[0], t[0]], [s[1], t[1]], [s[2], t[2]], color="white", edgecolor="k", s=60,
               depthshade=False)
    ax.set_xlim(ext[0], ext[1])
    ax.set_ylim(ext[2], ext[3])
    ax.set_xlabel("x (km)")
    ax.set_ylabel("y (km)")
    ax.set_zlabel("z (m)")
    ax.view_init(elev=38, azim=-115)
    geo_graticule(ax, _geo(mission), z=lambda x, y: gh(x, y) + 5.0)
    ax.set_title(f"{mission.scenario['name']}: plans and flown track ({mission.strategy})",
                 fontsize=10)
    ax.legend(loc="upper left", fontsize=7)
    return fig


def plot_convergence(mission, *, max_panels=12):
    """Convergence curves of the pre-plan and every replan (Figs. 23/28).

    Args:
        mission: a :class:`~uah_jax.mission.Mission`.
        max_panels: at most this many panels (the pre-plan and the last replans beyond).

    Returns:
        The ``Figure``.
    """
    plt = pyplot()
    plans = list(mission.plans)
    if len(plans) > max_panels:
        plans = plans[:1] + plans[-(max_panels - 1):]
    n = max(len(plans), 1)
    ncol = min(n, 4)
    nrow = int(np.ceil(n / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.4 * ncol, 2.7 * nrow), squeeze=False,
                             constrained_layout=True)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    for ax, p in zip(axes.ravel(), plans):
        hist = np.asarray(p.history, np.float64)
        it = np.arange(1, len(hist) + 1)
        ok = np.isfinite(hist) & (hist > 0)
        ax.plot(it[ok], hist[ok], color=_PRE if p.index == 0 else "tab:blue", lw=1.5)
        if 1 <= p.iterations <= len(hist):
            ax.axvline(p.iterations, color="k", ls=":", lw=0.8)
        if ok.any() and hist[ok].max() / max(hist[ok].min(), 1e-12) > 20:
            ax.set_yscale("log")
        ax.set_title(f"{p.label}: {p.iterations} it., {p.solve_s:.2f} s"
                     + (" (kept previous)" if p.kept_previous else ""), fontsize=8)
        ax.set_xlabel("iteration", fontsize=8)
        ax.set_ylabel("best J", fontsize=8)
        ax.tick_params(labelsize=7)
    fig.suptitle(f"{mission.scenario['name']}: convergence (dotted: iterations to converge)",
                 fontsize=10)
    return fig


def plot_exposure(comparison, *, title=""):
    """The strategies' true exposure, fraction of exposed worlds and path length.

    Args:
        comparison: ``{strategy: {"mean_time_min", "frac_exposed", "path_length_km",
            "worlds", ...}}`` (from :func:`uah_jax.mission.compare_strategies`).
        title: figure title.

    Returns:
        The ``Figure``.
    """
    plt = pyplot()
    names = list(comparison)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8), constrained_layout=True)
    cols = ["tab:gray", "tab:blue", "tab:red", "tab:green"][:len(names)]
    for ax, key, lab in zip(axes, ("mean_time_min", "frac_exposed", "path_length_km"),
                            ("mean true exposure (min within R_max)",
                             "fraction of worlds with any exposure", "path length (km)")):
        vals = [comparison[s][key] for s in names]
        bars = ax.bar(names, vals, color=cols)
        for b, v in zip(bars, vals):
            ax.annotate(f"{v:.2f}", (b.get_x() + b.get_width() / 2, b.get_height()),
                        ha="center", va="bottom", fontsize=8)
        ax.set_title(lab, fontsize=9)
        ax.tick_params(axis="x", labelsize=8, rotation=15)
    worlds = ", ".join(f"{s}: {comparison[s]['worlds']}" for s in names)
    fig.suptitle((title + "  " if title else "") + f"worlds per strategy: {worlds}",
                 fontsize=9)
    return fig


def plot_paired(comparison, *, title="", metrics=("exposure_min", "length_km")):
    """Every world's measure per strategy, with the mean and its 95 % interval.

    The strategies flew the same worlds (:func:`uah_jax.mission.compare_worlds`), so a
    line joins each world's values across the strategies (faint): a strategy that is
    better in every world shows as lines that all fall towards it, which the means alone
    do not show.

    Args:
        comparison: a :class:`~uah_jax.mission.WorldComparison`, or ``{strategy:
            ManyMissions}``.
        title: figure title.
        metrics: measures of :meth:`~uah_jax.mission.ManyMissions.per_world` to draw.

    Returns:
        The ``Figure``.
    """
    plt = pyplot()
    results = getattr(comparison, "results", comparison)
    names = list(results)
    pw = {s: results[s].per_world() for s in names}
    labels = {"exposure_min": "true exposure (min within R_max)",
              "exposure_km": "true exposure (km within R_max)", "length_km": "length flown (km)",
              "replans": "replans", "compute_s": "planning compute (s)"}
    fig, axes = plt.subplots(1, len(metrics), figsize=(5.2 * len(metrics), 3.8),
                             constrained_layout=True, squeeze=False)
    cols = ["tab:gray", "tab:blue", "tab:red", "tab:green"]
    xs = np.arange(len(names), dtype=float)
    rng = np.random.default_rng(0)  # a fixed jitter: the same picture every time
    for ax, metric in zip(axes[0], metrics):
        vals = np.stack([pw[s][metric] for s in names])  # [S, W]
        n = vals.shape[1]
        jit = rng.uniform(-0.12, 0.12, n)
        if n <= 400:
            ax.plot(xs[:, None] + jit[None, :], vals, color="0.6", lw=0.3, alpha=0.4,
                    zorder=1)
        for i in range(len(names)):
            ax.scatter(xs[i] + jit, vals[i], s=4, color=cols[i % len(cols)], alpha=0.5,
                       zorder=2, linewidths=0)
            m = float(np.mean(vals[i]))
            se = float(np.std(vals[i], ddof=1) / np.sqrt(n)) if n > 1 else 0.0
            ax.errorbar(xs[i] + 0.3, m, yerr=1.96 * se, fmt="o", color="k", ms=4,
                        capsize=3, zorder=3)
            ax.annotate(f"{m:.3g}", (xs[i] + 0.36, m), fontsize=7, va="center")
        ax.set_xticks(xs, names, fontsize=8, rotation=15)
        ax.set_title(labels.get(metric, metric), fontsize=9)
        ax.set_xlim(-0.5, len(names) - 0.2)
    fig.suptitle((title + "  " if title else "")
                 + f"{vals.shape[1]} worlds, the same for every strategy (dots: worlds; "
                 "black: mean ± 1.96 SE)", fontsize=9)
    return fig


def mission_figures(mission, heights, out_dir, *, comparison=None, dpi=110):
    """Writes the mission's pictures as PNGs (each atomically).

    Args:
        mission: a :class:`~uah_jax.mission.Mission`.
        heights: ``[H, W]`` terrain heights, m.
        out_dir: an existing folder.
        comparison: optional strategy comparison for :func:`plot_exposure`.
        dpi: resolution.

    Returns:
        The paths written: ``<name>_mission3d.png``, ``<name>_replanning.png``,
        ``<name>_convergence.png`` (and ``<name>_exposure.png``).
    """
    plt = pyplot()
    name = mission.scenario["name"]
    jobs = [("mission3d", lambda: plot_mission_3d(mission, heights)),
            ("replanning", lambda: plot_replanning(mission, heights)),
            ("convergence", lambda: plot_convergence(mission))]
    if comparison:
        jobs.append(("exposure", lambda: plot_exposure(comparison, title=name)))
    out = []
    for suffix, make in jobs:
        fig = make()
        try:
            out.append(save_figure(fig, os.path.join(out_dir, f"{name}_{suffix}.png"), dpi=dpi))
        finally:
            plt.close(fig)
    return out
