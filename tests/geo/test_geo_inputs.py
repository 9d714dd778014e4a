"""Real-world inputs refused or read right: GeoTIFFs through ``TerrainSpec.from_file``, bad
TIFFs (one line each), GeoJSON properties, names and ``crs``, and start / target given
as latitude and longitude.

Every file is written by the test (tifffile, with GeoKeys). The expected numbers come
from outside the library: pixel values as written, byte offsets as tifffile reports
them, coordinates through pyproj directly.
"""

from __future__ import annotations

import json
import math
import re
import struct

import numpy as np
import pytest

from uah_jax.geo import Geo, geo_scenario, read_geojson, read_geotiff
from uah_jax.geotiff import inspect_tiff
from uah_jax.scenario import Scenario, TerrainSpec

tifffile = pytest.importorskip("tifffile")
pyproj = pytest.importorskip("pyproj")

E0, N0, PIX = 500_000.0, 6_200_000.0, 10.0  # upper-left corner, UTM 33N, 10 m pixels
EPSG = 32633


def _geotags(south_up: bool = False, h: int = 6):
    keys = (1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 1, 3072, 0, 1, EPSG)
    tags = [(34735, "H", 16, keys, True)]
    if south_up:
        m = (PIX, 0, 0, E0, 0, PIX, 0, N0 - h * PIX, 0, 0, 0, 0, 0, 0, 0, 1)
        return tags + [(34264, "d", 16, m, True)]
    return tags + [(33550, "d", 3, (PIX, PIX, 0.0), True),
                   (33922, "d", 6, (0, 0, 0, E0, N0, 0), True)]


def _heights(h=6, w=9):
    i, j = np.mgrid[0:h, 0:w]
    return (100.0 + 10.0 * i + j).astype(np.float32)  # row 0 south: rises north and east


def _write(path, z, *, south_up=False, geo=True, **kw):
    """``z`` given south-to-north; stored north-up (row 0 north) unless ``south_up``."""
    stored = z if south_up else z[::-1]
    tags = _geotags(south_up, z.shape[0]) if geo else []
    tifffile.imwrite(path, np.ascontiguousarray(stored), extratags=tags, **kw)
    return path


def _one_clean_line(msg: str) -> None:
    assert "\n" not in msg
    for leak in ("Traceback", "__init__", "could not convert", "IndexError", "struct.error",
                 "KeyError"):
        assert leak not in msg, msg


def _scenario(spec, h=6, w=9, **kw):
    return Scenario("t", bounds=(0, (w - 1) * PIX / 1000, 0, (h - 1) * PIX / 1000, 0, 500),
                    start=(0, 0, 300), target=((w - 1) * PIX / 1000, (h - 1) * PIX / 1000, 300),
                    cell_km=PIX / 1000, terrain=spec, **kw)


# ---------------------------------------------------------------------------------------
# TerrainSpec.from_file on a GeoTIFF is TerrainSpec.from_geotiff
# ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("south_up", [False, True])
def test_from_file_on_a_geotiff_is_from_geotiff(tmp_path, south_up):
    z = _heights()
    path = _write(tmp_path / "dem.tif", z, south_up=south_up)
    spec = TerrainSpec.from_file(path, z_scale=2.0, z_offset=-50.0)
    assert spec == TerrainSpec.from_geotiff(path, 2.0, -50.0)
    assert spec.georeferenced and spec.geo.crs == f"EPSG:{EPSG}"
    assert spec.geo.amsl_offset_m == 50.0
    # +x east, +y north: row 0 of the heights is the south row as written, whatever the
    # file's row order.
    s = _scenario(spec)
    np.testing.assert_array_equal(s.heights(), z * 2.0 - 50.0)
    # Node (i, j) = (4, 7) is 70 m east, 40 m north of the south-west node: the height
    # the file holds there, sampled through the library's terrain.
    assert float(s.terrain_model().height(0.07, 0.04)) == pytest.approx(float(z[4, 7]) * 2 - 50)
    # The south-west node's projected position, by hand from the tags (pixel centres).
    south_edge = N0 - z.shape[0] * PIX  # both files: the top edge at N0
    assert spec.geo.origin_e == pytest.approx(E0 + PIX / 2)
    assert spec.geo.origin_n == pytest.approx(south_edge + PIX / 2)


