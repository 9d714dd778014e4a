"""Georeferencing on any clone: every real-DEM test's twin on a small GeoTIFF written here,
GeoJSON bounds on a non-square map, and the ``.plan`` home on the ground
(``docs/model.md`` §10.2, §10.6, §10.7).

The tests that read ``../shared/data/spso_christmas_terrain.tif`` skip on a clone without
it; each has a twin below on a GeoTIFF the test writes itself (tifffile, with GeoKeys),
in the real DEM's CRS (GDA94 / MGA zone 48, EPSG:28348) near Christmas Island, north-up
(row 0 north, as the real file and most DEMs are stored). The expected numbers come from
outside the library: the pixel values as written, projected coordinates from the raw
tags by hand (pixel-is-area: a node is its pixel's centre), latitude and longitude
through pyproj directly, terrain heights by SciPy's bilinear interpolation of the
written array.
"""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import check_optimiser_clears_the_zone, check_plan_path_clears_the_zone

import uah_jax
from uah_jax.geo import add_geojson, export, geo_scenario, read_geojson, read_geotiff
from uah_jax.scenario import CostParams, Scenario, TerrainSpec, Threat, UAHParams
from uah_jax.terrain import load_heights
from uah_jax.threats import scenario_field

tifffile = pytest.importorskip("tifffile")
pyproj = pytest.importorskip("pyproj")
shapely = pytest.importorskip("shapely")
interpolate = pytest.importorskip("scipy.interpolate")

EPSG = 28348  # the real DEM's CRS: GDA94 / MGA zone 48
E0, N0 = 568_000.0, 8_842_000.0  # upper-left corner: Christmas Island


def _geokeys(epsg: int):
    # GeoKey directory 1.1.0, 3 keys: ModelType projected (1024 = 1), RasterType
    # pixel-is-area (1025 = 1), ProjectedCSType (3072 = epsg).
    return (1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 1, 3072, 0, 1, epsg)


def _write(path, stored, pix):
    """A single-band float32 GeoTIFF, ``stored`` as given (row 0 north): pixel scale +
    one tie point (pixel (0, 0)'s corner at (E0, N0)), as the real DEM is tagged."""
    tifffile.imwrite(path, np.ascontiguousarray(stored, np.float32), extratags=[
        (34735, "H", 16, _geokeys(EPSG), True),
        (33550, "d", 3, (pix, pix, 0.0), True),
        (33922, "d", 6, (0, 0, 0, E0, N0, 0), True)])
    return path


def _stored(h, w):
    """North-up heights (row 0 north), smooth but not bilinear, every value distinct."""
    row, col = np.mgrid[0:h, 0:w].astype(np.float64)
    z = 120.0 + 40.0 * np.sin(col / 7.0) * np.cos(row / 5.0) + 0.01 * (row * w + col)
    return z.astype(np.float32)


def _ground_amsl(stored, pix_km, x, y):
    """Independent bilinear terrain (SciPy) at local ``(x, y)`` km of the file's values
    (m AMSL): the library's row 0 is the file's last (southernmost) row."""
    south_up = np.asarray(stored, np.float64)[::-1]
    h, w = south_up.shape
    f = interpolate.RegularGridInterpolator((np.arange(h) * pix_km, np.arange(w) * pix_km),
                                            south_up, method="linear")
    return f(np.stack([np.atleast_1d(y), np.atleast_1d(x)], axis=-1))


@pytest.fixture(scope="module")
def dem(tmp_path_factory):
    """A 5 m, 37 x 53 north-up DEM (a small crop of the real one's kind)."""
    stored = _stored(37, 53)
    path = _write(tmp_path_factory.mktemp("dem") / "crop.tif", stored, 5.0)
    return path, stored


# ---------------------------------------------------------------------------------------
# Twins of tests/geo/test_geo.py's real-DEM tests
# ---------------------------------------------------------------------------------------

