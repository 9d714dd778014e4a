"""Pictures of a threat forecast: diffusion, no-fly zones and particle tracks.

:func:`plot_diffusion_sequence` shows the diffused probability of each threat at a few
times (the paper's Fig. 19; diffusion of eqs. 17–18), one row per threat, each row zoomed
on that threat's whole forecast so growth and drift are visible.
:func:`plot_zone_boundaries` shows the final no-fly zone boundaries over the terrain (the
paper's Fig. 20; zones of sec. 3.2.4), the area swept by each zone over the horizon, the
threats' observed positions and headings, and a zoomed panel per threat.
:func:`plot_particle_tracks` shows a sample of the Monte Carlo particle tracks per threat.
:func:`plot_distance_fields` shows the distance fields the cost reads (Remark 2) at a few
times, with each threat's R_max iso-line, and :func:`plot_forecast_sweep` a per-threat
quantity over time for several values of a forecast option (a sensitivity sweep).
:func:`forecast_figures` writes all three for a scenario and its
:class:`~uah_jax.threats.Forecast` as PNGs. The plotting functions take NumPy arrays and
only draw; boundary cells come from :func:`uah_jax.threats.zones.zone_boundary`. Given
``geo=scenario.geo`` (as :func:`forecast_figures` passes it), every map and zoomed panel
also gets the WGS84 lat/lon graticule of its own limits
(:func:`~uah_jax.plot.graticule.geo_graticule`). How the
forecast is built is described in ``docs/model.md`` §4 (zones and their boundary: §4.4).
"""

from __future__ import annotations

import os

import numpy as np

from uah_jax.plot.graticule import geo_graticule
from uah_jax.plot.style import (
    THREAT_CYCLE,
    draw_relief,
    finish_map_axes,
    map_and_panels,
    map_extent,
    pyplot,
    save_figure,
    threat_label,
)
from uah_jax.threats.zones import zone_boundary

__all__ = ["plot_diffusion_sequence", "plot_zone_boundaries", "plot_particle_tracks",
           "plot_distance_fields", "plot_forecast_sweep", "forecast_figures"]


def _grid_xy(shape, extent):
    h, w = shape
    x0, x1, y0, y1 = extent
    return np.linspace(x0, x1, w), np.linspace(y0, y1, h)


def _window(mask, extent, margin_km=None, min_km=None):
    """Square (x0, x1, y0, y1) window around the True cells of ``mask [H, W]``, with a
    margin of 4 km and at least 16 km wide, or 2 % and 8 % of the map's larger side when
    less (a 5 km island gets a 0.1 km margin and a 0.4 km window, not a 16 km one)."""
    side = max(extent[1] - extent[0], extent[3] - extent[2])
    margin_km = min(4.0, 0.02 * side) if margin_km is None else margin_km
    min_km = min(16.0, 0.08 * side) if min_km is None else min_km
    xs, ys = _grid_xy(mask.shape, extent)
    ii, jj = np.nonzero(mask)
    if ii.size == 0:
        return extent
    cx = 0.5 * (xs[jj.min()] + xs[jj.max()])
    cy = 0.5 * (ys[ii.min()] + ys[ii.max()])
    half = 0.5 * max(xs[jj.max()] - xs[jj.min()], ys[ii.max()] - ys[ii.min()]) + margin_km
    half = max(half, 0.5 * min_km)
    return (cx - half, cx + half, cy - half, cy + half)


def _pick_times(n_slices, n_times):
    return np.unique(np.linspace(0, n_slices - 1, max(1, n_times)).round().astype(int))


def _active(n, active):
    return [k for k in range(n) if active is None or bool(active[k])]