def test_from_file_refuses_flip_y_on_a_geotiff(tmp_path):
    path = _write(tmp_path / "dem.tif", _heights())
    with pytest.raises(ValueError, match=r"`flip_y` \(=True\) is refused .*from_geotiff") as e:
        TerrainSpec.from_file(path, flip_y=True)
    _one_clean_line(str(e.value))


def test_plain_tiff_keeps_its_rows_as_stored(tmp_path):
    stored = np.arange(6 * 9, dtype=np.float32).reshape(6, 9) + 10.0
    path = _write(tmp_path / "plain.tif", stored, south_up=True, geo=False)
    spec = TerrainSpec.from_file(path)
    assert not spec.georeferenced and spec.geo is None
    # Row 0 as stored (the image's top row) is y_min; flip_y reverses the rows.
    np.testing.assert_array_equal(_scenario(spec).heights(check=False), stored)
    flipped = _scenario(TerrainSpec.from_file(path, flip_y=True)).heights(check=False)
    np.testing.assert_array_equal(flipped, stored[::-1])


@pytest.mark.parametrize("flip_y", [False, True])
def test_scenario_json_with_a_geotiff_not_marked_georeferenced(tmp_path, flip_y):
    z = _heights()
    _write(tmp_path / "dem.tif", z)
    d = _scenario(TerrainSpec.from_geotiff(tmp_path / "dem.tif")).to_dict()
    d["terrain"] = {"kind": "file", "path": "dem.tif", "flip_y": flip_y}
    (tmp_path / "s.json").write_text(json.dumps(d))
    s = Scenario.from_json(tmp_path / "s.json")  # builds: no I/O
    with pytest.raises(ValueError, match=r"`terrain.path` .* is a GeoTIFF, but the terrain "
                                         r"is not marked `georeferenced`") as e:
        s.heights()
    _one_clean_line(str(e.value))
    assert "from_geotiff" in str(e.value) and '"georeferenced": true' in str(e.value)
    # The fix the message gives works: the heights come out east/north.
    d["terrain"] = {"kind": "file", "path": "dem.tif", "georeferenced": True}
    (tmp_path / "s.json").write_text(json.dumps(d))
    np.testing.assert_array_equal(Scenario.from_json(tmp_path / "s.json").heights(), z)


def test_a_tif_written_after_from_file_is_checked_when_read(tmp_path):
    spec = TerrainSpec.from_file(tmp_path / "later.tif")  # not there yet: a plain spec
    assert not spec.georeferenced
    s = _scenario(spec)
    with pytest.raises(FileNotFoundError):
        s.heights()
    _write(tmp_path / "later.tif", _heights())
    with pytest.raises(ValueError, match="is a GeoTIFF"):
        _scenario(spec).heights()


def test_deflate_and_bigtiff_geotiffs_read_without_extra_codecs(tmp_path):
    z = _heights()
    for name, kw in (("zlib.tif", dict(compression="zlib")), ("big.tif", dict(bigtiff=True))):
        path = _write(tmp_path / name, z, **kw)
        info = inspect_tiff(path)
        assert info.georeferenced and info.bigtiff == (name == "big.tif")
        assert info.compression == (8 if name == "zlib.tif" else 1)
        np.testing.assert_array_equal(read_geotiff(path).heights, z)


# ---------------------------------------------------------------------------------------
# Bad TIFFs: one line naming the file and what is wrong
# ---------------------------------------------------------------------------------------

