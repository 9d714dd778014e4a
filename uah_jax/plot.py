"""Pictures of threat forecasts (matplotlib only; every function takes NumPy arrays).

* :func:`plot_diffusion_sequence` — the diffused probability of each threat at a few
  times (the paper's Fig. 19): one row per threat, one column per time, each row zoomed
  on that threat's whole forecast so growth and drift are visible.
* :func:`plot_zone_boundaries` — the final no-fly zone boundaries over the terrain (the
  paper's Fig. 20), the area swept by each zone over the horizon, the threats' observed
  positions and headings, and a zoomed panel per threat.
* :func:`plot_particle_tracks` — a sample of Monte Carlo particle tracks per threat.
* :func:`forecast_figures` — all three for a scenario and its forecast, written as PNGs.
* :func:`plot_scenario` — the map, threats, S, T and paths with their altitude profiles
  (defined in :mod:`uah_jax.plot_paths`, re-exported here).

Zones are a few km across on maps of hundreds of km, so every figure pairs the whole map
with zoomed panels.
"""

from __future__ import annotations

import os

import numpy as np

from uah_jax.plot_paths import finish_map_axes, plot_scenario  # noqa: E402  (re-export)

__all__ = ["plot_scenario", "plot_diffusion_sequence", "plot_zone_boundaries",
           "plot_particle_tracks", "forecast_figures", "THREAT_COLOURS"]

THREAT_COLOURS = {"radar": "tab:blue", "missile": "tab:red", "gun": "tab:orange"}
_KIND_NAMES = ("radar", "missile", "gun")
_CYCLE = ("tab:blue", "tab:red", "tab:orange", "tab:green", "tab:purple", "tab:brown",
          "tab:pink", "tab:olive", "tab:cyan", "tab:gray")


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _grid_xy(shape, extent):
    h, w = shape
    x0, x1, y0, y1 = extent
    return np.linspace(x0, x1, w), np.linspace(y0, y1, h)


def _window(mask, extent, margin_km=4.0, min_km=16.0):
    """Square (x0, x1, y0, y1) window around the True cells of ``mask [H, W]``."""
    xs, ys = _grid_xy(mask.shape, extent)
    ii, jj = np.nonzero(mask)
    if ii.size == 0:
        return extent
    cx = 0.5 * (xs[jj.min()] + xs[jj.max()])
    cy = 0.5 * (ys[ii.min()] + ys[ii.max()])
    half = 0.5 * max(xs[jj.max()] - xs[jj.min()], ys[ii.max()] - ys[ii.min()]) + margin_km
    half = max(half, 0.5 * min_km)
    return (cx - half, cx + half, cy - half, cy + half)


def _map_and_panels(plt, n_panels, fig=None):
    """A figure with the whole map on top and up to 6 zoomed panels per row below.

    Returns ``(fig, gridspec, map_axes, n_columns)``; panel ``n`` is
    ``gs[1 + n // n_columns, n % n_columns]``.
    """
    ncol = max(1, min(n_panels, 6))
    nrow = int(np.ceil(n_panels / ncol))
    if fig is None:
        fig = plt.figure(figsize=(max(9.0, 2.4 * ncol), 9.0 + 2.6 * nrow),
                         constrained_layout=True)
    gs = fig.add_gridspec(1 + nrow, ncol, height_ratios=[3.4] + [1.0] * nrow)
    return fig, gs, fig.add_subplot(gs[0, :]), ncol


def _label(k, kinds):
    if kinds is None:
        return f"threat {k + 1}", _CYCLE[k % len(_CYCLE)]
    kind = kinds[k] if isinstance(kinds[k], str) else _KIND_NAMES[int(kinds[k])]
    return f"{k + 1}: {kind}", THREAT_COLOURS.get(kind, _CYCLE[k % len(_CYCLE)])


def _pick_times(n_slices, n_times):
    return np.unique(np.linspace(0, n_slices - 1, max(1, n_times)).round().astype(int))


