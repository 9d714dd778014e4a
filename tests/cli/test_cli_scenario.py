"""``uah-jax scenario DEM.tif [ZONES.geojson] --start LAT,LON --target LAT,LON -o FILE``.

The DEM is a small GeoTIFF written here with tifffile (UTM 48S, near Christmas Island:
latitude -10.5, longitude 105; 100 m pixels, heights
``100 + 10 i + j`` at row i from the south and column j: a plane, so the bilinear height
anywhere is that plane, worked by hand), in the southern hemisphere so that every
``--start`` is a negative latitude. Expected local coordinates come from pyproj directly
(the file's corner plus half a pixel is the south-west node), not through the library.
Every refusal is one line ``uah-jax: error: ...``, exit status 2, nothing at ``-o``.
"""

from __future__ import annotations

import json
import math
import os
import re

import numpy as np
import pytest

from uah_jax import cli
from uah_jax.cli._common import load_scenario

tifffile = pytest.importorskip("tifffile")
pyproj = pytest.importorskip("pyproj")

EPSG = 32748  # UTM zone 48 south
E0, N_TOP, PIX = 500_000.0, 8_840_000.0, 100.0  # upper-left corner, m
ROWS, COLS = 21, 31  # a 3.0 x 2.0 km map, 0.1 km cells
E_SW, N_SW = E0 + PIX / 2, N_TOP - ROWS * PIX + PIX / 2  # the south-west node


def _plane(x_km, y_km):
    """The DEM's height (m) at local (x, y) km: node (i, j) holds 100 + 10 i + j."""
    return 100.0 + 10.0 * (y_km / 0.1) + x_km / 0.1


def _write_dem(path):
    i, j = np.mgrid[0:ROWS, 0:COLS]
    z = (100.0 + 10.0 * i + j).astype(np.float32)  # row 0 south
    keys = (1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 1, 3072, 0, 1, EPSG)
    tifffile.imwrite(path, z[::-1], extratags=[  # stored north-up
        (34735, "H", 16, keys, True), (33550, "d", 3, (PIX, PIX, 0.0), True),
        (33922, "d", 6, (0, 0, 0, E0, N_TOP, 0), True)])
    return str(path)


_TO_LL = pyproj.Transformer.from_crs(f"EPSG:{EPSG}", "EPSG:4326", always_xy=True)
_FROM_LL = pyproj.Transformer.from_crs("EPSG:4326", f"EPSG:{EPSG}", always_xy=True)


def _latlon(x_km, y_km):
    lon, lat = _TO_LL.transform(E_SW + 1000.0 * x_km, N_SW + 1000.0 * y_km)
    return lat, lon


def _local(lat, lon):
    e, n = _FROM_LL.transform(lon, lat)
    return (e - E_SW) / 1000.0, (n - N_SW) / 1000.0


def _geojson(path, radius_m=300.0):
    def ring(pts):
        return [list(_latlon(x, y))[::-1] for x, y in pts]

    square = [(1.2, 0.6), (1.8, 0.6), (1.8, 1.4), (1.2, 1.4), (1.2, 0.6)]
    data = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"kind": "radar", "radius_m": radius_m},
         "geometry": {"type": "Point", "coordinates": list(_latlon(2.5, 1.5))[::-1]}},
        {"type": "Feature", "properties": {"name": "school", "margin_m": 100},
         "geometry": {"type": "Polygon", "coordinates": [ring(square)]}}]}
    path.write_text(json.dumps(data))
    return str(path)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("scn")
    return {"dir": d, "dem": _write_dem(d / "dem.tif"), "zones": _geojson(d / "zones.geojson")}


S_XY, T_XY = (0.3, 0.4), (2.7, 1.7)


def _ll(xy, agl=None):
    lat, lon = _latlon(*xy)
    return f"{lat!r},{lon!r}" + ("" if agl is None else f",{agl}")


def _fail(capsys, argv):
    """Runs ``argv``: exit status 2 and one line ``uah-jax: error: ...`` on stderr."""
    rc = cli.main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 2, err
    assert len(lines) == 1 and lines[0].startswith("uah-jax: error: "), err
    return lines[0]