def _readers(path):
    """Every way the library reads a .tif, each a zero-argument call."""
    return [lambda: read_geotiff(path), lambda: TerrainSpec.from_file(path),
            lambda: TerrainSpec.from_geotiff(path), lambda: inspect_tiff(path)]


def _png_bytes():
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.zeros((4, 4), np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


@pytest.mark.parametrize("content, match", [
    (b"hello", r"is not a TIFF file \(its first bytes are b'hello': a TIFF starts with"),
    (b"", r"is not a TIFF file \(it is empty: 0 bytes\)"),
    (None, r"is not a TIFF file \(its first bytes are b'\\x89PNG\\r\\n\\x1a\\n': it is a "
           r"PNG image\)"),
])
def test_not_a_tiff(tmp_path, content, match):
    path = tmp_path / "dem.tif"
    path.write_bytes(_png_bytes() if content is None else content)
    for read in _readers(path):
        with pytest.raises(ValueError, match=match) as e:
            read()
        assert str(path) in str(e.value)
        _one_clean_line(str(e.value))


def test_truncated_tiff_names_the_byte_it_ends_at(tmp_path):
    good = _write(tmp_path / "good.tif", _heights())
    data = good.read_bytes()
    with tifffile.TiffFile(good) as tif:
        page = tif.pages.first
        pixels_end = max(o + c for o, c in zip(page.dataoffsets, page.databytecounts))
        ifd = page.offset
    assert pixels_end == len(data)  # tifffile writes the pixels last
    path = tmp_path / "cut.tif"
    # Cut inside the pixel data: the exact numbers, from tifffile's own offsets.
    cut = pixels_end - 50
    path.write_bytes(data[:cut])
    for read in _readers(path):
        with pytest.raises(ValueError) as e:
            read()
        msg = str(e.value)
        _one_clean_line(msg)
        assert msg == (f"{str(path)!r} is truncated: it ends at byte {cut} of the "
                       f"{pixels_end} bytes that its pixel data need (copy or download it "
                       "again)")
        assert "imagecodecs" not in msg
    # Cut inside the image directory, and inside the header.
    for cut, what in ((ifd + 5, "image directory"), (6, "header")):
        path.write_bytes(data[:cut])
        with pytest.raises(ValueError, match=rf"is truncated: it ends at byte {cut} of the "
                                             rf"\d+ bytes that its {what} needs"):
            read_geotiff(path)
    # A header pointing past the end (what gave tifffile's bare `IndexError: 0`).
    path.write_bytes(b"II*\x00" + struct.pack("<I", 65535) + b"garbage" * 3)
    with pytest.raises(ValueError, match=r"is truncated: it ends at byte 29 of the 65537 or "
                                         r"more bytes that its image directory needs") as e:
        read_geotiff(path)
    _one_clean_line(str(e.value))


def test_truncated_plain_tiff_through_the_scenario(tmp_path):
    stored = np.arange(6 * 9, dtype=np.float32).reshape(6, 9)
    good = _write(tmp_path / "plain.tif", stored, south_up=True, geo=False)
    spec = TerrainSpec.from_file(good)
    good.write_bytes(good.read_bytes()[:-7])  # cut after the spec was made
    with pytest.raises(ValueError, match="is truncated: it ends at byte") as e:
        _scenario(spec).heights()
    _one_clean_line(str(e.value))


def _with_compression(src, dst, code):
    """``src`` with its Compression tag rewritten to ``code`` (pixels left as they are)."""
    with tifffile.TiffFile(src) as tif:
        at = tif.pages.first.tags["Compression"].valueoffset
    data = bytearray(src.read_bytes())
    struct.pack_into("<H", data, at, code)
    dst.write_bytes(bytes(data))
    return dst


def test_unsupported_compression_is_named_with_the_fix(tmp_path):
    try:
        import imagecodecs  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("imagecodecs is installed: LERC decodes here")
    good = _write(tmp_path / "good.tif", _heights())
    lerc = _with_compression(good, tmp_path / "lerc.tif", 34887)  # LERC: needs imagecodecs
    assert inspect_tiff(lerc).compression == 34887
    for read in (lambda: read_geotiff(lerc), lambda: TerrainSpec.from_file(lerc).geo):
        with pytest.raises(ValueError, match=r"has LERC-compressed pixels \(TIFF compression "
                                             r"34887\).*pip install imagecodecs.*gdal_translate "
                                             r"-co COMPRESS=DEFLATE") as e:
            read()
        _one_clean_line(str(e.value))
    # A code that is no TIFF compression at all: installing a codec would not help.
    odd = _with_compression(good, tmp_path / "odd.tif", 12345)
    with pytest.raises(ValueError, match=r"uses TIFF compression 12345, which is not one") as e:
        read_geotiff(odd)
    assert "imagecodecs" not in str(e.value) and "gdal_translate" in str(e.value)
    # A plain TIFF goes through Pillow, which has no LERC either: named, no imagecodecs.
    plain = _write(tmp_path / "plain.tif", _heights(), south_up=True, geo=False)
    spec = TerrainSpec.from_file(plain)
    _with_compression(plain, plain, 34887)
    with pytest.raises(ValueError, match=r"LERC-compressed pixels .* Pillow cannot decode") as e:
        _scenario(spec).heights()
    _one_clean_line(str(e.value))
    assert "imagecodecs" not in str(e.value)


def test_damaged_directory_is_one_line(tmp_path):
    path = tmp_path / "empty_ifd.tif"
    path.write_bytes(b"II*\x00" + struct.pack("<I", 8) + b"\x00" * 20)
    with pytest.raises(ValueError, match=r"is a damaged TIFF file: its first image directory "
                                         r"\(at byte 8\) has no entries"):
        read_geotiff(path)
    path.write_bytes(b"II*\x00" + struct.pack("<I", 0))
    with pytest.raises(ValueError, match="is a TIFF file with no image"):
        inspect_tiff(path)


# ---------------------------------------------------------------------------------------
# GeoJSON: properties, names, crs
# ---------------------------------------------------------------------------------------

GEO = Geo.local(-33.86, 151.21, at_km=(50.0, 50.0))
BOUNDS = (0, 100, 0, 100, 0, 1000)


def _ll(x, y):
    lat, lon = GEO.to_latlon(x, y)
    return [float(lon), float(lat)]


def _point(props, xy=(20.0, 80.0), **feat):
    return {"type": "Feature", "geometry": {"type": "Point", "coordinates": _ll(*xy)},
            "properties": props, **feat}


def _square(props, **feat):
    ring = [_ll(x, y) for x, y in [(40, 30), (60, 30), (60, 70), (40, 70), (40, 30)]]
    return {"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [ring]},
            "properties": props, **feat}


def _fc(*features, **top):
    return {"type": "FeatureCollection", "features": list(features), **top}


GUN = {"kind": "gun", "radius_m": 500}


def test_radius_m_is_checked_in_metres_and_named():
    gj = _fc(_point(GUN), _point({"kind": "radar", "radius_m": -100, "name": "x"}))
    with pytest.raises(ValueError) as e:
        read_geojson(gj, GEO, BOUNDS)
    assert str(e.value) == ("GeoJSON <dict> feature 1 (name 'x'): property `radius_m` "
                            "(=-100) must be > 0")


@pytest.mark.parametrize("props, match", [
    ({"kind": "tank", "radius_m": 1}, r"property `kind` \(='tank'\) must be one of 'radar', "
                                      r"'missile', 'gun'"),
    ({"radius_m": 1}, r"property `kind` is required \(one of 'radar', 'missile', 'gun'\)"),
    ({"kind": "gun"}, r"property `radius_m` is required"),
    ({"kind": "gun", "radius_m": "big"}, r"property `radius_m` \(='big'\) must be a number"),
    ({"kind": "gun", "radius_m": math.nan}, r"property `radius_m` \(=nan\) must be a finite"),
    ({**GUN, "heading_deg": 30}, r"property `heading_deg` \(=30\) must be a multiple of 45"),
    ({**GUN, "heading": 10}, r"property `heading` \(=10\) must be a multiple of 45"),
    ({**GUN, "intention": 3}, r"property `intention` \(=3\) must be 1 .* or 2"),
    ({**GUN, "speed_kmh": -1}, r"property `speed_kmh` \(=-1\) must be >= 0"),
])
def test_point_property_errors_name_feature_and_property(props, match):
    gj = _fc(_point(GUN), _point({**props, "name": "p"}, id="t2"))
    with pytest.raises(ValueError, match=r"feature 1 \(name 'p', id 't2'\): " + match) as e:
        read_geojson(gj, GEO, BOUNDS)
    _one_clean_line(str(e.value))


@pytest.mark.parametrize("props, match", [
    ({"margin_m": 0}, r"property `margin_m` \(=0\) must be > 0"),
    ({"margin_m": -5}, r"property `margin_m` \(=-5\) must be > 0"),
    ({"kind": "wall"}, r"property `kind` \(='wall'\) must be one of 'radar'"),
])
def test_zone_property_errors_name_feature_and_property(props, match):
    with pytest.raises(ValueError, match=r"feature 0 \(name 'z'\): " + match):
        read_geojson(_fc(_square({**props, "name": "z"})), GEO, BOUNDS)


def test_names_from_name_or_id_into_the_scenario_json(tmp_path):
    gj = _fc(_point({**GUN, "name": "SA-6 site"}), _point(GUN, xy=(30, 30), id=17),
             _point({**GUN, "id": "p-3"}, xy=(70, 30)), _point(GUN, xy=(80, 80)),
             _square({}, id="village"))
    threats, zones = read_geojson(gj, GEO, BOUNDS)
    assert [t.name for t in threats] == ["SA-6 site", "17", "p-3", ""]
    assert zones[0].name == "village"
    s = Scenario("n", bounds=BOUNDS, start=(5, 50, 500), target=(95, 50, 500),
                 terrain=TerrainSpec(style="flat", geo=GEO), threats=threats, zones=zones)
    d = s.to_dict()
    assert [t.get("name") for t in d["threats"]] == ["SA-6 site", "17", "p-3", None]
    s.to_json(tmp_path / "s.json")
    assert Scenario.from_json(tmp_path / "s.json") == s


def test_third_coordinate_is_ignored():
    flat = read_geojson(_fc(_point(GUN)), GEO, BOUNDS)
    high = _point(GUN)
    high["geometry"]["coordinates"] = high["geometry"]["coordinates"] + [850.0]
    assert read_geojson(_fc(high), GEO, BOUNDS) == flat


def _crs(name):
    return {"type": "name", "properties": {"name": name}}


@pytest.mark.parametrize("name", ["urn:ogc:def:crs:OGC:1.3:CRS84", "EPSG:4326",
                                  "urn:ogc:def:crs:EPSG::4326"])
def test_wgs84_crs_changes_nothing(name):
    gj = _fc(_point(GUN), _square({"name": "z"}))
    assert read_geojson({**gj, "crs": _crs(name)}, GEO, BOUNDS) == read_geojson(gj, GEO, BOUNDS)


@pytest.mark.parametrize("crs", [_crs("urn:ogc:def:crs:EPSG::3857"), _crs("EPSG:3857"),
                                 {"type": "EPSG", "properties": {"code": 3857}}])
def test_projected_crs_is_transformed_to_lonlat(crs):
    # Web Mercator positions made by pyproj directly from the lon/lat of known local points.
    to_3857 = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:3857", always_xy=True)

    def merc(x, y):
        return list(to_3857.transform(*_ll(x, y)))

    ring_km = [(40, 30), (60, 30), (60, 70), (40, 70), (40, 30)]
    gj = _fc({"type": "Feature", "geometry": {"type": "Point", "coordinates": merc(20, 80)},
              "properties": GUN},
             {"type": "Feature", "properties": {"name": "z"},
              "geometry": {"type": "Polygon", "coordinates": [[merc(*p) for p in ring_km]]}},
             crs=crs)
    (t,), (z,) = read_geojson(gj, GEO, BOUNDS)
    assert t.x == pytest.approx(20.0, abs=1e-6) and t.y == pytest.approx(80.0, abs=1e-6)
    np.testing.assert_allclose(z.polygons[0][0], ring_km, atol=1e-6)  # km: 1 mm
    # Without the crs member those metres would be read as degrees: refused, not guessed.
    with pytest.raises(ValueError, match=r"outside lon \[-180, 180\]"):
        read_geojson({**gj, "crs": None}, GEO, BOUNDS)


@pytest.mark.parametrize("crs, match", [
    (_crs("EPSG:99999999"), r"its `crs`: 'EPSG:99999999' is not a CRS pyproj understands; "
                            r"reproject .*ogr2ogr -t_srs EPSG:4326"),
    ({"type": "link", "properties": {"href": "http://x/crs", "type": "proj4"}},
     r"its `crs` is a link \('http://x/crs'\), which is not supported"),
    ({"type": "name"}, r"its `crs` .* must be an object with `type` and `properties`"),
    ("EPSG:3857", r"its `crs` .* must be an object"),
])
def test_bad_crs_is_refused(crs, match):
    with pytest.raises(ValueError, match=match) as e:
        read_geojson(_fc(_point(GUN), crs=crs), GEO, BOUNDS)
    _one_clean_line(str(e.value))


def test_crs_on_a_feature_is_refused():
    with pytest.raises(ValueError, match=r"feature 0: has its own `crs` member"):
        read_geojson(_fc(_point(GUN, crs=_crs("EPSG:3857"))), GEO, BOUNDS)


# ---------------------------------------------------------------------------------------
# geo_scenario: start and target as (lat, lon)
# ---------------------------------------------------------------------------------------

@pytest.fixture()
def dem(tmp_path):
    return _write(tmp_path / "dem.tif", _heights(41, 61))  # 600 m x 400 m


def _node_latlon(i, j, h=41):
    """Lat/lon of node (row i from the south, column j), by hand from the tags + pyproj."""
    e = E0 + (j + 0.5) * PIX
    n = N0 - h * PIX + (i + 0.5) * PIX
    lon, lat = pyproj.Transformer.from_crs(f"EPSG:{EPSG}", "EPSG:4326",
                                           always_xy=True).transform(e, n)
    return lat, lon


def test_geo_scenario_places_lat_lon_points(dem):
    s = geo_scenario(dem, start=_node_latlon(5, 3), target=_node_latlon(30, 50))
    assert s.start[:2] == pytest.approx((0.03, 0.05), abs=1e-9)
    assert s.target[:2] == pytest.approx((0.5, 0.3), abs=1e-9)
    z = _heights(41, 61)
    assert s.start[2] == pytest.approx(float(z[5, 3]) + s.uah.h_safe, abs=1e-3)


@pytest.mark.parametrize("start, msg", [
    ((105.61, -10.49), "`start` latitude (=105.61) is out of range [-90, 90] — swapped with "
                       "longitude? (give (lat, lon))"),
    ((math.nan, 15.0), "`start` latitude (=nan) must be a finite number"),
    ((56.0, math.inf), "`start` longitude (=inf) must be a finite number"),
    ((56.0, 200.0), "`start` longitude (=200.0) is out of range [-180, 180]"),
    ((56.0, 15.0, math.nan), "`start` height above ground (=nan) must be a finite number"),
    ((56.0, "15E"), "`start` longitude (='15E') must be a number"),
    ("56,15", "`start` (='56,15') must be (lat, lon) or (lat, lon, height above ground in m)"),
    ((56.0,), "`start` (=(56.0,)) must be (lat, lon) or (lat, lon, height above ground in m)"),
])
def test_geo_scenario_bad_lat_lon(dem, start, msg):
    with pytest.raises(ValueError) as e:
        geo_scenario(dem, start=start, target=_node_latlon(30, 50))
    assert str(e.value) == msg


def test_geo_scenario_point_off_the_dem_names_the_extent(dem):
    corners = [_node_latlon(i, j) for i in (0, 40) for j in (0, 60)]
    lat0, lat1 = min(c[0] for c in corners), max(c[0] for c in corners)
    lon0, lon1 = min(c[1] for c in corners), max(c[1] for c in corners)
    off = (lat1 + 0.01, lon0)
    with pytest.raises(ValueError) as e:
        geo_scenario(dem, start=_node_latlon(5, 3), target=off)
    msg = str(e.value)
    _one_clean_line(msg)
    assert msg.startswith(f"`target` (lat {off[0]!r}, lon {off[1]!r}) lies outside the DEM ")
    got = [float(v) for v in re.search(r"lat \[(\S+), (\S+)\], lon \[(\S+), (\S+)\]",
                                       msg).groups()]
    # The DEM's extent: its corner nodes' lat/lon, by pyproj from the tags (to ~1 m; the
    # edges of a UTM rectangle bow by less than that over 600 m).
    np.testing.assert_allclose(got, [lat0, lat1, lon0, lon1], atol=2e-5)
    assert "x in [0, 0.600], y in [0, 0.400] km" in msg and "swapped" not in msg


def test_geo_scenario_swapped_point_on_a_dem_where_both_fit(tmp_path):
    # A DEM near (lat 10, lon 20) in UTM 34N: (20, 10) given as (lat, lon) is a valid
    # point elsewhere; swapped it is on the DEM, and the message says so.
    e0, n0 = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32634",
                                         always_xy=True).transform(20.0, 10.0)
    keys = (1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 1, 3072, 0, 1, 32634)
    tifffile.imwrite(tmp_path / "d.tif", _heights(41, 61), extratags=[
        (34735, "H", 16, keys, True), (33550, "d", 3, (PIX, PIX, 0.0), True),
        (33922, "d", 6, (0, 0, 0, e0 - 300, n0 + 200, 0), True)])
    with pytest.raises(ValueError, match=r"`start` \(lat 20.0, lon 10.0\) lies outside the "
                                         r"DEM .* — swapped\? \(10.0, 20.0\) is on it: give "
                                         r"\(lat, lon\)"):
        geo_scenario(tmp_path / "d.tif", start=(20.0, 10.0), target=(10.0, 20.0))


def test_geo_scenario_crs_for_a_file_without_one(tmp_path):
    keys = (1, 1, 0, 1, 1024, 0, 1, 1)  # ModelType projected, no ProjectedCSType
    tifffile.imwrite(tmp_path / "d.tif", _heights(41, 61)[::-1].copy(), extratags=[
        (34735, "H", 8, keys, True), (33550, "d", 3, (PIX, PIX, 0.0), True),
        (33922, "d", 6, (0, 0, 0, E0, N0, 0), True)])
    with pytest.raises(ValueError, match="pass `crs=` explicitly"):
        geo_scenario(tmp_path / "d.tif", start=_node_latlon(5, 3), target=_node_latlon(30, 50))
    s = geo_scenario(tmp_path / "d.tif", start=_node_latlon(5, 3), target=_node_latlon(30, 50),
                     crs=f"EPSG:{EPSG}")
    assert s.geo.crs == f"EPSG:{EPSG}"
    assert s.start[:2] == pytest.approx((0.03, 0.05), abs=1e-9)
