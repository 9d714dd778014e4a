"""Latitude and longitude on the pictures of a georeferenced scenario: a graticule.

The maps are drawn in the local frame (x east, y north, km; ``docs/model.md`` §1). When
the scenario has a :class:`~uah_jax.geo.Geo` (``scenario.geo``), :func:`geo_graticule`
adds, over the km axes it keeps, the lines of constant WGS84 latitude (parallels) and
longitude (meridians) that cross the axes' current limits, labelled where they meet the
edges: longitudes along the top edge, latitudes along the right one, with the caption
"WGS84 lat/lon".

The lines are exact, not a linear approximation: every vertex is
``Geo.from_latlon(lat, lon)`` of a point with the labelled latitude (or longitude), so
``Geo.to_latlon`` of it gives the label back to rounding; where a line leaves the axes its
end is found by bisection along the line itself (to 1e-12 of the window), so a label
stands exactly where the line meets the edge. Between vertices (256 over the line's
range) the drawn chord departs from the true curve by far less than a pixel. A CRS whose
grid north is not true north (UTM away from its central meridian, a Lambert conformal
cone) thus gets slanted, curved lines, as it should.

Labels are decimal degrees with a hemisphere letter (``60.25°N``, ``8.5°E``): the unit
the library reads and writes everywhere (``--start LAT,LON``, GeoJSON, the QGroundControl
``.plan``, KML), so a point read off a picture can be typed back as it is. Steps are the
1-2-5 series from 30° down to 1e-6° (about 0.1 m), chosen per axis from the span and the
axes' size (2 to 6 lines), with as many decimals as the step needs.

For 3-D axes (:func:`uah_jax.plot.mission.plot_mission_3d`) the same exact lines are
draped over the terrain (``z=``) and labelled at their east and north ends.

A scenario without a ``Geo`` gets nothing: ``geo_graticule(ax, None)`` returns at once,
adds no artist and imports nothing (pyproj is needed only with a ``Geo``; without it the
picture is drawn without a graticule and a warning says why). Nothing here runs JAX.
"""

from __future__ import annotations

import math
import warnings
from typing import NamedTuple

import numpy as np

__all__ = ["GraticuleLine", "Graticule", "graticule_lines", "geo_graticule",
           "GRATICULE_STEPS"]

#: Candidate spacings of the lines, degrees (largest first): the 1-2-5 series.
GRATICULE_STEPS = (30.0, 20.0, 10.0) + tuple(float(f"{m}e{e}") for e in range(0, -7, -1)
                                             for m in (5, 2, 1))

_SAMPLES = 256      # vertices over a line's range (before clipping)
_BISECT = 60        # halvings of a sample interval to find where a line leaves the axes
_GID = "graticule"  # gid prefix of every artist drawn here
_ATTR = "_uah_jax_graticule"  # the artists drawn on an axes (so a redraw replaces them)


class GraticuleLine(NamedTuple):
    """One line of constant latitude or longitude clipped to a window.

    Attributes:
        kind: ``"lat"`` (a parallel) or ``"lon"`` (a meridian).
        value: its latitude or longitude, degrees (longitudes in (-180, 180]).
        label: ``value`` as labelled (``"60.25°N"``).
        pieces: the parts inside the window, each ``[m, 2]`` local ``(x, y)`` km; a part
            that leaves the window ends on its edge.
    """

    kind: str
    value: float
    label: str
    pieces: tuple


class Graticule(NamedTuple):
    """The graticule of a window (:func:`graticule_lines`).

    Attributes:
        extent: the window ``(x_min, x_max, y_min, y_max)`` km.
        lat_step, lon_step: spacing of the parallels and meridians, degrees.
        parallels, meridians: the :class:`GraticuleLine` s that cross the window.
        right: ``[(y, label)]`` where parallels meet the right edge (``x = x_max``).
        top: ``[(x, label)]`` where meridians meet the top edge (``y = y_max``).
    """

    extent: tuple
    lat_step: float
    lon_step: float
    parallels: tuple
    meridians: tuple
    right: tuple
    top: tuple


def _decimals(step: float) -> int:
    return max(0, math.ceil(-math.log10(step) - 1e-9))


def _label(value: float, step: float, kind: str) -> str:
    d = _decimals(step)
    text = f"{abs(value):.{d}f}°"
    if round(value, d) == 0 or (kind == "lon" and abs(round(value, d)) == 180):
        return text
    north_east = value > 0
    if kind == "lat":
        return text + ("N" if north_east else "S")
    return text + ("E" if north_east else "W")


