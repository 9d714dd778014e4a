"""A scenario from real-world data in one call: a GeoTIFF DEM, a GeoJSON of threats and
zones, and start / target given as latitude and longitude.

The start and target are checked as the user wrote them, before any projection: each
value a finite number, the latitude in [-90, 90] (a latitude of 105.61 is a longitude
given first: the message says so), the longitude in [-180, 180], and the point on the
DEM (the message gives the point, where it falls in the local frame and the DEM's
latitude/longitude extent, and says when the point swapped would be inside).
"""

from __future__ import annotations

import math
import os

import numpy as np

__all__ = ["geo_scenario"]

_FORM = "must be (lat, lon) or (lat, lon, height above ground in m)"


def _latlon(point, what: str) -> tuple[float, ...]:
    """``point`` as ``(lat, lon[, agl])`` floats, each checked (module docstring)."""
    if isinstance(point, (str, bytes, dict)):
        raise ValueError(f"`{what}` (={point!r}) {_FORM}")
    try:
        vals = list(point)
    except TypeError:
        raise ValueError(f"`{what}` (={point!r}) {_FORM}") from None
    if len(vals) not in (2, 3):
        raise ValueError(f"`{what}` (={point!r}) {_FORM}")
    out = []
    for label, v in zip(("latitude", "longitude", "height above ground"), vals):
        if isinstance(v, (bool, str, bytes)) or not np.isscalar(v) and np.ndim(v) != 0:
            raise ValueError(f"`{what}` {label} (={v!r}) must be a number")
        try:
            f = float(v)
        except (TypeError, ValueError):
            raise ValueError(f"`{what}` {label} (={v!r}) must be a number") from None
        if not math.isfinite(f):
            raise ValueError(f"`{what}` {label} (={f!r}) must be a finite number")
        out.append(f)
    lat, lon = out[0], out[1]
    if not -90.0 <= lat <= 90.0:
        raise ValueError(f"`{what}` latitude (={lat!r}) is out of range [-90, 90] — swapped "
                         "with longitude? (give (lat, lon))")
    if not -180.0 <= lon <= 180.0:
        raise ValueError(f"`{what}` longitude (={lon!r}) is out of range [-180, 180]")
    return tuple(out)


def _extent_latlon(geo, x_max: float, y_max: float):
    """``(lat_min, lat_max, lon_min, lon_max)`` of the DEM's boundary (sampled edges: the
    projected rectangle is not a lat/lon one)."""
    t = np.linspace(0.0, 1.0, 33)
    xs = np.concatenate([t * x_max, np.full(33, x_max), t * x_max, np.zeros(33)])
    ys = np.concatenate([np.zeros(33), t * y_max, np.full(33, y_max), t * y_max])
    lat, lon = geo.to_latlon(xs, ys)
    return float(lat.min()), float(lat.max()), float(lon.min()), float(lon.max())


def _inside(geo, lat: float, lon: float, x_max: float, y_max: float):
    x, y = (float(v) for v in geo.from_latlon(lat, lon))
    ok = math.isfinite(x) and math.isfinite(y) and 0.0 <= x <= x_max and 0.0 <= y <= y_max
    return ok, x, y


def _place(point, geo, terrain, default_agl: float, what: str, extent, dem):
    p = _latlon(point, what)
    lat, lon = p[0], p[1]
    x_max, y_max = extent
    ok, x, y = _inside(geo, lat, lon, x_max, y_max)
    if not ok:
        la0, la1, lo0, lo1 = _extent_latlon(geo, x_max, y_max)
        swap = ""
        if -90.0 <= lon <= 90.0 and _inside(geo, lon, lat, x_max, y_max)[0]:
            swap = (f" — swapped? ({lon!r}, {lat!r}) is on it: give (lat, lon)")
        raise ValueError(
            f"`{what}` (lat {lat!r}, lon {lon!r}) lies outside the DEM {dem!r}: it falls at "
            f"(x, y) = ({x:.3f}, {y:.3f}) km of its local frame, which covers x in "
            f"[0, {x_max:.3f}], y in [0, {y_max:.3f}] km, i.e. lat [{la0:.5f}, {la1:.5f}], "
            f"lon [{lo0:.5f}, {lo1:.5f}]{swap}")
    agl = default_agl if len(p) == 2 else p[2]
    ground = float(terrain.height(np.float32(x), np.float32(y)))
    return (x, y, float(np.ceil((ground + agl) * 1000.0) / 1000.0))