def plot_diffusion_sequence(prob, times, extent, *, n_times=5, kinds=None, active=None,
                            title=None, fig=None):
    """Diffused probability of every threat at ``n_times`` times (paper Fig. 19).

    Args:
        prob: ``[K, S, H, W]`` probabilities per node.
        times: ``[S]`` slice times, h.
        extent: ``(x_min, x_max, y_min, y_max)`` km of the grid's nodes.
        n_times: columns (evenly spaced slices, first and last included).
        kinds: ``[K]`` type names or codes (labels and colours).
        active: ``[K]`` bool; inactive (padded) threats are skipped.
        title: figure title.
        fig: a figure to draw into (default: a new one).

    Returns:
        The matplotlib ``Figure``.
    """
    plt = _plt()
    prob = np.asarray(prob, np.float64)
    times = np.asarray(times, np.float64)
    k_all = [k for k in range(prob.shape[0]) if active is None or bool(active[k])]
    cols = _pick_times(prob.shape[1], n_times)
    if fig is None:
        fig = plt.figure(figsize=(2.6 * len(cols) + 1.2, 2.5 * len(k_all) + 0.8),
                         constrained_layout=True)
    axes = fig.subplots(len(k_all), len(cols), squeeze=False)
    for r, k in enumerate(k_all):
        win = _window(np.any(prob[k] > 0, axis=0), extent)
        vmax = prob[k, cols].max()
        for c, s in enumerate(cols):
            ax = axes[r, c]
            im = ax.imshow(prob[k, s], origin="lower", extent=extent, cmap="magma_r",
                           vmin=0.0, vmax=vmax, interpolation="nearest")
            ax.set_xlim(win[0], win[1])
            ax.set_ylim(win[2], win[3])
            ax.set_aspect("equal")
            ax.tick_params(labelsize=7)
            if r == 0:
                ax.set_title(f"t = {times[s] * 60:.0f} min", fontsize=9)
            if c == 0:
                name, colour = _label(k, kinds)
                ax.set_ylabel(f"{name}\ny (km)", fontsize=8, color=colour)
            if r == len(k_all) - 1:
                ax.set_xlabel("x (km)", fontsize=8)
        fig.colorbar(im, ax=axes[r, :], shrink=0.9, pad=0.01, label="probability per node")
    fig.suptitle(title or "Diffusion of the predicted threat distribution", fontsize=11)
    return fig


def _boundary(mask):
    pad = np.pad(mask, 1)
    inner = pad[:-2, 1:-1] & pad[2:, 1:-1] & pad[1:-1, :-2] & pad[1:-1, 2:]
    return mask & ~inner


def _draw_terrain(ax, heights, extent):
    # Light grey relief, so that the coloured threat overlays stand out on it.
    h = np.asarray(heights, np.float64)
    lo, hi = min(0.0, h.min()), max(h.max(), 1.0)
    ax.imshow(h, origin="lower", extent=extent, cmap="Greys", vmin=lo - 0.15 * (hi - lo),
              vmax=lo + 1.9 * (hi - lo), interpolation="bilinear")
    if np.ptp(h) > 0:
        ax.contour(h, levels=8, origin="lower", extent=extent, colors="k", linewidths=0.3,
                   alpha=0.45)


def _zone_layers(ax, zones_k, extent, colour, final_lw=1.6):
    xs, ys = _grid_xy(zones_k.shape[1:], extent)
    swept = np.any(zones_k, axis=0)
    ax.contourf(xs, ys, swept.astype(float), levels=[0.5, 1.5], colors=[colour], alpha=0.25)
    final = zones_k[-1].astype(float)
    if final.any():
        ax.contour(xs, ys, final, levels=[0.5], colors=[colour], linewidths=final_lw)