def plot_diffusion_sequence(prob, times, extent, *, n_times=5, kinds=None, active=None,
                            decades=4.0, title=None, fig=None, geo=None):
    """Diffused probability of every threat at ``n_times`` times (paper Fig. 19).

    The forecast starts as one node holding probability 1 and spreads over hundreds of
    nodes of a few per cent each, so on a linear scale every later panel would look
    empty: each row's colour scale is logarithmic, from the row's largest value down
    ``decades`` powers of ten (smaller values, and zeros, take the lowest colour), and
    each row is zoomed on the nodes inside that range.

    Args:
        prob: ``[K, S, H, W]`` probabilities per node.
        times: ``[S]`` slice times, h.
        extent: ``(x_min, x_max, y_min, y_max)`` km of the grid's nodes.
        n_times: columns (evenly spaced slices, first and last included).
        kinds: ``[K]`` type names or codes (labels and colours).
        active: ``[K]`` bool; inactive (padded) threats are skipped.
        decades: the colour scale's range in powers of ten (> 0); ``None``: a linear
            scale from 0 to the row's largest value.
        title: figure title.
        fig: a figure to draw into (default: a new one).
        geo: the scenario's :class:`~uah_jax.geo.Geo` (``scenario.geo``): each panel
            gets the WGS84 lat/lon graticule of its own window
            (:func:`~uah_jax.plot.graticule.geo_graticule`); ``None``: km axes only.

    Returns:
        The matplotlib ``Figure``: one row of axes per active threat, one column per time.
    """
    from matplotlib.colors import LogNorm, Normalize

    if decades is not None and not float(decades) > 0:
        raise ValueError(f"`decades` (={decades!r}) must be > 0 or None")
    plt = pyplot()
    prob = np.asarray(prob, np.float64)
    times = np.asarray(times, np.float64)
    k_all = _active(prob.shape[0], active)
    cols = _pick_times(prob.shape[1], n_times)
    if fig is None:
        fig = plt.figure(figsize=(2.6 * len(cols) + 1.2, 2.5 * len(k_all) + 0.8),
                         constrained_layout=True)
    axes = fig.subplots(len(k_all), len(cols), squeeze=False, sharex="row", sharey="row")
    cmap = plt.get_cmap("magma_r")
    cmap = cmap.with_extremes(bad=cmap(0.0))  # zeros on the log scale
    for r, k in enumerate(k_all):
        vmax = float(prob[k, cols].max()) or 1.0
        if decades is None:
            norm, floor = Normalize(0.0, vmax), 0.0
        else:
            floor = vmax * 10.0 ** -float(decades)
            norm = LogNorm(floor, vmax, clip=True)
        win = _window(np.any(prob[k, cols] > floor, axis=0), extent)
        for c, s in enumerate(cols):
            ax = axes[r, c]
            im = ax.imshow(prob[k, s], origin="lower", extent=extent, cmap=cmap, norm=norm,
                           interpolation="nearest")
            ax.set_xlim(win[0], win[1])
            ax.set_ylim(win[2], win[3])
            ax.set_aspect("equal")
            ax.tick_params(labelsize=7, labelleft=c == 0)
            if r == 0:
                ax.set_title(f"t = {times[s] * 60:.0f} min", fontsize=9)
            if c == 0:
                name, colour = threat_label(k, kinds)
                ax.set_ylabel(f"{name}\ny (km)", fontsize=8, color=colour)
            if r == len(k_all) - 1:
                ax.set_xlabel("x (km)", fontsize=8)
            geo_graticule(ax, geo)
        fig.colorbar(im, ax=axes[r, :], shrink=0.9, pad=0.01, label="probability per node")
    fig.suptitle(title or "Diffusion of the predicted threat distribution", fontsize=11)
    return fig


def _zone_layers(ax, zones_k, extent, colour, final_lw=1.6):
    xs, ys = _grid_xy(zones_k.shape[1:], extent)
    swept = np.any(zones_k, axis=0)
    if swept.any():
        ax.contourf(xs, ys, swept.astype(float), levels=[0.5, 1.5], colors=[colour],
                    alpha=0.25)
    final = zones_k[-1].astype(float)
    if final.any():
        ax.contour(xs, ys, final, levels=[0.5], colors=[colour], linewidths=final_lw)