def test_twin_georeferencing_and_orientation(dem):
    """Twin of ``test_real_dem_georeferencing_and_orientation``."""
    path, stored = dem
    r = read_geotiff(path)
    assert r.geo.crs == f"EPSG:{EPSG}"
    assert r.cell_km == pytest.approx(0.005)
    assert r.shape == (37, 53) and r.n_filled == 0
    assert r.flipped == (True, False)  # stored north-up: rows reversed so +y is north
    raw = tifffile.imread(path)
    np.testing.assert_array_equal(raw, stored)
    np.testing.assert_array_equal(r.heights, raw[::-1].astype(np.float64))
    np.testing.assert_array_equal(r.heights[-1], raw[0])  # the last row is the north
    # The south-west node is (0, 0) km: the centre of the file's bottom-left pixel.
    e, n = r.geo.to_projected(0.0, 0.0)
    assert e == pytest.approx(E0 + 2.5, abs=1e-6)
    assert n == pytest.approx(N0 - 37 * 5.0 + 2.5, abs=1e-6)
    assert r.bounds(0.0, 800.0) == pytest.approx((0.0, 52 * 0.005, 0.0, 36 * 0.005, 0.0, 800.0))


def test_twin_pixel_to_projected_and_latlon_against_pyproj(dem):
    """Twin of ``test_real_dem_pixel_to_projected_and_latlon_against_pyproj``: every
    corner node and some inner ones, by hand from the raw tags."""
    path, stored = dem
    with tifffile.TiffFile(path) as tif:
        tags = {t.code: t.value for t in tif.pages[0].tags.values()}
    sx, sy = tags[33550][:2]
    _, _, _, e0, n0, _ = tags[33922]
    r = read_geotiff(path)
    h, w = r.shape
    to_ll = pyproj.Transformer.from_crs(f"EPSG:{EPSG}", "EPSG:4326", always_xy=True)
    geod = pyproj.Geod(ellps="WGS84")
    for row, col in [(0, 0), (0, w - 1), (h - 1, 0), (h - 1, w - 1), (12, 34), (30, 7)]:
        e = e0 + (col + 0.5) * sx  # pixel-is-area: the node is the pixel centre
        n = n0 - (row + 0.5) * sy
        i, j = h - 1 - row, col  # the library counts rows from the south
        x, y = j * r.cell_km, i * r.cell_km
        pe, pn = r.geo.to_projected(x, y)
        assert abs(pe - e) < 1e-6 and abs(pn - n) < 1e-6, (row, col)
        assert r.heights[i, j] == stored[row, col]
        bx, by = r.geo.from_projected(e, n)
        assert abs(bx - x) < 1e-9 and abs(by - y) < 1e-9
        lon_ref, lat_ref = to_ll.transform(e, n)
        lat, lon = r.geo.to_latlon(x, y)
        assert geod.inv(float(lon), float(lat), lon_ref, lat_ref)[2] < 1.0  # metres
    lat, lon = r.geo.to_latlon(0.1, 0.1)
    assert -10.6 < lat < -10.4 and 105.5 < lon < 105.8  # Christmas Island


def test_twin_round_trip_km_latlon_km_to_1mm(dem):
    """Twin of ``test_real_dem_round_trip_km_latlon_km_to_1mm``."""
    r = read_geotiff(dem[0])
    rng = np.random.default_rng(0)
    x, y = rng.uniform(0, 0.26, 500), rng.uniform(0, 0.18, 500)
    lat, lon = r.geo.to_latlon(x, y)
    x2, y2 = r.geo.from_latlon(lat, lon)
    assert np.max(np.hypot(x2 - x, y2 - y)) * 1e6 < 1.0  # km -> mm


def test_twin_scenario_json_round_trip(dem, tmp_path):
    """Twin of ``test_real_dem_scenario_json_round_trip``."""
    path, stored = dem
    spec = TerrainSpec.from_geotiff(path)
    s = Scenario("crop", bounds=(0, 0.26, 0, 0.18, 0, 800), start=(0.01, 0.09, 250),
                 target=(0.25, 0.1, 250), cell_km=0.005, terrain=spec)
    assert s.geo == spec.geo and s.geo.crs == f"EPSG:{EPSG}"
    s.to_json(tmp_path / "s.json")
    back = Scenario.from_json(tmp_path / "s.json")
    assert back == s and back.geo == s.geo
    np.testing.assert_array_equal(back.heights(), s.heights())
    np.testing.assert_array_equal(s.heights(), stored[::-1])
    wrong = s.replace(cell_km=0.01, bounds=(0, 0.52, 0, 0.36, 0, 800))
    with pytest.raises(ValueError, match="pixel size"):
        wrong.heights()
    with pytest.raises(ValueError, match="x_min = y_min = 0"):
        s.replace(bounds=(0.005, 0.265, 0, 0.18, 0, 800), start=(0.02, 0.09, 250))


