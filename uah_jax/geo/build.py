"""A scenario from real-world data in one call: a GeoTIFF DEM, a GeoJSON of threats and
zones, and start / target given as latitude and longitude."""

from __future__ import annotations

import os

import numpy as np

__all__ = ["geo_scenario"]


def _place(point, geo, terrain, default_agl: float, what: str):
    p = tuple(float(v) for v in point)
    if len(p) not in (2, 3):
        raise ValueError(f"`{what}` (={point!r}) must be (lat, lon) or (lat, lon, "
                         "height above ground in m)")
    x, y = geo.from_latlon(p[0], p[1])
    x, y = float(x), float(y)
    agl = default_agl if len(p) == 2 else p[2]
    ground = float(terrain.height(np.float32(x), np.float32(y)))
    return (x, y, float(np.ceil((ground + agl) * 1000.0) / 1000.0))


def geo_scenario(dem, geojson=None, *, start, target, name: str | None = None,
                 z_min: float = 0.0, z_max: float | None = None, nodata: str = "nearest",
                 **scenario_options):
    """A :class:`~uah_jax.Scenario` on a GeoTIFF, with GeoJSON threats and zones.

    Args:
        dem: the GeoTIFF path (:meth:`~uah_jax.TerrainSpec.from_geotiff`).
        geojson: a GeoJSON path or dict of threats and no-fly zones
            (:mod:`uah_jax.geo.geojson`), or ``None``.
        start, target: ``(lat, lon)`` or ``(lat, lon, agl_m)``, WGS84 degrees; the
            altitude is the terrain there + ``agl_m`` (default H_safe), rounded up to
            the next mm.
        name: the scenario's label (default: the DEM's file name).
        z_min, z_max: the altitude box, m (``z_max`` default: highest terrain + 500 m,
            rounded up to 10 m).
        nodata: the nodata rule (``"nearest"`` or ``"error"``).
        **scenario_options: other :class:`~uah_jax.Scenario` fields (``uah``, ``cost``,
            ``motion``, ``threats``).

    Returns:
        The validated scenario: bounds from the DEM (south-west node at (0, 0) km),
        ``cell_km`` its pixel size, ``terrain.geo`` its georeference.

    Raises:
        ValueError, FileNotFoundError, ImportError: from the readers and the checks.

    Examples:
        >>> s = geo_scenario("dem.tif", "zones.geojson", start=(-10.49, 105.61),
        ...                  target=(-10.52, 105.65))
        >>> s.to_json("mission.json")  # then: uah-jax export mission.json --out m.plan
    """
    from uah_jax.geotiff import read_geotiff_cached
    from uah_jax.scenario import Scenario, TerrainSpec, UAHParams
    from uah_jax.terrain import Terrain

    spec = TerrainSpec.from_geotiff(dem, nodata=nodata)
    r = read_geotiff_cached(spec.path, spec.nodata, spec.geo.crs)
    terrain = Terrain.from_array(r.heights, r.cell_km)
    h_safe = scenario_options.get("uah", UAHParams()).h_safe
    s = _place(start, spec.geo, terrain, h_safe, "start")
    t = _place(target, spec.geo, terrain, h_safe, "target")
    scn = Scenario(name=name or os.path.basename(os.fspath(dem)),
                   bounds=r.bounds(z_min, z_max), start=s, target=t, cell_km=r.cell_km,
                   terrain=spec, **scenario_options)
    if geojson is not None:
        from uah_jax.geo.geojson import add_geojson

        scn = add_geojson(scn, geojson)
    return scn