def _levels(lo: float, hi: float, n_max: int):
    """The spacing and values of the lines in ``[lo, hi]``: the finest 1-2-5 step with at
    most ``n_max`` of them (the coarsest step when even it has more)."""
    span = max(hi - lo, 0.0)
    step = GRATICULE_STEPS[0]
    for s in GRATICULE_STEPS:
        if math.floor(hi / s) - math.ceil(lo / s) + 1 > n_max:
            break
        step = s
    pad = 0.02 * span  # lines just past a corner of the sampled range still get clipped
    k = np.arange(math.ceil((lo - pad) / step), math.floor((hi + pad) / step) + 1)
    return step, np.round(k * step, _decimals(step))


def _latlon_range(geo, extent):
    """Latitude and longitude range of the window (its edges and interior sampled; the
    longitude unwrapped about the centre's, so a window across 180° has one range)."""
    x0, x1, y0, y1 = extent
    t = np.linspace(0.0, 1.0, 65)
    gx, gy = np.meshgrid(x0 + (x1 - x0) * t[::4], y0 + (y1 - y0) * t[::4])
    xs = np.concatenate([x0 + (x1 - x0) * t, np.full(65, x1), x1 - (x1 - x0) * t,
                         np.full(65, x0), gx.ravel()])
    ys = np.concatenate([np.full(65, y0), y0 + (y1 - y0) * t, np.full(65, y1),
                         y1 - (y1 - y0) * t, gy.ravel()])
    lat, lon = geo.to_latlon(xs, ys)
    clat, clon = geo.to_latlon(0.5 * (x0 + x1), 0.5 * (y0 + y1))
    clon = float(clon)
    dlon = (lon - clon + 180.0) % 360.0 - 180.0
    lat_lo, lat_hi = float(np.min(lat)), float(np.max(lat))
    lon_lo, lon_hi = clon + float(np.min(dlon)), clon + float(np.max(dlon))
    for pole in (90.0, -90.0):  # a pole inside: every longitude, latitude up to it
        px, py = geo.from_latlon(pole, clon)
        if x0 <= px <= x1 and y0 <= py <= y1:
            lat_lo, lat_hi = min(lat_lo, pole), max(lat_hi, pole)
            lon_lo, lon_hi = clon - 180.0, clon + 180.0
    return (lat_lo, lat_hi), (lon_lo, lon_hi)


def _family(geo, kind, values, t_lo, t_hi, extent):
    """Clipped pieces of the lines ``kind = value`` for each value, parametrised by the
    other coordinate over ``[t_lo, t_hi]``."""
    x0, x1, y0, y1 = extent

    def xy(v, t):
        lat, lon = (v, t) if kind == "lat" else (t, v)
        x, y = geo.from_latlon(lat, lon)
        return np.asarray(x, np.float64), np.asarray(y, np.float64)

    def inside(x, y):
        return np.isfinite(x) & np.isfinite(y) & (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)

    t = np.linspace(t_lo, t_hi, _SAMPLES)
    vv, tt = np.meshgrid(values, t, indexing="ij")
    x, y = xy(vv, tt)
    ins = inside(x, y)
    # Every place where a line enters or leaves: (line, inside sample, outside sample).
    jobs = []
    for i in range(len(values)):
        d = np.diff(ins[i].astype(np.int8))
        jobs += [(i, j + 1, j) for j in np.nonzero(d > 0)[0]]
        jobs += [(i, j, j + 1) for j in np.nonzero(d < 0)[0]]
    ends = {}
    if jobs:
        li = np.array([j[0] for j in jobs])
        t_in, t_out = t[[j[1] for j in jobs]], t[[j[2] for j in jobs]]
        for _ in range(_BISECT):  # all crossings at once: one transform per halving
            mid = 0.5 * (t_in + t_out)
            ok = inside(*xy(values[li], mid))
            t_in, t_out = np.where(ok, mid, t_in), np.where(ok, t_out, mid)
        ex, ey = xy(values[li], t_in)
        ends = {(j[0], j[1]): (ex[n], ey[n]) for n, j in enumerate(jobs)}
    lines = []
    for i in range(len(values)):
        idx = np.nonzero(ins[i])[0]
        if idx.size == 0:
            continue
        runs = np.split(idx, np.nonzero(np.diff(idx) > 1)[0] + 1)
        pieces = []
        for run in runs:
            px, py = list(x[i, run]), list(y[i, run])
            a, b = int(run[0]), int(run[-1])
            if (i, a) in ends and a > 0:
                px.insert(0, ends[(i, a)][0])
                py.insert(0, ends[(i, a)][1])
            if (i, b) in ends and b < _SAMPLES - 1:
                px.append(ends[(i, b)][0])
                py.append(ends[(i, b)][1])
            if len(px) >= 2:
                pieces.append(np.stack([px, py], -1))
        if pieces:
            lines.append((float(values[i]), tuple(pieces)))
    return lines