# ---------------------------------------------------------------------------------------
# Twins of tests/test_scenario.py's real-DEM tests
# ---------------------------------------------------------------------------------------

def test_twin_geotiff_loads_and_matches_npy(dem, tmp_path):
    """Twin of ``test_real_dem_geotiff_loads_and_matches_npy``: the GeoTIFF read as a
    plain height image (rows as stored) and a ``.npy`` of the same values load to the
    same array; flipped, it is the georeferenced grid (row 0 south)."""
    path, stored = dem
    h = load_heights(path)
    assert h.shape == (37, 53) and h.dtype == np.float32
    np.save(tmp_path / "crop.npy", stored)
    np.testing.assert_array_equal(h, load_heights(tmp_path / "crop.npy"))
    np.testing.assert_array_equal(h, stored)
    np.testing.assert_array_equal(load_heights(path, flip_y=True),
                                  read_geotiff(path).heights.astype(np.float32))


def test_twin_scenario_plans(dem, tmp_path):
    """Twin of ``test_real_dem_scenario_plans``: a scenario on the GeoTIFF through
    ``TerrainSpec.from_file``, its JSON, a problem and its cost."""
    path, stored = dem
    cell = 0.005
    s = Scenario(name="crop", bounds=(0.0, 52 * cell, 0.0, 36 * cell, 0.0, 600.0),
                 start=(0.01, 0.01, 350.0), target=(0.25, 0.17, 350.0), cell_km=cell,
                 terrain=TerrainSpec.from_file(path),
                 threats=(Threat("radar", 0.13, 0.09, radius_km=0.05),),
                 uah=UAHParams(speed_kmh=60.0, h_safe=20.0), cost=CostParams(d_min_km=0.01))
    assert s.geo is not None and s.geo.crs == f"EPSG:{EPSG}"
    s.to_json(tmp_path / "crop.json")
    assert Scenario.from_json(tmp_path / "crop.json") == s
    p = uah_jax.make_problem(s, n_waypoints=6)
    E = jnp.concatenate([jnp.linspace(0.03, 0.23, 6), jnp.full(6, 400.0)])
    t, j = jax.jit(lambda p, E: (uah_jax.cost_terms(p, E), uah_jax.path_cost(p, E)))(p, E)
    assert float(stored.max()) + 20.0 < 400.0
    assert float(t.g3) == 0.0  # 400 m clears the terrain + H_safe
    assert np.isfinite(float(j))


# ---------------------------------------------------------------------------------------
# Twin of tests/geo/test_geo_zones.py's real-DEM zone (``dem_zone``)
# ---------------------------------------------------------------------------------------

def _feature(geom, **props):
    return {"type": "Feature", "geometry": geom, "properties": props}


def _zone_scenario(path, ring, margin_m, s_xy, t_xy, **options):
    """``geo_scenario`` on the GeoTIFF ``path`` with one GeoJSON zone ``ring`` (local km,
    written as lon/lat) and S, T given as the lat/lon of local points ``s_xy``, ``t_xy``."""
    geo = read_geotiff(path).geo
    lat, lon = geo.to_latlon([p[0] for p in ring], [p[1] for p in ring])
    gj = {"type": "FeatureCollection", "features": [_feature(
        {"type": "Polygon", "coordinates": [[[float(a), float(b)] for a, b in zip(lon, lat)]]},
        name="exclusion", margin_m=margin_m)]}
    (slat, slon), (tlat, tlon) = (geo.to_latlon(*s_xy), geo.to_latlon(*t_xy))
    return geo_scenario(path, gj, start=(float(slat), float(slon)),
                        target=(float(tlat), float(tlon)), **options)