def test_scenario_writes_the_json_and_prints_its_summary(files, tmp_path, capsys,
                                                        monkeypatch):
    out = tmp_path / "area.json"
    # "--start -10.5,105.0": argparse alone would read the southern latitude as an option
    argv = ["--no-cache", "scenario", files["dem"], files["zones"], "--start", _ll(S_XY),
            "--target", _ll(T_XY, 80), "-o", str(out)]
    assert argv[5].startswith("-")
    assert cli.main(argv) == 0
    text = capsys.readouterr().out
    d = json.loads(out.read_text())
    assert d["name"] == "area"  # the stem of -o
    assert d["bounds"][:4] == pytest.approx([0.0, 3.0, 0.0, 2.0])
    assert d["cell_km"] == pytest.approx(0.1)
    assert d["terrain"]["path"] == os.path.abspath(files["dem"])
    # S and T: pyproj's local position, the plane's height + AGL (H_safe 30 m by default),
    # rounded up to the mm
    for key, xy, agl in (("start", S_XY, 30.0), ("target", T_XY, 80.0)):
        x, y = _local(*_latlon(*xy))
        assert d[key][:2] == pytest.approx([x, y], abs=1e-6)
        assert d[key][2] == pytest.approx(math.ceil((_plane(x, y) + agl) * 1000) / 1000,
                                          abs=1e-6)
    assert [t["kind"] for t in d["threats"]] == ["radar"]
    assert d["threats"][0]["radius_km"] == pytest.approx(0.3)
    assert len(d["zones"]) == 1 and d["zones"][0]["name"] == "school"
    # the summary
    assert re.search(r"^scenario area: map 3\.000 x 2\.000 km, cell 100 m, 31 x 21 = 651 "
                     r"nodes", text, re.M), text
    sx, sy = _local(*_latlon(*S_XY))
    m = re.search(r"^  S at \(([\d.]+), ([\d.]+)\) km, ([\d.]+) m AMSL \(([\d.]+) m above "
                  r"the ground\)", text, re.M)
    assert m, text
    assert float(m.group(1)) == pytest.approx(sx, abs=6e-4)
    assert float(m.group(2)) == pytest.approx(sy, abs=6e-4)
    assert float(m.group(3)) == pytest.approx(_plane(sx, sy) + 30.0, abs=0.06)
    assert float(m.group(4)) == pytest.approx(30.0, abs=0.06)
    assert re.search(r"^  T at .* \(80\.0 m above the ground\)", text, re.M), text
    assert "1 threat(s) (1 radar), 1 no-fly zone(s): school" in text
    assert f"wrote {out}" in text
    assert f"next: uah-jax plan {out} --export mission.plan" in text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["area.json"]  # no temporary file
    # the file works from another folder: the DEM is found by its absolute path
    monkeypatch.chdir(files["dir"].parent)
    s = load_scenario(str(out))
    assert s.geo.crs == f"EPSG:{EPSG}" and s.grid_shape == (ROWS, COLS)
    np.testing.assert_allclose(np.asarray(s.heights())[3, 4], 100.0 + 30.0 + 4.0)


def test_scenario_options_reach_the_json(files, tmp_path, capsys):
    out = tmp_path / "o.json"
    assert cli.main(["--no-cache", "scenario", files["dem"], f"--start={_ll(S_XY)}",
                     "--target", _ll(T_XY), "-o", str(out), "--name", "island",
                     "--z-min", "50", "--z-max", "900", "--speed", "120", "--h-safe", "45",
                     "--nodata", "error"]) == 0
    d = json.loads(out.read_text())
    assert d["name"] == "island" and d["bounds"][4:] == [50.0, 900.0]
    assert d["uah"]["speed_kmh"] == 120.0 and d["uah"]["h_safe"] == 45.0
    assert d["terrain"]["nodata"] == "error" and d["threats"] == [] and d["zones"] == []
    x, y = _local(*_latlon(*S_XY))
    assert d["start"][2] == pytest.approx(math.ceil((_plane(x, y) + 45.0) * 1000) / 1000)
    assert "0 threat(s), 0 no-fly zone(s)" in capsys.readouterr().out