def graticule_lines(geo, extent, *, n_lat: int = 5, n_lon: int = 5) -> Graticule:
    """The parallels and meridians crossing a window of the local frame, exactly.

    Args:
        geo: the scenario's :class:`~uah_jax.geo.Geo`.
        extent: the window ``(x_min, x_max, y_min, y_max)`` km.
        n_lat, n_lon: at most this many parallels / meridians (the finest step of
            :data:`GRATICULE_STEPS` that keeps to it).

    Returns:
        A :class:`Graticule`; each vertex of its lines is ``geo.from_latlon`` of a point
        on the line, and the ends on the window's edge are found along the line itself.

    Raises:
        ValueError: an empty window.
        ImportError: without pyproj (the ``geo`` extra).
    """
    x0, x1, y0, y1 = (float(v) for v in extent)
    if not (x1 > x0 and y1 > y0):
        raise ValueError(f"`extent` (={extent!r}) must have x_max > x_min and y_max > y_min")
    ext = (x0, x1, y0, y1)
    (la, lb), (oa, ob) = _latlon_range(geo, ext)
    lat_step, lats = _levels(la, lb, n_lat)
    lon_step, lons = _levels(oa, ob, n_lon)
    lats = lats[(lats >= -90.0) & (lats <= 90.0)]
    lons = np.unique(lons)
    pad_lat, pad_lon = 0.1 * (lb - la) + lat_step, 0.1 * (ob - oa) + lon_step
    par = _family(geo, "lat", lats, oa - pad_lon, ob + pad_lon, ext)
    mer = _family(geo, "lon", lons, max(la - pad_lat, -90.0), min(lb + pad_lat, 90.0), ext)
    tol = 1e-9 * max(x1 - x0, y1 - y0)

    def norm_lon(v):
        w = (v + 180.0) % 360.0 - 180.0
        return 180.0 if w == -180.0 else w

    parallels = tuple(GraticuleLine("lat", v, _label(v, lat_step, "lat"), p) for v, p in par)
    meridians = tuple(GraticuleLine("lon", norm_lon(v), _label(norm_lon(v), lon_step, "lon"),
                                    p) for v, p in mer)
    right = tuple(sorted((float(e[1]), ln.label) for ln in parallels for piece in ln.pieces
                         for e in (piece[0], piece[-1]) if abs(e[0] - x1) <= tol))
    top = tuple(sorted((float(e[0]), ln.label) for ln in meridians for piece in ln.pieces
                       for e in (piece[0], piece[-1]) if abs(e[1] - y1) <= tol))
    return Graticule(ext, lat_step, lon_step, parallels, meridians, right, top)


def _remove(ax):
    for a in getattr(ax, _ATTR, ()):
        try:
            a.remove()
        except (ValueError, NotImplementedError, AttributeError):
            pass
    setattr(ax, _ATTR, [])