def test_twin_zone_distance_on_a_geotiff_equals_shapely(dem):
    """Twin of ``test_zone_distance_on_the_real_dem_equals_shapely``: a GeoJSON zone
    blocking the straight S -> T line, through ``geo_scenario`` (S and T as lat/lon)."""
    path, _ = dem
    ring = [(0.10, 0.03), (0.15, 0.04), (0.16, 0.16), (0.11, 0.15), (0.10, 0.03)]  # km
    s = _zone_scenario(path, ring, 5, (0.02, 0.09), (0.24, 0.09))
    assert s.start[:2] == pytest.approx((0.02, 0.09), abs=1e-9)
    (zone,) = s.zones
    np.testing.assert_allclose(zone.polygons[0][0], ring, atol=1e-9)
    problem = uah_jax.make_problem(s, field=scenario_field(s), n_waypoints=6)
    rng = np.random.default_rng(0)
    x, y = rng.uniform(0, 0.26, 2000), rng.uniform(0, 0.18, 2000)
    d2, _ = jax.jit(problem.field.sample)(jnp.asarray(x, jnp.float32),
                                          jnp.asarray(y, jnp.float32), jnp.zeros(2000))
    ref = shapely.distance(shapely.Polygon(ring), shapely.points(x, y))
    np.testing.assert_allclose(np.sqrt(np.asarray(d2[-1], np.float64)), ref, atol=1e-5)
    a = jax.jit(uah_jax.assess)(problem, uah_jax.straight_line(problem))
    assert not bool(a.clear)


@pytest.fixture(scope="module")
def wide_zone(wide_dem):
    """A scenario on the 6 x 3 km GeoTIFF whose GeoJSON zone blocks the straight S -> T
    line (the real-DEM ``dem_zone``'s twin, at a speed the small map allows turning)."""
    ring = [(2.6, 0.6), (3.4, 0.7), (3.3, 2.4), (2.7, 2.3), (2.6, 0.6)]  # km; blocks y = 1.5
    s = _zone_scenario(wide_dem, ring, 50, (0.3, 1.5), (5.7, 1.5),
                       uah=UAHParams(speed_kmh=60.0))
    problem = uah_jax.make_problem(s, field=scenario_field(s), n_waypoints=6)
    assert not bool(jax.jit(uah_jax.assess)(problem, uah_jax.straight_line(problem)).clear)
    return s, problem


def test_twin_registry_optimiser_clears_the_zone(wide_zone, tmp_path):
    """Twin of ``test_registry_optimiser_clears_the_zone_on_the_real_dem``."""
    check_optimiser_clears_the_zone(*wide_zone, tmp_path, max_iter=100)


def test_twin_plan_path_clears_the_zone(wide_zone, tmp_path):
    """Twin of ``test_plan_path_clears_the_zone_on_the_real_dem``."""
    check_plan_path_clears_the_zone(*wide_zone, tmp_path, max_evals=1000)


# ---------------------------------------------------------------------------------------
# GeoJSON bounds on a non-square map
# ---------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def wide_dem(tmp_path_factory):
    """A 6 x 3 km DEM (100 m pixels, 31 rows x 61 columns): x and y ranges differ."""
    return _write(tmp_path_factory.mktemp("wide") / "wide.tif", _stored(31, 61), 100.0)


@pytest.fixture(scope="module")
def wide(wide_dem):
    return Scenario("wide", bounds=(0.0, 6.0, 0.0, 3.0, 0.0, 800.0), start=(0.5, 1.5, 400.0),
                    target=(5.5, 1.5, 400.0), cell_km=0.1,
                    terrain=TerrainSpec.from_geotiff(wide_dem))


def _point(geo, x, y):
    lat, lon = geo.to_latlon(x, y)
    return _feature({"type": "Point", "coordinates": [float(lon), float(lat)]},
                    kind="gun", radius_m=300, name="p")


def _square(geo, x, y, half=0.2):
    ring = [(x - half, y - half), (x + half, y - half), (x + half, y + half),
            (x - half, y + half), (x - half, y - half)]
    lat, lon = geo.to_latlon([p[0] for p in ring], [p[1] for p in ring])
    return _feature({"type": "Polygon",
                     "coordinates": [[[float(a), float(b)] for a, b in zip(lon, lat)]]},
                    name="sq")


OUTSIDE = r"lies outside the terrain: .* map x in \[0\.0, 6\.0\], y in \[0\.0, 3\.0\]"


@pytest.mark.parametrize("x, y", [(1.0, 4.0),   # inside x's range, outside y's
                                  (2.0, -0.5),  # the same, south of the map
                                  (7.0, 1.0),   # inside y's range, outside x's
                                  (-0.4, 2.5)])
