"""Worlds that are not the paper's: a battery of scenarios of other scales and
directions (``docs/model.md`` §11), for trying a feature beyond Map 1 and Map 2.

Each function builds a validated :class:`~uah_jax.Scenario` on a generated terrain (no
file needed), with S and T raised to the terrain + H_safe where the ground is higher
(as the presets are). :data:`WORLDS` names them; :func:`island` takes a real DEM when
given one (a GeoTIFF, with GeoJSON threats and a no-fly polygon) and generates a 5 m
one otherwise.

* :func:`north_south` — 60 km due north (start and target at the same x), 0.5 km cells;
* :func:`westward` — 80 km due west, 0.5 km cells;
* :func:`fine_map` — 20 km at 50 m cells, north-east;
* :func:`theatre` — 600 km at 3 km cells, 90 km radars;
* :func:`fast_threats` — a 100 km map whose threats drive at 100–120 km/h;
* :func:`island` — a 5 m DEM of about 5 × 4 km, radar, gun and a village to avoid;
* :func:`crossing` (not in :data:`WORLDS`) — the paper's Map 1 with four threats driving
  across the S→T corridor, where the warning rule matters most.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np

from uah_jax import terrain as _terrain
from uah_jax.scenario import NoFlyZone, Scenario, TerrainSpec, Threat

__all__ = ["north_south", "westward", "fine_map", "theatre", "fast_threats", "island",
           "crossing", "WORLDS", "island_geojson"]


def _lifted(scenario: Scenario) -> Scenario:
    """S and T raised to the terrain + H_safe where the ground is higher (to the mm)."""
    terrain = scenario.terrain_model(check=False)
    out = {}
    for nm in ("start", "target"):
        x, y, z = getattr(scenario, nm)
        floor = float(terrain.height(x, y)) + scenario.uah.h_safe
        out[nm] = (x, y, z if z >= floor else math.ceil(floor * 1000.0) / 1000.0)
    return scenario.replace(**out)


def _box(extent_x: float, extent_y: float, z_max: float = 1000.0):
    return (0.0, float(extent_x), 0.0, float(extent_y), 0.0, z_max)


def north_south() -> Scenario:
    """60 × 60 km, 0.5 km cells, due north: S (30, 3) → T (30, 57), two radars and a
    gun near the line."""
    return _lifted(Scenario(
        "north-south", _box(60, 60), start=(30.0, 3.0, 0.0), target=(30.0, 57.0, 0.0),
        cell_km=0.5, terrain=TerrainSpec(style="map1", seed=3),
        threats=(Threat("radar", 24.0, 22.0, heading_deg=0.0, radius_km=6.0),
                 Threat("gun", 36.0, 38.0, heading_deg=180.0, intention=2, radius_km=5.0),
                 Threat("radar", 29.0, 47.0, heading_deg=90.0, radius_km=4.0))))


def westward() -> Scenario:
    """80 × 50 km, 0.5 km cells, due west: S (76, 25) → T (4, 25), a missile battery
    crossing the line and a gun on it."""
    return _lifted(Scenario(
        "westward", _box(80, 50), start=(76.0, 25.0, 0.0), target=(4.0, 25.0, 0.0),
        cell_km=0.5, terrain=TerrainSpec(style="map2", seed=4),
        threats=(Threat("missile", 52.0, 14.0, heading_deg=90.0, radius_km=7.0),
                 Threat("gun", 28.0, 26.0, heading_deg=270.0, intention=2, radius_km=5.0))))


def fine_map() -> Scenario:
    """20 × 20 km at 50 m cells (401 × 401 nodes), north-east, radii of 1–1.5 km."""
    return _lifted(Scenario(
        "fine-20km", _box(20, 20, 800.0), start=(1.0, 2.0, 0.0), target=(19.0, 17.0, 0.0),
        cell_km=0.05, terrain=TerrainSpec(style="map1", seed=5),
        threats=(Threat("radar", 8.0, 9.0, heading_deg=315.0, radius_km=1.5),
                 Threat("gun", 13.0, 11.0, heading_deg=135.0, intention=2, radius_km=1.0))))


def theatre() -> Scenario:
    """600 × 600 km at 3 km cells, south-west to north-east, radars of 60–90 km."""
    return _lifted(Scenario(
        "theatre-600km", _box(600, 600), start=(30.0, 40.0, 0.0), target=(570.0, 520.0, 0.0),
        cell_km=3.0, terrain=TerrainSpec(style="map2", seed=6),
        threats=(Threat("radar", 200.0, 250.0, heading_deg=315.0, radius_km=90.0),
                 Threat("missile", 380.0, 300.0, heading_deg=135.0, intention=2,
                        radius_km=70.0),
                 Threat("radar", 450.0, 480.0, heading_deg=270.0, radius_km=60.0))))


def fast_threats() -> Scenario:
    """100 × 100 km, 1 km cells, threats at 100–120 km/h converging on the line."""
    return _lifted(Scenario(
        "fast-threats", _box(100, 100), start=(5.0, 10.0, 0.0), target=(95.0, 85.0, 0.0),
        cell_km=1.0, terrain=TerrainSpec(style="map1", seed=7),
        threats=(Threat("missile", 30.0, 60.0, heading_deg=315.0, speed_kmh=120.0,
                        radius_km=8.0),
                 Threat("gun", 70.0, 30.0, heading_deg=90.0, speed_kmh=100.0, intention=2,
                        radius_km=6.0))))


#: The generated island's extent (km) and cell (km): the shared real DEM's.
_ISLAND = (5.22, 4.39, 0.005)


def island_geojson(to_latlon) -> dict:
    """The island's threats and no-fly village as GeoJSON, placed with ``to_latlon(x,
    y) -> (lat, lon)`` (local km; e.g. ``Geo.to_latlon``)."""
    def ll(x, y):
        lat, lon = to_latlon([x], [y])
        return [float(lon[0]), float(lat[0])]

    def feature(geom, **props):
        return {"type": "Feature", "geometry": geom, "properties": props}

    ring = [(1.6, 1.2), (2.2, 1.2), (2.2, 2.0), (1.6, 2.0), (1.6, 1.2)]
    return {"type": "FeatureCollection", "features": [
        feature({"type": "Point", "coordinates": ll(2.6, 2.9)}, kind="radar", radius_m=600,
                heading_deg=270),
        feature({"type": "Point", "coordinates": ll(3.5, 1.0)}, kind="gun", radius_m=400,
                heading_deg=90, intention=2),
        feature({"type": "Polygon", "coordinates": [[ll(x, y) for x, y in ring]]},
                name="village", margin_m=100)]}


def island(dem: str | os.PathLike | None = None, folder: str | os.PathLike | None = None
           ) -> Scenario:
    """A 5 m island: on the GeoTIFF ``dem`` through :func:`uah_jax.geo.geo_scenario` with
    the GeoJSON of :func:`island_geojson` (written into ``folder``, needs the ``geo``
    extra), or, without ``dem``, on a generated 5 m DEM of the same size (1045 × 879
    nodes, 50–300 m, written into ``folder`` as ``island_dem.npy``) with the same radar,
    gun and village in the local frame. S (0.4, 2.2) → T
    (4.8, 2.4) km."""
    start, target = (0.4, 2.2), (4.8, 2.4)
    if dem is not None:
        from uah_jax.geo import geo_scenario
        from uah_jax.geotiff import read_geotiff_cached

        r = read_geotiff_cached(os.fspath(dem), "nearest", None)
        gj = island_geojson(r.geo.to_latlon)
        path = os.path.join(os.fspath(folder or "."), "island.geojson")
        with open(path, "w", encoding="utf-8") as fh:
            json.dump(gj, fh)
        ll = lambda p: tuple(float(v[0]) for v in r.geo.to_latlon([p[0]], [p[1]]))  # noqa: E731
        return geo_scenario(os.fspath(dem), path, start=ll(start), target=ll(target),
                            name="island")
    ex, ey, cell = _ISLAND
    ex, ey = cell * round(ex / cell), cell * round(ey / cell)
    # The generator's relief (up to ~1 km) over 5 km would be cliffs: rescaled to the
    # real island's 50-300 m and stored as a DEM file, as a user's would be.
    shape = (int(round(ey / cell)) + 1, int(round(ex / cell)) + 1)
    g = _terrain.generate("map1", 8, shape, (ex, ey)).astype(np.float64)
    dem_file = os.path.join(os.fspath(folder or "."), "island_dem.npy")
    np.save(dem_file, (50.0 + 250.0 * (g - g.min()) / max(float(np.ptp(g)), 1e-9))
            .astype(np.float32))
    village = ((((1.6, 1.2), (2.2, 1.2), (2.2, 2.0), (1.6, 2.0), (1.6, 1.2)),),)
    return _lifted(Scenario(
        "island", _box(ex, ey, 800.0), start=start + (0.0,), target=target + (0.0,),
        cell_km=cell, terrain=TerrainSpec.from_file(dem_file),
        threats=(Threat("radar", 2.6, 2.9, heading_deg=270.0, radius_km=0.6),
                 Threat("gun", 3.5, 1.0, heading_deg=90.0, intention=2, radius_km=0.4)),
        zones=(NoFlyZone(village, name="village", margin_km=0.1),)))


def crossing() -> Scenario:
    """Map 1's terrain, S and T, with four threats heading across its S→T diagonal
    (headings 135° and 315°, perpendicular to it), two of them evading: the conflicts a
    replanning mission meets are real ones, made by the threats' motion."""
    from uah_jax.scenarios import map1

    threats = (Threat("radar", 70.0, 40.0, heading_deg=135.0, radius_km=20.0),
               Threat("missile", 60.0, 110.0, heading_deg=315.0, intention=2, radius_km=18.0),
               Threat("gun", 150.0, 120.0, heading_deg=135.0, radius_km=15.0),
               Threat("missile", 120.0, 170.0, heading_deg=315.0, intention=2,
                      radius_km=18.0))
    return map1().replace(name="crossing", threats=threats)


#: The battery by name (the island on its generated terrain).
WORLDS = {"north-south": north_south, "westward": westward, "fine-20km": fine_map,
          "theatre-600km": theatre, "fast-threats": fast_threats, "island": island}
#: (``island`` writes its DEM into its ``folder`` argument, default the working folder.)