def plot_zone_boundaries(zones, heights, extent, *, times=None, kinds=None, active=None,
                         starts=None, headings_deg=None, radius=None, title=None, fig=None,
                         geo=None):
    """Final no-fly zone boundaries over the terrain (paper Fig. 20).

    Draws, per threat: the area swept by its zone over the horizon (light fill), the
    boundary of its zone at the last slice (line), its observed position and heading
    (marker and arrow) and, if ``radius`` is given, R_max around the final zone (dashed).
    Below the map, one zoomed panel per threat marks the boundary cells of the final zone
    (:func:`~uah_jax.threats.zones.zone_boundary`) as squares.

    Args:
        zones: ``[K, S, H, W]`` bool zones.
        heights: ``[H, W]`` terrain heights, m.
        extent: ``(x_min, x_max, y_min, y_max)`` km.
        times: ``[S]`` slice times, h (for the title).
        kinds: ``[K]`` type names or codes (labels and colours).
        active: ``[K]`` bool; inactive (padded) threats are skipped.
        starts: ``[K, 2]`` observed positions, km.
        headings_deg: ``[K]`` observed headings, degrees.
        radius: ``[K]`` R_max, km.
        title: figure title.
        fig: a figure to draw into.
        geo: the scenario's :class:`~uah_jax.geo.Geo` (``scenario.geo``): the map and
            each zoomed panel get the WGS84 lat/lon graticule of their own limits
            (:func:`~uah_jax.plot.graticule.geo_graticule`); ``None``: km axes only.

    Returns:
        The matplotlib ``Figure``. In the zoomed panel of threat ``k`` the boundary cells
        are the line with gid ``"zone-boundary-{k}"`` (vertices at the cells' nodes).
    """
    plt = pyplot()
    zones = np.asarray(zones, bool)
    k_all = _active(zones.shape[0], active)
    fig, gs, ax, ncol = map_and_panels(plt, len(k_all), fig)
    draw_relief(ax, heights, extent)
    xs, ys = _grid_xy(zones.shape[2:], extent)
    for k in k_all:
        name, colour = threat_label(k, kinds)
        _zone_layers(ax, zones[k], extent, colour)
        if starts is not None:
            ax.plot(starts[k][0], starts[k][1], "o", ms=5, mfc="white", mec=colour, mew=1.5)
            ax.annotate(str(k + 1), (starts[k][0], starts[k][1]), xytext=(5, 5),
                        textcoords="offset points", fontsize=8, color="k")
            if headings_deg is not None:
                a = np.radians(headings_deg[k])
                ax.annotate("", xy=(starts[k][0] + 0.05 * (extent[1] - extent[0]) * np.cos(a),
                                    starts[k][1] + 0.05 * (extent[3] - extent[2]) * np.sin(a)),
                            xytext=(starts[k][0], starts[k][1]),
                            arrowprops=dict(arrowstyle="->", color=colour, lw=1.2))
        if radius is not None and zones[k, -1].any():
            ii, jj = np.nonzero(zones[k, -1])
            cx, cy = xs[jj].mean(), ys[ii].mean()
            ax.add_patch(plt.Circle((cx, cy), float(radius[k]), fill=False, ls="--",
                                    color=colour, lw=1.0))
        ax.plot([], [], color=colour, lw=2, label=name)
    finish_map_axes(ax, extent)
    geo_graticule(ax, geo)
    t_end = "" if times is None else f" at t = {float(np.asarray(times)[-1]) * 60:.0f} min"
    ax.set_title("final no-fly zone boundaries (line), area swept over the horizon (fill)"
                 + (", R_max (dashed)" if radius is not None else ""), fontsize=9)
    boundary = zone_boundary(zones[:, -1])
    for n, k in enumerate(k_all):
        zx = fig.add_subplot(gs[1 + n // ncol, n % ncol])
        draw_relief(zx, heights, extent)
        name, colour = threat_label(k, kinds)
        _zone_layers(zx, zones[k], extent, colour)
        ii, jj = np.nonzero(boundary[k])
        zx.plot(xs[jj], ys[ii], "s", ms=2.0, color=colour, gid=f"zone-boundary-{k}")
        if starts is not None:
            zx.plot(starts[k][0], starts[k][1], "o", ms=4, mfc="white", mec="k")
        win = _window(np.any(zones[k], axis=0), extent)
        zx.set_xlim(win[0], win[1])
        zx.set_ylim(win[2], win[3])
        zx.set_aspect("equal")
        zx.set_title(name, fontsize=8, color=colour)
        zx.tick_params(labelsize=7)
        geo_graticule(zx, geo)
    fig.suptitle(title or f"Dynamic no-fly zones{t_end}", fontsize=11)
    return fig


def plot_particle_tracks(tracks_x, tracks_y, heights, extent, *, n_tracks=25, kinds=None,
                         active=None, seed=0, title=None, fig=None, geo=None):
    """A random sample of particle tracks per threat, over the terrain.

    Args:
        tracks_x: ``[K, S, P]`` particle x positions, km.
        tracks_y: ``[K, S, P]`` particle y positions, km.
        heights: ``[H, W]`` terrain heights, m.
        extent: ``(x_min, x_max, y_min, y_max)`` km.
        n_tracks: tracks drawn per threat.
        kinds: ``[K]`` type names or codes (labels and colours).
        active: ``[K]`` bool; inactive (padded) threats are skipped.
        seed: NumPy seed of the sample.
        title: figure title.
        fig: a figure to draw into.
        geo: the scenario's :class:`~uah_jax.geo.Geo` (``scenario.geo``): the map and
            each zoomed panel get the WGS84 lat/lon graticule of their own limits
            (:func:`~uah_jax.plot.graticule.geo_graticule`); ``None``: km axes only.

    Returns:
        The matplotlib ``Figure``.
    """
    plt = pyplot()
    tx = np.asarray(tracks_x, np.float64)
    ty = np.asarray(tracks_y, np.float64)
    heights = np.asarray(heights, np.float64)
    k_all = _active(tx.shape[0], active)
    rng = np.random.default_rng(seed)
    fig, gs, ax, ncol = map_and_panels(plt, len(k_all), fig)
    draw_relief(ax, heights, extent)
    picks = {}
    for k in k_all:
        picks[k] = rng.choice(tx.shape[2], size=min(n_tracks, tx.shape[2]), replace=False)
        name, colour = threat_label(k, kinds)
        for p in picks[k]:
            ax.plot(tx[k, :, p], ty[k, :, p], color=colour, lw=0.6, alpha=0.6)
        ax.plot(tx[k, -1, picks[k]], ty[k, -1, picks[k]], ".", ms=2, color=colour)
        ax.plot([], [], color=colour, lw=2, label=name)
    finish_map_axes(ax, extent)
    geo_graticule(ax, geo)
    ax.set_title(f"{n_tracks} sampled particle tracks per threat (dots: final positions)",
                 fontsize=9)
    for n, k in enumerate(k_all):
        zx = fig.add_subplot(gs[1 + n // ncol, n % ncol])
        draw_relief(zx, heights, extent)
        name, colour = threat_label(k, kinds)
        for p in picks[k]:
            zx.plot(tx[k, :, p], ty[k, :, p], color=colour, lw=0.7, alpha=0.7)
        zx.plot(tx[k, 0, 0], ty[k, 0, 0], "o", ms=4, mfc="white", mec="k")
        x_lo, x_hi = tx[k].min(), tx[k].max()
        y_lo, y_hi = ty[k].min(), ty[k].max()
        half = max(x_hi - x_lo, y_hi - y_lo, 8.0) / 2 + 2.0
        cx, cy = (x_lo + x_hi) / 2, (y_lo + y_hi) / 2
        zx.set_xlim(cx - half, cx + half)
        zx.set_ylim(cy - half, cy + half)
        zx.set_aspect("equal")
        zx.set_title(name, fontsize=8, color=colour)
        zx.tick_params(labelsize=7)
        geo_graticule(zx, geo)
    fig.suptitle(title or "Monte Carlo particle tracks", fontsize=11)
    return fig


def plot_distance_fields(distance, heights, extent, *, times=None, radius=None, kinds=None,
                         active=None, n_times=3, vmax_km=None, title=None, fig=None,
                         geo=None):
    """Distance to the nearest no-fly zone at ``n_times`` times (Remark 2; §4.5).

    Each panel shows, at one slice, the horizontal distance d_b (km) from every node to
    the nearest zone node of any active threat (the minimum over threats, 0 inside a
    zone; dark near a zone, light far from it), the zones themselves (white), and for
    each threat the iso-line ``d_b = R_max`` of its own field (threat colour): a path
    point inside that line is not clear of the threat (:func:`uah_jax.assess`).

    Args:
        distance: ``[K, S, H, W]`` distances, km (``Forecast.distance``).
        heights: ``[H, W]`` terrain heights, m (contours under the field).
        extent: ``(x_min, x_max, y_min, y_max)`` km.
        times: ``[S]`` slice times, h (panel titles).
        radius: ``[K]`` R_max, km (iso-lines; none when ``None``).
        kinds: ``[K]`` type names or codes (labels and colours).
        active: ``[K]`` bool; inactive (padded) threats are skipped.
        n_times: panels (evenly spaced slices, first and last included).
        vmax_km: top of the colour scale (default: twice the largest R_max, or the
            largest finite distance).
        title: figure title.
        fig: a figure to draw into.
        geo: the scenario's :class:`~uah_jax.geo.Geo` (``scenario.geo``): each panel
            gets the WGS84 lat/lon graticule (:func:`~uah_jax.plot.graticule.geo_graticule`);
            ``None``: km axes only.

    Returns:
        The matplotlib ``Figure``: one map axes per picked slice (in time order), each
        with one image, the minimum over active threats of ``distance`` at that slice;
        the first holds the legend.
    """
    plt = pyplot()
    d = np.asarray(distance, np.float64)
    heights = np.asarray(heights, np.float64)
    k_all = _active(d.shape[0], active)
    cols = _pick_times(d.shape[1], n_times)
    if fig is None:
        fig = plt.figure(figsize=(4.2 * len(cols) + 1.0, 4.6), constrained_layout=True)
    axes = fig.subplots(1, len(cols), squeeze=False)[0]
    xs, ys = _grid_xy(d.shape[2:], extent)
    if vmax_km is None:
        finite = d[k_all][np.isfinite(d[k_all])]
        vmax_km = (2.0 * float(np.max(np.asarray(radius)[k_all])) if radius is not None
                   else float(finite.max()) if finite.size else 1.0)
    for ax, s in zip(axes, cols):
        nearest = np.min(d[k_all, s], axis=0) if k_all else np.full(d.shape[2:], np.inf)
        im = ax.imshow(nearest, origin="lower", extent=extent, cmap="bone", vmin=0.0,
                       vmax=vmax_km, interpolation="nearest")
        if np.ptp(heights) > 0:
            ax.contour(xs, ys, heights, levels=6, colors="k", linewidths=0.3, alpha=0.35)
        inside = (nearest <= 0).astype(float)
        if inside.any():
            ax.contourf(xs, ys, inside, levels=[0.5, 1.5], colors=["white"], alpha=0.9)
        for k in k_all:
            name, colour = threat_label(k, kinds)
            if radius is not None and np.any(d[k, s] <= float(radius[k])):
                ax.contour(xs, ys, d[k, s], levels=[float(radius[k])], colors=[colour],
                           linewidths=1.4)
            ax.plot([], [], color=colour, lw=2, label=f"{name}: d_b = R_max")
        finish_map_axes(ax, extent)
        if ax is not axes[0]:
            ax.get_legend().remove()
        if times is not None:
            ax.set_title(f"t = {float(np.asarray(times)[s]) * 60:.0f} min", fontsize=9)
        geo_graticule(ax, geo)
    fig.colorbar(im, ax=list(axes), shrink=0.85, label="distance to the nearest zone d_b (km)")
    fig.suptitle(title or "Distance fields of the dynamic no-fly zones (zones in white)",
                 fontsize=11)
    return fig


def plot_forecast_sweep(times, values, labels, *, kinds=None, active=None, ylabel="",
                        title=None, fig=None):
    """A per-threat quantity over time for several values of a swept option.

    One panel per active threat, one line per swept value (in ``labels`` order). With a
    batch axis (e.g. forecasts from several keys) the line is the mean over the batch
    and a band spans its minimum to maximum, showing the Monte Carlo spread.

    Args:
        times: ``[S]`` slice times, h.
        values: ``[V, K, S]``, or ``[V, B, K, S]`` with a batch axis.
        labels: ``[V]`` legend labels, one per swept value.
        kinds: ``[K]`` type names or codes (panel titles).
        active: ``[K]`` bool; inactive (padded) threats are skipped.
        ylabel: y-axis label (e.g. ``"zone area (km²)"``).
        title: figure title.
        fig: a figure to draw into.

    Returns:
        The matplotlib ``Figure``: one axes per active threat whose first ``V`` lines
        are the (mean) curves, in ``labels`` order, over ``times`` in minutes.

    Raises:
        ValueError: if ``values`` is not 3- or 4-dimensional, or ``labels`` and
            ``values`` disagree in length.
    """
    plt = pyplot()
    v = np.asarray(values, np.float64)
    if v.ndim == 3:
        v = v[:, None]
    if v.ndim != 4:
        raise ValueError(f"`values` must be [V, K, S] or [V, B, K, S], got shape "
                         f"{np.shape(values)}")
    labels = list(labels)
    if len(labels) != v.shape[0]:
        raise ValueError(f"`labels` has {len(labels)} entries for {v.shape[0]} swept values")
    minutes = 60.0 * np.asarray(times, np.float64)
    k_all = _active(v.shape[2], active)
    ncol = min(max(len(k_all), 1), 4)
    nrow = int(np.ceil(max(len(k_all), 1) / ncol))
    if fig is None:
        fig = plt.figure(figsize=(3.6 * ncol + 0.6, 2.9 * nrow + 0.5), constrained_layout=True)
    axes = fig.subplots(nrow, ncol, squeeze=False).ravel()
    for ax in axes[len(k_all):]:
        ax.set_visible(False)
    for ax, k in zip(axes, k_all):
        band = []
        for i, lab in enumerate(labels):
            colour = THREAT_CYCLE[i % len(THREAT_CYCLE)]
            ax.plot(minutes, v[i, :, k].mean(axis=0), color=colour, lw=1.6, label=lab)
            if v.shape[1] > 1:
                band.append((v[i, :, k].min(axis=0), v[i, :, k].max(axis=0), colour))
        for lo, hi, colour in band:
            ax.fill_between(minutes, lo, hi, color=colour, alpha=0.2, lw=0)
        name, colour = threat_label(k, kinds)
        ax.set_title(name, fontsize=9, color=colour)
        ax.set_xlabel("t (min)", fontsize=8)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    if k_all:
        axes[0].legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def forecast_figures(scenario, forecast, out_dir, *, n_times=5, n_tracks=25, dpi=110):
    """Writes the three forecast pictures of ``forecast`` (of ``scenario``) as PNGs.

    Each PNG is written atomically (a temporary file, then ``os.replace``), so a failure
    never leaves a partial picture under the final name. A georeferenced
    scenario (``scenario.geo``) gets the WGS84 lat/lon graticule on every map and zoomed
    panel (:func:`~uah_jax.plot.graticule.geo_graticule`).

    Args:
        scenario: the :class:`~uah_jax.Scenario` that was forecast.
        forecast: its :class:`~uah_jax.threats.Forecast` (the dense ``prob`` and ``zones``
            are read once each).
        out_dir: output folder (created if missing).
        n_times: columns of the diffusion picture.
        n_tracks: particle tracks drawn per threat.
        dpi: resolution of the PNGs.

    Returns:
        The written paths: ``{name}_diffusion.png``, ``{name}_zones.png`` and
        ``{name}_tracks.png`` in ``out_dir``, ``name`` being the scenario's name.

    Raises:
        OSError: if ``out_dir`` cannot be created or written.
    """
    plt = pyplot()
    os.makedirs(out_dir, exist_ok=True)
    # The forecast's own grid (coarser than the terrain's on a fine DEM, and then up to
    # a cell past the map's edge): the relief is drawn on it too, so every layer agrees.
    from uah_jax.threats.forecast import forecast_grid

    cell = float(np.asarray(getattr(forecast, "cell_km", scenario.cell_km)))
    if abs(cell - scenario.cell_km) <= 1e-6 * scenario.cell_km:
        extent, heights = map_extent(scenario), np.asarray(scenario.heights(), np.float64)
    else:
        extent = forecast.extent
        heights = np.asarray(forecast_grid(scenario, cell).heights, np.float64)
    kinds = [t.kind for t in scenario.threats]
    k = len(kinds)
    active = np.asarray(forecast.active)[:k]
    times = np.asarray(forecast.times, np.float64)
    prob = np.asarray(forecast.prob)[:k]
    zones = np.asarray(forecast.zones)[:k]
    tx = np.asarray(forecast.tracks.x)[:k]
    ty = np.asarray(forecast.tracks.y)[:k]
    heading = np.asarray(forecast.tracks.heading)[:k]
    radius = np.asarray(forecast.radius)[:k]
    name = scenario.name
    geo = getattr(scenario, "geo", None)
    figures = (
        ("diffusion", lambda: plot_diffusion_sequence(
            prob, times, extent, n_times=n_times, kinds=kinds, active=active,
            title=f"{name}: diffusion of the predicted threat distribution (eqs. 17-18)",
            geo=geo)),
        ("zones", lambda: plot_zone_boundaries(
            zones, heights, extent, times=times, kinds=kinds, active=active,
            starts=np.stack([tx[:, 0, 0], ty[:, 0, 0]], -1),
            headings_deg=45.0 * heading[:, 0, 0], radius=radius,
            title=f"{name}: dynamic no-fly zones at t = {times[-1] * 60:.0f} min", geo=geo)),
        ("tracks", lambda: plot_particle_tracks(
            tx, ty, heights, extent, n_tracks=n_tracks, kinds=kinds, active=active,
            title=f"{name}: Monte Carlo particle tracks ({tx.shape[2]} per threat)",
            geo=geo)),
    )
    out = []
    for suffix, draw in figures:
        fig = draw()
        try:
            out.append(save_figure(fig, os.path.join(out_dir, f"{name}_{suffix}.png"), dpi=dpi))
        finally:
            plt.close(fig)
    return out