def test_scenario_crs_overrides_the_files(tmp_path, capsys):
    """A DEM whose GeoKeys name no CRS is refused by the reader; ``--crs`` supplies it."""
    i, j = np.mgrid[0:ROWS, 0:COLS]
    z = (100.0 + 10.0 * i + j).astype(np.float32)
    dem = tmp_path / "nocrs.tif"
    tifffile.imwrite(dem, z[::-1], extratags=[  # ModelType projected, no ProjectedCSType
        (34735, "H", 8, (1, 1, 0, 1, 1024, 0, 1, 1), True),
        (33550, "d", 3, (PIX, PIX, 0.0), True), (33922, "d", 6, (0, 0, 0, E0, N_TOP, 0), True)])
    out = tmp_path / "c.json"
    argv = ["--no-cache", "scenario", str(dem), "--start", _ll(S_XY), "--target", _ll(T_XY),
            "-o", str(out)]
    assert "nocrs.tif" in _fail(capsys, argv)
    assert cli.main(argv + ["--crs", f"EPSG:{EPSG}"]) == 0
    d = json.loads(out.read_text())
    assert d["terrain"]["geo"]["crs"] == f"EPSG:{EPSG}"
    x, y = _local(*_latlon(*S_XY))
    assert d["start"][:2] == pytest.approx([x, y], abs=1e-6)


def _garbage(d):
    p = d / "garbage.tif"
    p.write_bytes(b"this is not a TIFF file at all\n" * 4)
    return str(p)


def _truncated(d, dem):
    p = d / "cut.tif"
    data = open(dem, "rb").read()
    p.write_bytes(data[: len(data) // 2])
    return str(p)


def _bad_json(d):
    p = d / "bad.geojson"
    p.write_text("{not json")
    return str(p)


@pytest.mark.parametrize("case, needles", [
    ("swapped", ["--start latitude", "swapped with longitude", "LAT,LON"]),
    ("one number", ["--start", "LAT,LON"]),
    ("not numbers", ["--target", "LAT,LON"]),
    ("four numbers", ["--start", "LAT,LON"]),
    ("nan", ["--start", "finite"]),
    ("outside", ["start"]),
    ("out is a folder", ["existing folder"]),
    ("out folder missing", ["does not exist"]),
    ("out suffix", [".json"]),
    ("dem missing", ["nope.tif"]),
    ("garbage tiff", ["garbage.tif"]),
    ("truncated tiff", ["cut.tif"]),
    ("geojson invalid", ["bad.geojson"]),
    ("geojson missing", ["nope.geojson"]),
    ("geojson bad radius", ["feature 0", "radius_m"]),
    ("speed", ["--speed"]),
])
def test_scenario_refusals_are_one_line(files, tmp_path, capsys, case, needles):
    out = tmp_path / "area.json"
    dem, zones = files["dem"], files["zones"]
    start, target = _ll(S_XY), _ll(T_XY)
    extra = []
    if case == "swapped":
        lat, lon = _latlon(*S_XY)
        start = f"{lon!r},{lat!r}"  # 105.x as a latitude: out of range
    elif case == "one number":
        start = "10.5"
    elif case == "not numbers":
        target = "north,east"
    elif case == "four numbers":
        start = "1,2,3,4"
    elif case == "nan":
        start = "nan,15"
    elif case == "outside":
        start = _ll((5.0, 1.0))  # 2 km east of the DEM
    elif case == "out is a folder":
        out = tmp_path
    elif case == "out folder missing":
        out = tmp_path / "no" / "area.json"
        dem = str(tmp_path / "nope.tif")  # the destination is checked first
    elif case == "out suffix":
        out = tmp_path / "area.plan"
    elif case == "dem missing":
        dem = str(tmp_path / "nope.tif")
    elif case == "garbage tiff":
        dem = _garbage(tmp_path)
    elif case == "truncated tiff":
        dem = _truncated(tmp_path, files["dem"])
    elif case == "geojson invalid":
        zones = _bad_json(tmp_path)
    elif case == "geojson missing":
        zones = str(tmp_path / "nope.geojson")
    elif case == "geojson bad radius":
        zones = _geojson(tmp_path / "neg.geojson", radius_m=-100.0)
    elif case == "speed":
        extra = ["--speed", "-5"]
    line = _fail(capsys, ["--no-cache", "scenario", dem, zones, "--start", start,
                          "--target", target, "-o", str(out), *extra])
    for needle in needles:
        assert needle in line, line
    if out != tmp_path:
        assert not os.path.exists(out)
    assert not [p for p in tmp_path.rglob(".*") if p.is_file()]  # no temporary file left