def plot_zone_boundaries(zones, heights, extent, *, times=None, kinds=None, active=None,
                         starts=None, headings_deg=None, radius=None, title=None, fig=None):
    """Final no-fly zone boundaries over the terrain (paper Fig. 20).

    Draws, per threat: the area swept by its zone over the horizon (light fill), the
    boundary of its zone at the last slice (line), its observed position and heading
    (marker and arrow) and, if ``radius`` is given, R_max around the final zone (dashed).
    Below the map, one zoomed panel per threat.

    Args:
        zones: ``[K, S, H, W]`` bool zones.
        heights: ``[H, W]`` terrain heights, m.
        extent: ``(x_min, x_max, y_min, y_max)`` km.
        times: ``[S]`` slice times, h (for the title).
        kinds, active: as in :func:`plot_diffusion_sequence`.
        starts: ``[K, 2]`` observed positions, km. headings_deg: ``[K]`` headings.
        radius: ``[K]`` R_max, km.
        title: figure title.
        fig: a figure to draw into.

    Returns:
        The matplotlib ``Figure``.
    """
    plt = _plt()
    zones = np.asarray(zones, bool)
    k_all = [k for k in range(zones.shape[0]) if active is None or bool(active[k])]
    fig, gs, ax, ncol = _map_and_panels(plt, len(k_all), fig)
    _draw_terrain(ax, heights, extent)
    xs, ys = _grid_xy(zones.shape[2:], extent)
    for k in k_all:
        name, colour = _label(k, kinds)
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
    t_end = "" if times is None else f" at t = {float(np.asarray(times)[-1]) * 60:.0f} min"
    ax.set_title("final no-fly zone boundaries (line), area swept over the horizon (fill)"
                 + (", R_max (dashed)" if radius is not None else ""), fontsize=9)
    for n, k in enumerate(k_all):
        zx = fig.add_subplot(gs[1 + n // ncol, n % ncol])
        _draw_terrain(zx, heights, extent)
        name, colour = _label(k, kinds)
        _zone_layers(zx, zones[k], extent, colour)
        b = _boundary(zones[k, -1])
        ii, jj = np.nonzero(b)
        zx.plot(xs[jj], ys[ii], "s", ms=2.0, color=colour)
        if starts is not None:
            zx.plot(starts[k][0], starts[k][1], "o", ms=4, mfc="white", mec="k")
        win = _window(np.any(zones[k], axis=0), extent)
        zx.set_xlim(win[0], win[1])
        zx.set_ylim(win[2], win[3])
        zx.set_aspect("equal")
        zx.set_title(name, fontsize=8, color=colour)
        zx.tick_params(labelsize=7)
    fig.suptitle(title or f"Dynamic no-fly zones{t_end}", fontsize=11)
    return fig


def plot_particle_tracks(tracks_x, tracks_y, heights, extent, *, n_tracks=25, kinds=None,
                         active=None, seed=0, title=None, fig=None):
    """A random sample of particle tracks per threat, over the terrain.

    Args:
        tracks_x, tracks_y: ``[K, S, P]`` particle positions, km.
        heights: ``[H, W]`` terrain heights, m.
        extent: ``(x_min, x_max, y_min, y_max)`` km.
        n_tracks: tracks drawn per threat.
        kinds, active: as in :func:`plot_diffusion_sequence`.
        seed: NumPy seed of the sample.
        title: figure title.
        fig: a figure to draw into.

    Returns:
        The matplotlib ``Figure``.
    """
    plt = _plt()
    tx = np.asarray(tracks_x, np.float64)
    ty = np.asarray(tracks_y, np.float64)
    k_all = [k for k in range(tx.shape[0]) if active is None or bool(active[k])]
    rng = np.random.default_rng(seed)
    fig, gs, ax, ncol = _map_and_panels(plt, len(k_all), fig)
    _draw_terrain(ax, heights, extent)
    picks = {}
    for k in k_all:
        picks[k] = rng.choice(tx.shape[2], size=min(n_tracks, tx.shape[2]), replace=False)
        name, colour = _label(k, kinds)
        for p in picks[k]:
            ax.plot(tx[k, :, p], ty[k, :, p], color=colour, lw=0.6, alpha=0.6)
        ax.plot(tx[k, -1, picks[k]], ty[k, -1, picks[k]], ".", ms=2, color=colour)
        ax.plot([], [], color=colour, lw=2, label=name)
    finish_map_axes(ax, extent)
    ax.set_title(f"{n_tracks} sampled particle tracks per threat (dots: final positions)",
                 fontsize=9)
    for n, k in enumerate(k_all):
        zx = fig.add_subplot(gs[1 + n // ncol, n % ncol])
        _draw_terrain(zx, np.asarray(heights), extent)
        name, colour = _label(k, kinds)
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
    fig.suptitle(title or "Monte Carlo particle tracks", fontsize=11)
    return fig


def forecast_figures(scenario, forecast, out_dir, *, n_times=5, n_tracks=25, dpi=110):
    """Writes the three forecast pictures of ``forecast`` (of ``scenario``) as PNGs.

    Returns:
        The list of written paths: ``{name}_diffusion.png``, ``{name}_zones.png``,
        ``{name}_tracks.png`` in ``out_dir``.
    """
    plt = _plt()
    os.makedirs(out_dir, exist_ok=True)
    x0, x1, y0, y1 = scenario.bounds[:4]
    extent = (x0, x1, y0, y1)
    heights = np.asarray(scenario.heights())
    kinds = [t.kind for t in scenario.threats]
    k = len(kinds)
    active = np.asarray(forecast.active)[:k]
    times = np.asarray(forecast.times)
    out = []
    name = scenario.name
    fig = plot_diffusion_sequence(np.asarray(forecast.prob)[:k], times, extent,
                                  n_times=n_times, kinds=kinds, active=active,
                                  title=f"{name}: diffusion of the predicted threat "
                                        "distribution (eqs. 17-18)")
    out.append(os.path.join(out_dir, f"{name}_diffusion.png"))
    fig.savefig(out[-1], dpi=dpi)
    plt.close(fig)
    fig = plot_zone_boundaries(
        np.asarray(forecast.zones)[:k], heights, extent, times=times, kinds=kinds,
        active=active,
        starts=np.asarray(np.stack([forecast.tracks.x[:k, 0, 0], forecast.tracks.y[:k, 0, 0]],
                                   -1)),
        headings_deg=45.0 * np.asarray(forecast.tracks.heading[:k, 0, 0]),
        radius=np.asarray(forecast.radius)[:k],
        title=f"{name}: dynamic no-fly zones at t = {times[-1] * 60:.0f} min")
    out.append(os.path.join(out_dir, f"{name}_zones.png"))
    fig.savefig(out[-1], dpi=dpi)
    plt.close(fig)
    fig = plot_particle_tracks(np.asarray(forecast.tracks.x)[:k],
                               np.asarray(forecast.tracks.y)[:k], heights, extent,
                               n_tracks=n_tracks, kinds=kinds, active=active,
                               title=f"{name}: Monte Carlo particle tracks "
                                     f"({forecast.tracks.x.shape[2]} per threat)")
    out.append(os.path.join(out_dir, f"{name}_tracks.png"))
    fig.savefig(out[-1], dpi=dpi)
    plt.close(fig)
    return out