def geo_graticule(ax, geo, *, z=None, n_lat=None, n_lon=None, caption=None,
                  color="k", fontsize=6):
    """Draws the WGS84 latitude/longitude graticule of ``ax``'s current limits.

    Call it after the limits are final (every map function of :mod:`uah_jax.plot` does,
    for each of its map axes and zoomed panels); calling it again, e.g. after zooming,
    replaces the previous graticule of ``ax``. The km axes stay as they are.

    On a 2-D axes: thin dashed lines (gid ``"graticule-lat"`` / ``"graticule-lon"``,
    label ``"_graticule <label>"`` so legends skip them), the longitudes where meridians
    meet the top edge as tick labels of a secondary x axis (gid ``"graticule-top"``),
    the latitudes where parallels meet the right edge on a secondary y axis (gid
    ``"graticule-right"``), and the caption "WGS84 lat/lon" above the top labels.
    On a 3-D axes (``ax.name == "3d"``): the lines at height ``z(x, y)`` m (e.g. the
    terrain plus a few metres), each labelled at its east (parallels) or north
    (meridians) end.

    Args:
        ax: a matplotlib ``Axes`` (or 3-D ``Axes``) of a map in local km.
        geo: the scenario's :class:`~uah_jax.geo.Geo`, or ``None`` (nothing is drawn).
        z: for 3-D axes, ``z(x, y) -> m`` the height of the lines (default: the bottom
            of the z axis).
        n_lat, n_lon: at most this many parallels / meridians (default: from the axes'
            size, 2 to 6, so the labels do not overlap).
        caption: show "WGS84 lat/lon" (default: on axes at least 3 in wide).
        color: colour of the lines.
        fontsize: size of the labels, points.

    Returns:
        The :class:`Graticule` drawn, or ``None`` when ``geo`` is ``None`` or pyproj is
        missing (then a warning says the picture has no graticule).

    Examples:
        >>> fig = uah_jax.plot.plot_scenario(sc)           # sc.geo set: graticule drawn
        >>> ax = fig.axes[0]; ax.set_xlim(40, 60); ax.set_ylim(40, 60)
        >>> uah_jax.plot.geo_graticule(ax, sc.geo)         # redrawn for the zoom
    """
    if geo is None:
        return None
    _remove(ax)
    fig = ax.figure
    pos = ax.get_position()
    w_in, h_in = pos.width * fig.get_figwidth(), pos.height * fig.get_figheight()
    n_lon = n_lon or int(np.clip(w_in // 0.6, 2, 6))
    n_lat = n_lat or int(np.clip(h_in // 0.4, 2, 6))
    xl, yl = sorted(ax.get_xlim()), sorted(ax.get_ylim())
    try:
        g = graticule_lines(geo, (xl[0], xl[1], yl[0], yl[1]), n_lat=n_lat, n_lon=n_lon)
    except ImportError as e:
        warnings.warn(f"{e}; the picture is drawn without its lat/lon graticule",
                      stacklevel=2)
        return None
    drawn = []
    style = dict(color=color, lw=0.5, ls=(0, (4, 3)), alpha=0.55, zorder=1.9)
    three_d = getattr(ax, "name", "") == "3d"
    for ln in g.parallels + g.meridians:
        for piece in ln.pieces:
            kw = dict(style, gid=f"{_GID}-{ln.kind}", label=f"_graticule {ln.label}")
            if three_d:
                zz = (np.full(len(piece), ax.get_zlim()[0]) if z is None
                      else np.asarray(z(piece[:, 0], piece[:, 1]), np.float64))
                drawn += ax.plot(piece[:, 0], piece[:, 1], zz, **kw)
            else:
                drawn += ax.plot(piece[:, 0], piece[:, 1], scalex=False, scaley=False, **kw)
    if three_d:
        for edge, coord in ((g.right, 1), (g.top, 0)):
            for v, label in edge:
                px, py = (g.extent[1], v) if coord == 1 else (v, g.extent[3])
                pz = ax.get_zlim()[0] if z is None else float(np.asarray(z(px, py)))
                drawn.append(ax.text(px, py, pz, label, fontsize=fontsize, color="0.2",
                                     gid=f"{_GID}-label"))
        setattr(ax, _ATTR, drawn)
        return g
    if caption is None:
        caption = w_in >= 3.0
    if g.top or caption:
        top = ax.secondary_xaxis("top")
        top.set_gid(f"{_GID}-top")
        top.set_xticks([v for v, _ in g.top], [lab for _, lab in g.top])
        top.tick_params(labelsize=fontsize, length=2, pad=1, colors="0.25")
        if caption:
            top.set_xlabel("WGS84 lat/lon", fontsize=fontsize, color="0.25", labelpad=2)
        drawn.append(top)
    if g.right:
        right = ax.secondary_yaxis("right")
        right.set_gid(f"{_GID}-right")
        right.set_yticks([v for v, _ in g.right], [lab for _, lab in g.right])
        right.tick_params(labelsize=fontsize, length=2, pad=1, colors="0.25")
        drawn.append(right)
    setattr(ax, _ATTR, drawn)
    return g