def geo_scenario(dem, geojson=None, *, start, target, name: str | None = None,
                 z_min: float = 0.0, z_max: float | None = None, nodata: str = "nearest",
                 crs: str | None = None, **scenario_options):
    """A :class:`~uah_jax.Scenario` on a GeoTIFF, with GeoJSON threats and zones.

    Args:
        dem: the GeoTIFF path (:meth:`~uah_jax.TerrainSpec.from_geotiff`).
        geojson: a GeoJSON path or dict of threats and no-fly zones
            (:mod:`uah_jax.geo.geojson`), or ``None``.
        start, target: ``(lat, lon)`` or ``(lat, lon, agl_m)``, WGS84 degrees — latitude
            first; the altitude is the terrain there + ``agl_m`` (default H_safe),
            rounded up to the next mm.
        name: the scenario's label (default: the DEM's file name).
        z_min, z_max: the altitude box, m (``z_max`` default: highest terrain + 500 m,
            rounded up to 10 m).
        nodata: the nodata rule (``"nearest"`` or ``"error"``).
        crs: override of the DEM's CRS (e.g. ``"EPSG:28348"``, for a file whose GeoKeys
            name none; :meth:`~uah_jax.TerrainSpec.from_geotiff`).
        **scenario_options: other :class:`~uah_jax.Scenario` fields (``uah``, ``cost``,
            ``motion``, ``threats``).

    Returns:
        The validated scenario: bounds from the DEM (south-west node at (0, 0) km),
        ``cell_km`` its pixel size, ``terrain.geo`` its georeference.

    Raises:
        ValueError: a start or target that is not finite, has its latitude out of
            [-90, 90] (``"`start` latitude (=105.61) is out of range [-90, 90] — swapped
            with longitude? (give (lat, lon))"``) or lies off the DEM (the message gives
            the DEM's lat/lon extent); and the readers' errors.
        FileNotFoundError, ImportError: from the readers.

    Examples:
        >>> s = geo_scenario("dem.tif", "zones.geojson", start=(-10.49, 105.61),
        ...                  target=(-10.52, 105.65))
        >>> s.to_json("mission.json")  # then: uah-jax export mission.json --out m.plan
    """
    from uah_jax.geotiff import read_geotiff_cached
    from uah_jax.scenario import Scenario, TerrainSpec, UAHParams
    from uah_jax.terrain import Terrain

    spec = TerrainSpec.from_geotiff(dem, nodata=nodata, crs=crs)
    r = read_geotiff_cached(spec.path, spec.nodata, spec.geo.crs)
    terrain = Terrain.from_array(r.heights, r.cell_km)
    h_safe = scenario_options.get("uah", UAHParams()).h_safe
    bounds = r.bounds(z_min, z_max)
    extent = (bounds[1], bounds[3])
    s = _place(start, spec.geo, terrain, h_safe, "start", extent, os.fspath(dem))
    t = _place(target, spec.geo, terrain, h_safe, "target", extent, os.fspath(dem))
    scn = Scenario(name=name or os.path.basename(os.fspath(dem)),
                   bounds=bounds, start=s, target=t, cell_km=r.cell_km,
                   terrain=spec, **scenario_options)
    if geojson is not None:
        from uah_jax.geo.geojson import add_geojson

        scn = add_geojson(scn, geojson)
    return scn