@pytest.mark.parametrize("shape", ["point", "polygon"])
def test_geojson_outside_one_axis_is_refused(wide, x, y, shape):
    geo = wide.geo
    feat = _point(geo, x, y) if shape == "point" else _square(geo, x, y)
    gj = {"type": "FeatureCollection", "features": [feat]}
    what = r"its Point" if shape == "point" else r"ring 0"
    with pytest.raises(ValueError, match=rf"feature 0 \(name '(p|sq)'\).*{what} {OUTSIDE}"):
        read_geojson(gj, geo, wide.bounds)
    with pytest.raises(ValueError, match=rf"feature 0 .*{OUTSIDE}"):
        add_geojson(wide, gj)


@pytest.mark.parametrize("x, y", [(5.0, 2.0),    # x beyond y's range: x checked on x's
                                  (0.3, 2.8),    # y near its top
                                  (5.7, 0.25)])
def test_geojson_inside_a_non_square_map_is_accepted(wide, x, y):
    geo = wide.geo
    # Squares with x beyond y's range and y near its top, inside the map.
    gj = {"type": "FeatureCollection", "features": [
        _point(geo, x, y), _square(geo, 5.0, 1.5), _square(geo, 1.0, 2.7)]}
    threats, zones = read_geojson(gj, geo, wide.bounds)
    assert (threats[0].x, threats[0].y) == pytest.approx((x, y), abs=1e-9)
    assert np.max(np.asarray(zones[0].polygons[0][0])[:, 0]) == pytest.approx(5.2, abs=1e-9)
    s = add_geojson(wide, gj)
    assert len(s.threats) == 1 and len(s.zones) == 2


# ---------------------------------------------------------------------------------------
# The .plan home: the ground under S
# ---------------------------------------------------------------------------------------

def test_plan_home_altitude_is_the_ground_under_s(tmp_path):
    """``plannedHomePosition[2]`` (and the ``.waypoints`` home, item 0) is the terrain's
    AMSL height at S — SciPy's bilinear interpolation of the written file — not S's
    flight altitude. The heights are loaded shifted (``z_offset``), so AMSL differs from
    the local z."""
    stored = _stored(31, 61)
    path = _write(tmp_path / "wide.tif", stored, 100.0)
    spec = TerrainSpec.from_geotiff(path, z_offset=-50.0)
    assert spec.geo.amsl_offset_m == 50.0
    sx, sy = 0.537, 1.234  # not a node
    ground = float(_ground_amsl(stored, 0.1, sx, sy)[0])
    z_s = ground - 50.0 + 150.0  # S flies 150 m above the ground (local z)
    s = Scenario("wide", bounds=(0.0, 6.0, 0.0, 3.0, 0.0, 800.0), start=(sx, sy, z_s),
                 target=(5.5, 1.5, 400.0), cell_km=0.1, terrain=spec)
    assert float(s.terrain_model().height(sx, sy)) + 50.0 == pytest.approx(ground, abs=1e-3)
    wp = np.array([[sx, sy, z_s], [2.0, 1.6, 400.0], [4.0, 1.4, 400.0], [5.5, 1.5, 400.0]])
    export(wp, tmp_path / "m.plan", scenario=s, force=True)
    plan = json.loads((tmp_path / "m.plan").read_text())
    home = plan["mission"]["plannedHomePosition"]
    lat, lon = s.geo.to_latlon(sx, sy)
    assert abs(home[0] - float(lat)) < 1e-7 and abs(home[1] - float(lon)) < 1e-7
    assert home[2] == pytest.approx(ground, abs=1e-3)
    assert home[2] == pytest.approx(s.geo.amsl(z_s) - 150.0, abs=1e-3)  # not S's altitude
    takeoff = plan["mission"]["items"][0]
    assert takeoff["command"] == 22
    assert takeoff["params"][6] == pytest.approx(z_s + 50.0, abs=1e-3)  # S's altitude, AMSL
    export(wp, tmp_path / "m.waypoints", scenario=s, force=True)
    item0 = (tmp_path / "m.waypoints").read_text().splitlines()[1].split("\t")
    assert item0[0] == "0" and float(item0[10]) == pytest.approx(ground, abs=1e-3)
