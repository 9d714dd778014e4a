"""No-fly polygons: GeoJSON features, geometry checks, the exact distance field, and a path
planned around a zone on the real DEM (skipped when ``../shared/data/`` is absent)."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import check_optimiser_clears_the_zone, check_plan_path_clears_the_zone

import uah_jax
from uah_jax.geo import Geo, add_geojson, geo_scenario, read_geojson
from uah_jax.scenario import NoFlyZone, Scenario, TerrainSpec, Threat
from uah_jax.threats import PolygonField, StackedField, polygon_field, scenario_field

shapely = pytest.importorskip("shapely")
pytest.importorskip("pyproj")

DEM = Path(__file__).resolve().parents[3] / "shared" / "data" / "spso_christmas_terrain.tif"

GEO = Geo.local(-33.86, 151.21, at_km=(50.0, 50.0))


def _flat(**kw):
    return Scenario("flat", bounds=(0, 100, 0, 100, 0, 1000), start=(5, 50, 100),
                    target=(95, 50, 100), cell_km=1.0,
                    terrain=TerrainSpec(style="flat", geo=GEO), **kw)


def _ll(ring_km):
    lat, lon = GEO.to_latlon([p[0] for p in ring_km], [p[1] for p in ring_km])
    return [[float(a), float(b)] for a, b in zip(lon, lat)]


def _feature(geom, **props):
    return {"type": "Feature", "geometry": geom, "properties": props}


SQUARE = [(40, 30), (60, 30), (60, 70), (40, 70), (40, 30)]
HOLE = [(45, 45), (45, 55), (55, 55), (55, 45), (45, 45)]


# ---------------------------------------------------------------------------------------
# GeoJSON
# ---------------------------------------------------------------------------------------

def test_geojson_points_and_polygons():
    gj = {"type": "FeatureCollection", "features": [
        _feature({"type": "Point", "coordinates": _ll([(20, 80)])[0]}, kind="missile",
                 radius_m=12_000, heading_deg=90, intention=2),
        _feature({"type": "Polygon", "coordinates": [_ll(SQUARE), _ll(HOLE)]}, name="A",
                 margin_m=1500),
        _feature({"type": "MultiPolygon", "coordinates": [
            [_ll([(70, 10), (80, 10), (75, 20), (70, 10)])],
            [_ll([(85, 10), (95, 10), (90, 20), (85, 10)])]]}),
    ]}
    s = add_geojson(_flat(), gj)
    (t,) = s.threats
    assert (t.kind, t.heading_deg, t.intention) == ("missile", 90, 2)
    assert t.x == pytest.approx(20, abs=1e-9) and t.y == pytest.approx(80, abs=1e-9)
    assert t.radius_km == pytest.approx(12.0)
    a, b = s.zones
    assert a.name == "A" and a.kind == "gun" and a.margin_km == pytest.approx(1.5)
    assert len(a.polygons) == 1 and len(a.polygons[0]) == 2
    np.testing.assert_allclose(a.polygons[0][0], SQUARE, atol=1e-9)
    assert len(b.polygons) == 2 and b.margin_km is None
    assert s.zone_margin_km(b) == 1.0  # one terrain cell
    # JSON round trip with zones.
    assert Scenario.from_dict(s.to_dict()) == s


@pytest.mark.parametrize("geom, props, match", [
    ({"type": "Polygon", "coordinates": [_ll(SQUARE)[:-1]]}, {"name": "open"},
     r"feature 0 \(name 'open', id 7\).*not closed"),
    ({"type": "Polygon", "coordinates": [_ll([(40, 30), (60, 70), (60, 30), (40, 70),
                                              (40, 30)])]}, {"name": "bow"},
     r"feature 0 \(name 'bow', id 7\).*self-intersection"),
    ({"type": "Polygon", "coordinates": [_ll([(40, 30), (160, 30), (60, 70), (40, 30)])]},
     {}, r"feature 0.*outside the terrain"),
    ({"type": "Point", "coordinates": _ll([(20, 80)])[0]}, {"kind": "radar"},
     r"feature 0.*`radius_m` is required"),
    ({"type": "Point", "coordinates": _ll([(20, 80)])[0]}, {"kind": "tank", "radius_m": 1},
     r"feature 0.*kind"),
    ({"type": "Point", "coordinates": _ll([(20, 120)])[0]}, {"kind": "gun", "radius_m": 1},
     r"feature 0.*outside the terrain"),
    ({"type": "LineString", "coordinates": _ll(SQUARE)}, {}, r"feature 0.*LineString"),
    ({"type": "Polygon", "coordinates": [[[151.2, -133.9], [151.3, -33.9], [151.3, -33.8],
                                          [151.2, -133.9]]]}, {}, r"lon \[-180"),
])
def test_geojson_invalid_features_are_named(geom, props, match):
    gj = {"type": "FeatureCollection", "features": [dict(_feature(geom, **props), id=7)]}
    with pytest.raises(ValueError, match=match) as e:
        read_geojson(gj, GEO, _flat().bounds)
    assert "id 7" in str(e.value)


def test_geojson_file_errors(tmp_path):
    p = tmp_path / "z.geojson"
    p.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        read_geojson(p, GEO)
    with pytest.raises(ValueError, match="FeatureCollection"):
        read_geojson({"type": "Polygon", "coordinates": []}, GEO)
    with pytest.raises(ValueError, match="geographic reference"):
        add_geojson(uah_jax.scenarios.map1(), {"type": "FeatureCollection", "features": []})


def test_zone_checks_in_the_scenario():
    with pytest.raises(ValueError, match=r"zones\[0\] \('far'\).*outside the map"):
        _flat(zones=(NoFlyZone(polygons=([[(90, 90), (120, 90), (90, 95), (90, 90)]],),
                               name="far"),))
    with pytest.raises(ValueError, match="overlap"):
        NoFlyZone(polygons=([SQUARE], [[(50, 50), (70, 50), (70, 60), (50, 50)]]))
    with pytest.raises(ValueError, match="hole 1 lies outside"):
        NoFlyZone(polygons=([SQUARE, [(0, 0), (0, 5), (5, 5), (0, 0)]],))
    with pytest.raises(ValueError, match="margin_km"):
        NoFlyZone(polygons=([SQUARE],), margin_km=0)


# ---------------------------------------------------------------------------------------
# The distance field
# ---------------------------------------------------------------------------------------

def test_polygon_distance_equals_shapely():
    zone = NoFlyZone(polygons=([SQUARE, HOLE], [[(70, 10), (80, 10), (75, 20), (70, 10)]]),
                     kind="missile", margin_km=2.0)
    s = _flat(zones=(zone,))
    f = polygon_field(s, pad_to=3, pad_edges=20)
    rng = np.random.default_rng(1)
    x, y = rng.uniform(0, 100, 3000), rng.uniform(0, 100, 3000)
    x[:2], y[:2] = (50, 42), (50, 42)  # inside the hole; inside the polygon
    d2, h = f.sample(jnp.asarray(x, jnp.float32), jnp.asarray(y, jnp.float32), jnp.zeros(3000))
    assert d2.shape == (3, 3000) and h.shape == (3, 3000)
    ref_geom = shapely.MultiPolygon([shapely.Polygon(SQUARE, [HOLE]),
                                     shapely.Polygon([(70, 10), (80, 10), (75, 20)])])
    ref = shapely.distance(ref_geom, shapely.points(x, y))
    got = np.sqrt(np.asarray(d2[0], np.float64))
    # Exact up to float32 (well inside half a cell, 0.5 km).
    np.testing.assert_allclose(got, ref, atol=1e-4)
    assert got[0] == pytest.approx(5.0, abs=1e-4) and got[1] == 0.0
    np.testing.assert_array_equal(np.asarray(f.active), [True, False, False])
    assert np.asarray(f.kind)[0] == 1 and np.asarray(f.radius)[0] == 2.0


def test_stacked_field_and_cost_honour_zones():
    zone = NoFlyZone(polygons=([SQUARE],), margin_km=1.0)
    s = _flat(zones=(zone,), threats=(Threat("radar", 20, 20, radius_km=10),))
    f = scenario_field(s)
    assert isinstance(f, StackedField) and isinstance(f.fields[1], PolygonField)
    np.testing.assert_array_equal(np.asarray(f.kind), [0, 2])
    x = jnp.asarray([50.0, 20.0, 61.5], jnp.float32)
    d2, _ = f.sample(x, x * 0 + 50.0, jnp.zeros(3))
    np.testing.assert_allclose(np.sqrt(np.asarray(d2[1])), [0.0, 20.0, 1.5], atol=1e-5)
    assert scenario_field(_flat()).__class__.__name__ == "StaticField"
    p = uah_jax.make_problem(s, field=f, n_waypoints=9)
    E = uah_jax.straight_line(p)
    assess = jax.jit(uah_jax.assess)  # eager dispatch of every op is slow on first use
    a = assess(p, E)
    assert not bool(a.clear) and int(a.intrusions[1]) > 0
    # Around the zone (y = 80 in the middle): clear of it.
    E2 = np.asarray(E).copy()
    E2[:9] = 50 + 30 * np.sin(np.pi * np.arange(1, 10) / 10)
    a2 = assess(p, jnp.asarray(E2))
    assert int(a2.intrusions[1]) == 0 and float(a2.closest[1]) > 0
    # jit, vmap and the smooth surrogate's gradient work through the field.
    batch = jnp.stack([E, jnp.asarray(E2)])
    costs = jax.jit(jax.vmap(uah_jax.path_cost, in_axes=(None, 0)))(p, batch)
    assert costs.shape == (2,) and bool(jnp.all(jnp.isfinite(costs)))
    assert float(costs[0]) > float(costs[1])
    g = jax.jit(jax.grad(uah_jax.smooth_path_cost, argnums=1))(p, jnp.asarray(E2), 0.5)
    assert bool(jnp.all(jnp.isfinite(g)))


# ---------------------------------------------------------------------------------------
# The real DEM: a zone from GeoJSON, planned around
# ---------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def dem_zone():
    """A scenario on the real DEM whose GeoJSON zone blocks the straight S->T line."""
    if not DEM.exists():
        pytest.skip(f"real DEM not found at {DEM}")
    from uah_jax.geo import read_geotiff

    geo = read_geotiff(DEM).geo
    ring = [(2.0, 0.9), (3.1, 1.1), (3.0, 3.5), (2.3, 3.4), (2.0, 0.9)]  # km; blocks y = 2.2
    lat, lon = geo.to_latlon([p[0] for p in ring], [p[1] for p in ring])
    gj = {"type": "FeatureCollection", "features": [_feature(
        {"type": "Polygon", "coordinates": [[[float(a), float(b)] for a, b in zip(lon, lat)]]},
        name="exclusion", margin_m=50)]}
    slat, slon = geo.to_latlon(0.3, 2.2)
    tlat, tlon = geo.to_latlon(4.9, 2.2)
    s = geo_scenario(DEM, gj, start=(float(slat), float(slon)),
                     target=(float(tlat), float(tlon)))
    problem = uah_jax.make_problem(s, field=scenario_field(s), n_waypoints=10)
    return s, problem


def test_zone_distance_on_the_real_dem_equals_shapely(dem_zone):
    s, problem = dem_zone
    (zone,) = s.zones
    rng = np.random.default_rng(0)
    x, y = rng.uniform(0, 5.22, 2000), rng.uniform(0, 4.39, 2000)
    d2, _ = problem.field.sample(jnp.asarray(x, jnp.float32), jnp.asarray(y, jnp.float32),
                                 jnp.zeros(2000))
    ref = shapely.distance(shapely.Polygon(zone.polygons[0][0]), shapely.points(x, y))
    assert np.max(np.abs(np.sqrt(np.asarray(d2[-1], np.float64)) - ref)) < 0.5 * s.cell_km
    assess = jax.jit(uah_jax.assess)
    assert not bool(assess(problem, uah_jax.straight_line(problem)).clear)


def test_registry_optimiser_clears_the_zone_on_the_real_dem(dem_zone, tmp_path):
    check_optimiser_clears_the_zone(*dem_zone, tmp_path, max_iter=150)


def test_plan_path_clears_the_zone_on_the_real_dem(dem_zone, tmp_path):
    check_plan_path_clears_the_zone(*dem_zone, tmp_path, max_evals=6000)
