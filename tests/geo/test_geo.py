"""Georeferenced terrain: GeoTIFF tags, orientation, nodata, Geo transforms, JSON round trip.

The real DEM (GDA94 / MGA zone 48, 5 m pixels) is read from ``../shared/data/`` and the
tests that need it skip when that folder is absent. pyproj is the independent check:
pixel coordinates are computed from the raw tags by hand and transformed with pyproj
directly, not through the library.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import uah_jax
from uah_jax.geo import Geo, read_geotiff
from uah_jax.scenario import Scenario, TerrainSpec

tifffile = pytest.importorskip("tifffile")
pyproj = pytest.importorskip("pyproj")

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
DEM = DATA / "spso_christmas_terrain.tif"
needs_dem = pytest.mark.skipif(not DEM.exists(), reason=f"real DEM not found at {DEM}")


# ---------------------------------------------------------------------------------------
# The real DEM
# ---------------------------------------------------------------------------------------

@needs_dem
def test_real_dem_georeferencing_and_orientation():
    r = read_geotiff(DEM)
    assert r.geo.crs == "EPSG:28348"
    assert r.cell_km == pytest.approx(0.005)
    assert r.shape == (879, 1045)
    assert r.n_filled == 0
    assert r.flipped == (True, False)  # stored north-up: rows reversed so +y is north
    raw = tifffile.imread(DEM)
    np.testing.assert_array_equal(r.heights, raw[::-1].astype(np.float64))
    # +y is north: the library's last row is the file's first (northernmost) row.
    np.testing.assert_array_equal(r.heights[-1], raw[0])


@needs_dem
def test_real_dem_pixel_to_projected_and_latlon_against_pyproj():
    with tifffile.TiffFile(DEM) as tif:
        tags = {t.code: t.value for t in tif.pages[0].tags.values()}
    sx, sy = tags[33550][:2]
    _, _, _, e0, n0, _ = tags[33922]
    r = read_geotiff(DEM)
    h = r.shape[0]
    for row, col in [(0, 0), (123, 456), (878, 1044), (400, 17)]:
        # By hand from the raw tags: pixel-is-area, so the node is the pixel centre.
        e = e0 + (col + 0.5) * sx
        n = n0 - (row + 0.5) * sy
        # The same node in the library's grid: row counted from the south.
        i, j = h - 1 - row, col
        x, y = j * r.cell_km, i * r.cell_km
        pe, pn = r.geo.to_projected(x, y)
        assert abs(pe - e) < 1e-6 and abs(pn - n) < 1e-6
        assert r.heights[i, j] == tifffile.imread(DEM)[row, col]
        lon_ref, lat_ref = pyproj.Transformer.from_crs(
            "EPSG:28348", "EPSG:4326", always_xy=True).transform(e, n)
        lat, lon = r.geo.to_latlon(x, y)
        # Within 1 m: 1e-5 degrees of latitude is ~1.1 m; compare in metres.
        g = pyproj.Geod(ellps="WGS84")
        _, _, dist = g.inv(float(lon), float(lat), lon_ref, lat_ref)
        assert dist < 1.0
    # Christmas Island.
    lat, lon = r.geo.to_latlon(2.6, 2.2)
    assert -10.6 < lat < -10.4 and 105.5 < lon < 105.8


@needs_dem
def test_real_dem_round_trip_km_latlon_km_to_1mm():
    r = read_geotiff(DEM)
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 5.22, 500)
    y = rng.uniform(0, 4.39, 500)
    lat, lon = r.geo.to_latlon(x, y)
    x2, y2 = r.geo.from_latlon(lat, lon)
    assert np.max(np.hypot(x2 - x, y2 - y)) * 1e6 < 1.0  # km -> mm


@needs_dem
def test_real_dem_scenario_json_round_trip(tmp_path):
    spec = TerrainSpec.from_geotiff(DEM)
    s = Scenario("spso", bounds=(0, 5.22, 0, 4.39, 0, 800), start=(0.3, 2.0, 250),
                 target=(5.0, 2.2, 250), cell_km=0.005, terrain=spec)
    assert s.geo == spec.geo and s.geo.crs == "EPSG:28348"
    s.to_json(tmp_path / "s.json")
    back = Scenario.from_json(tmp_path / "s.json")
    assert back == s and back.geo == s.geo
    np.testing.assert_array_equal(back.heights(), s.heights())
    np.testing.assert_array_equal(s.heights(), read_geotiff(DEM).heights.astype(np.float32))
    wrong = s.replace(cell_km=0.01, bounds=(0, 10.44, 0, 8.78, 0, 800))  # no read yet
    with pytest.raises(ValueError, match="pixel size"):
        wrong.heights()
    with pytest.raises(ValueError, match="x_min = y_min = 0"):
        s.replace(bounds=(1, 6.22, 0, 4.39, 0, 800), start=(1.3, 2, 250))


# ---------------------------------------------------------------------------------------
# Generated GeoTIFFs with a known transform
# ---------------------------------------------------------------------------------------

E0, N0, PIX = 500_000.0, 6_200_000.0, 10.0  # upper-left corner, UTM 33N, 10 m pixels


def _geokeys(epsg: int, point: bool = False):
    # version 1.1.0, 3 keys: ModelType projected, RasterType, ProjectedCSType.
    return (1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 2 if point else 1, 3072, 0, 1, epsg)


def _write(path, heights, *, south_up=False, nodata=None, epsg=32633, matrix=False,
           point=False, pixel=(PIX, PIX)):
    """A single-band float32 GeoTIFF. ``heights`` is given south-to-north (row 0 south);
    it is stored north-up (row 0 north) unless ``south_up``."""
    h = heights.shape[0]
    data = np.asarray(heights, np.float32)
    top_n = N0 + h * pixel[1] if south_up else N0
    extratags = [(34735, "H", 16, _geokeys(epsg, point), True)]
    if matrix or south_up:
        e = pixel[1] if south_up else -pixel[1]
        f = N0 if south_up else top_n
        m = (pixel[0], 0, 0, E0, 0, e, 0, f, 0, 0, 0, 0, 0, 0, 0, 1)
        extratags.append((34264, "d", 16, m, True))
    else:
        extratags += [(33550, "d", 3, (pixel[0], pixel[1], 0.0), True),
                      (33922, "d", 6, (0, 0, 0, E0, top_n, 0), True)]
    if nodata is not None:
        extratags.append((42113, "s", 0, f"{nodata}", True))
    stored = data if south_up else data[::-1]
    tifffile.imwrite(path, stored, extratags=extratags)


def _heights(h=6, w=9):
    i, j = np.mgrid[0:h, 0:w]
    return (100.0 + 10.0 * i + j).astype(np.float32)  # rises to the north and east


# A south-up file needs ModelTransformationTag (a positive row step).
@pytest.mark.parametrize("south_up, matrix", [(False, False), (False, True), (True, True)])
def test_generated_geotiff_orientation(tmp_path, south_up, matrix):
    z = _heights()
    path = tmp_path / "dem.tif"
    _write(path, z, south_up=south_up, matrix=matrix)
    r = read_geotiff(path)
    np.testing.assert_array_equal(r.heights, z)  # row 0 south, +y north either way
    assert r.flipped == (not south_up, False)
    assert r.geo.crs == "EPSG:32633" and r.cell_km == pytest.approx(0.01)
    # The south-west node is the pixel centre of the south-west pixel.
    assert r.geo.origin_e == pytest.approx(E0 + PIX / 2)
    south_edge = N0 if south_up else N0 - z.shape[0] * PIX
    assert r.geo.origin_n == pytest.approx(south_edge + PIX / 2)


def test_generated_geotiff_pixel_is_point(tmp_path):
    path = tmp_path / "dem.tif"
    _write(path, _heights(), point=True)
    r = read_geotiff(path)
    assert r.geo.origin_e == pytest.approx(E0)  # the tie point is the node itself
    assert r.geo.origin_n == pytest.approx(N0 - (_heights().shape[0] - 1) * PIX)


def test_generated_geotiff_nodata_nearest_fill_and_warning(tmp_path):
    z = _heights()
    holes = z.copy()
    holes[0, 0] = -9999.0
    holes[3, 4] = -9999.0
    holes[3, 5] = np.nan
    path = tmp_path / "dem.tif"
    _write(path, holes, nodata=-9999)
    with pytest.warns(UserWarning, match="3 nodata node"):
        r = read_geotiff(path)
    assert r.n_filled == 3 and r.nodata == -9999.0
    assert np.all(np.isfinite(r.heights))
    # Nearest valid node: (0, 0) -> (0, 1) or (1, 0); (3, 4) -> a 4-neighbour.
    assert r.heights[0, 0] in (z[0, 1], z[1, 0])
    assert r.heights[3, 4] in (z[2, 4], z[4, 4], z[3, 3])
    assert r.heights[3, 5] in (z[2, 5], z[4, 5], z[3, 6])
    with pytest.raises(ValueError, match="3 nodata node"):
        read_geotiff(path, nodata="error")
    # Through the scenario: warned when loaded, heights filled.
    spec = TerrainSpec.from_geotiff(path)
    s = Scenario("t", bounds=(0, 0.08, 0, 0.05, 0, 500), start=(0, 0, 200),
                 target=(0.08, 0.05, 200), cell_km=0.01, terrain=spec)
    with pytest.warns(UserWarning, match="nodata"):
        h = s.heights()
    np.testing.assert_array_equal(h, r.heights.astype(np.float32))


def test_generated_geotiff_all_nodata_is_an_error(tmp_path):
    path = tmp_path / "dem.tif"
    _write(path, np.full((4, 4), -1.0, np.float32), nodata=-1)
    with pytest.raises(ValueError, match="no valid height"):
        read_geotiff(path)


def test_generated_geotiff_errors(tmp_path):
    z = _heights()
    p = tmp_path / "square.tif"
    _write(p, z, pixel=(10.0, 20.0))
    with pytest.raises(ValueError, match="non-square pixels"):
        read_geotiff(p)
    p = tmp_path / "geographic.tif"
    tifffile.imwrite(p, z, extratags=[
        (34735, "H", 12, (1, 1, 0, 2, 1024, 0, 1, 2, 2048, 0, 1, 4326), True),
        (33550, "d", 3, (0.001, 0.001, 0.0), True), (33922, "d", 6, (0, 0, 0, 10, 50, 0), True)])
    with pytest.raises(ValueError, match="geographic"):
        read_geotiff(p)
    p = tmp_path / "plain.tif"
    tifffile.imwrite(p, z)
    with pytest.raises(ValueError, match="no georeferencing"):
        read_geotiff(p)
    p = tmp_path / "rotated.tif"
    tifffile.imwrite(p, z, extratags=[
        (34735, "H", 16, _geokeys(32633), True),
        (34264, "d", 16, (10, 1, 0, E0, 1, -10, 0, N0, 0, 0, 0, 0, 0, 0, 0, 1), True)])
    with pytest.raises(ValueError, match="rotated"):
        read_geotiff(p)
    with pytest.raises(FileNotFoundError):
        read_geotiff(tmp_path / "missing.tif")
    with pytest.raises(ValueError, match="nodata"):
        read_geotiff(tmp_path / "missing.tif", nodata="zero")


# ---------------------------------------------------------------------------------------
# Geo: local frames, JSON, optional imports
# ---------------------------------------------------------------------------------------

def test_local_frame_centred_on_latlon():
    g = Geo.local(-33.86, 151.21, at_km=(100.0, 100.0))
    lat, lon = g.to_latlon(100.0, 100.0)
    assert lat == pytest.approx(-33.86, abs=1e-12) and lon == pytest.approx(151.21, abs=1e-12)
    # Azimuthal equidistant: 10 km due north of the centre is 10 km on the ellipsoid.
    lat2, lon2 = g.to_latlon(100.0, 110.0)
    _, _, d = pyproj.Geod(ellps="WGS84").inv(151.21, -33.86, float(lon2), float(lat2))
    assert d == pytest.approx(10_000.0, abs=1e-3)
    x, y = g.from_latlon(lat2, lon2)
    assert abs(x - 100.0) < 1e-9 and abs(y - 110.0) < 1e-9
    with pytest.raises(ValueError, match="lat, lon"):
        Geo.local(95.0, 0.0)


def test_generated_terrain_with_origin_round_trips(tmp_path):
    geo = Geo.local(47.4, 8.55, at_km=(100, 100), amsl_offset_m=400.0)
    s = uah_jax.scenarios.map1()
    s = s.replace(terrain=TerrainSpec(style="map1", seed=1, geo=geo))
    s.to_json(tmp_path / "m.json")
    d = json.loads((tmp_path / "m.json").read_text())
    assert d["terrain"]["geo"]["crs"].startswith("+proj=aeqd")
    assert Scenario.from_json(tmp_path / "m.json") == s
    assert float(s.geo.amsl(100.0)) == 500.0
    with pytest.raises(ValueError, match="unknown field"):
        Scenario.from_dict({**d, "terrain": {**d["terrain"], "geo": {"crs": "EPSG:1", "x": 1}}})


def test_importing_uah_jax_imports_no_geo_package():
    code = ("import sys, uah_jax, uah_jax.geo; "
            "print(sorted(m for m in ('pyproj', 'tifffile', 'shapely', 'pymavlink') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"


def test_missing_extra_names_it(monkeypatch):
    from uah_jax import _deps

    monkeypatch.setitem(sys.modules, "pyproj", None)  # makes `import pyproj` fail
    with pytest.raises(ImportError, match=r"uah-jax\[geo\]"):
        _deps.require("pyproj")
    with pytest.raises(ImportError, match=r"uah-jax\[geo\]"):
        Geo.local(12.345, 6.789).to_latlon(0.0, 0.0)  # a CRS not cached yet


def test_lzw_geotiff_read_through_pillow_when_tifffile_lacks_the_codec(tmp_path):
    from PIL import Image, TiffImagePlugin

    z = _heights()
    info = TiffImagePlugin.ImageFileDirectory_v2()
    for tag, typ, value in [(33550, 12, (PIX, PIX, 0.0)),
                            (33922, 12, (0.0, 0.0, 0.0, E0, N0, 0.0)),
                            (34735, 3, _geokeys(32633))]:
        info[tag] = value
        info.tagtype[tag] = typ
    path = tmp_path / "lzw.tif"
    Image.fromarray(z[::-1].copy()).save(path, compression="tiff_lzw", tiffinfo=info)
    with tifffile.TiffFile(path) as tif:
        assert tif.pages.first.compression == 5  # LZW
    r = read_geotiff(path)
    np.testing.assert_array_equal(r.heights, z)
    assert r.geo.crs == "EPSG:32633" and r.geo.origin_e == pytest.approx(E0 + PIX / 2)
