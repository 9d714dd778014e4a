"""What a flight needs, read back by the real parsers: the speed item and the end item
(pymavlink's loader and its MAVLink constants), the ``.plan`` field by field against
QGroundControl's format, the fences (shapely: each zone buffered by its margin, its holes
cut open), the time-stamped zones (KML ``TimeSpan`` read with ElementTree, GeoJSON times)
and the writer named truthfully.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import xml.etree.ElementTree as ET
from types import SimpleNamespace

import numpy as np
import pytest

import uah_jax
from uah_jax.geo import Geo, export
from uah_jax.geo._fence import FENCE_QUAD_SEGS, fence_radius_km, hole_free, zone_fence
from uah_jax.scenario import NoFlyZone, Scenario, TerrainSpec, Threat

pytest.importorskip("pyproj")
shapely = pytest.importorskip("shapely")
from shapely.geometry import Polygon, shape  # noqa: E402
from shapely.ops import unary_union  # noqa: E402

EXT = ((20.0, 12.0), (32.0, 12.0), (32.0, 24.0), (20.0, 24.0), (20.0, 12.0))
HOLE = ((23.0, 15.0), (23.0, 21.0), (29.0, 21.0), (29.0, 15.0), (23.0, 15.0))
S, T = (2.0, 3.0, 600.0), (58.0, 11.0, 600.0)
OFFSET = 15.0
KML = {"k": "http://www.opengis.net/kml/2.2"}
START = "2025-06-01T08:00:00Z"
HAS_NAMES = "name" in {f.name for f in dataclasses.fields(Threat)}


@pytest.fixture(scope="module")
def site():
    zone = NoFlyZone(polygons=((EXT, HOLE),), name="range", margin_km=1.0)
    named = {"name": "Battery A"} if HAS_NAMES else {}
    return Scenario(
        name="site", bounds=(0.0, 60.0, 0.0, 40.0, 0.0, 2000.0), start=S, target=T,
        cell_km=0.5,
        terrain=TerrainSpec(style="map1", seed=3,
                            geo=Geo.local(-10.5, 105.6, at_km=(30.0, 20.0),
                                          amsl_offset_m=OFFSET)),
        threats=(Threat("gun", 45.0, 2.0, speed_kmh=0.0, radius_km=4.0),
                 Threat("radar", 45.0, 33.0, radius_km=4.0, **named)),
        zones=(zone,))


@pytest.fixture(scope="module")
def route():
    return np.asarray([S, (30.0, 7.0, 600.0), T], np.float64)


def _ground_amsl(scenario, x, y):
    """Independent bilinear DEM height (SciPy) + the datum's AMSL offset."""
    from scipy.interpolate import RegularGridInterpolator

    h = np.asarray(scenario.heights(), np.float64)
    c = scenario.cell_km
    f = RegularGridInterpolator((c * np.arange(h.shape[0]), c * np.arange(h.shape[1])), h)
    return float(f([[y, x]])[0]) + OFFSET


# ---------------------------------------------------------------------------------------
# .waypoints through pymavlink
# ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("end", ["land", "rtl", "loiter"])
def test_waypoints_speed_and_end_items(tmp_path, site, route, end):
    mavwp = pytest.importorskip("pymavlink.mavwp")
    from pymavlink import mavutil

    mav = mavutil.mavlink
    path = tmp_path / "m.waypoints"
    if end == "rtl":
        with pytest.warns(UserWarning, match="neither planned nor checked"):
            export(route, path, scenario=site, end=end)
    else:
        export(route, path, scenario=site, end=end)
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == 1 + 1 + 1 + (len(route) - 1) + 1
    lat, lon = site.geo.to_latlon(route[:, 0], route[:, 1])
    home, takeoff, speed = loader.wp(0), loader.wp(1), loader.wp(2)
    assert home.current == 1 and home.frame == mav.MAV_FRAME_GLOBAL
    assert home.z == pytest.approx(_ground_amsl(site, *route[0, :2]), abs=2e-3)
    assert takeoff.command == mav.MAV_CMD_NAV_TAKEOFF and takeoff.frame == mav.MAV_FRAME_GLOBAL
    assert takeoff.z == pytest.approx(route[0, 2] + OFFSET, abs=1e-3)
    # DO_CHANGE_SPEED: param 1 the speed type, 2 the speed in m/s, 3 throttle (-1: no
    # change), 4 0 (absolute / reserved), as MAVLink's common set defines them.
    assert speed.command == mav.MAV_CMD_DO_CHANGE_SPEED == 178
    assert speed.frame == mav.MAV_FRAME_MISSION
    assert speed.param1 == mav.SPEED_TYPE_GROUNDSPEED == 1
    assert mav.enums["SPEED_TYPE"][1].name == "SPEED_TYPE_GROUNDSPEED"
    assert "Speed type" in mav.enums["MAV_CMD"][178].param[1]
    assert "Throttle" in mav.enums["MAV_CMD"][178].param[3]
    assert speed.param2 == pytest.approx(site.uah.speed_kmh / 3.6, rel=1e-6)
    assert speed.param3 == -1 and speed.param4 == 0
    for i in range(1, len(route)):
        w = loader.wp(i + 2)
        assert w.command == mav.MAV_CMD_NAV_WAYPOINT and w.frame == mav.MAV_FRAME_GLOBAL
        assert abs(w.x - lat[i]) < 1e-7 and abs(w.y - lon[i]) < 1e-7
        assert w.z == pytest.approx(route[i, 2] + OFFSET, abs=1e-3)
    last = loader.wp(loader.count() - 1)
    if end == "land":
        assert last.command == mav.MAV_CMD_NAV_LAND == 21 and last.frame == mav.MAV_FRAME_GLOBAL
        assert abs(last.x - lat[-1]) < 1e-7 and abs(last.y - lon[-1]) < 1e-7
        assert last.z == pytest.approx(_ground_amsl(site, *route[-1, :2]), abs=2e-3)
    elif end == "rtl":
        assert last.command == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH == 20
        assert last.frame == mav.MAV_FRAME_MISSION
    else:
        assert last.command == mav.MAV_CMD_NAV_LOITER_UNLIM == 17
        assert abs(last.x - lat[-1]) < 1e-7 and abs(last.y - lon[-1]) < 1e-7
        assert last.z == pytest.approx(route[-1, 2] + OFFSET, abs=1e-3)  # T's altitude
    # The metadata beside it: QGroundControl's text loader rejects '#' lines.
    assert not any(line.startswith("#") for line in path.read_text().splitlines())
    meta = json.loads((tmp_path / "m.waypoints.json").read_text())
    assert meta["end"] == end and meta["checks"]["ok"] is True and meta["forced"] is None
    assert (meta["end_note"] is not None) == (end == "rtl")


# ---------------------------------------------------------------------------------------
# .plan, field by field
# ---------------------------------------------------------------------------------------

COORD_KEYS = {"AMSLAltAboveTerrain", "Altitude", "AltitudeMode", "autoContinue", "command",
              "doJumpId", "frame", "params", "type"}
COMMAND_KEYS = {"autoContinue", "command", "doJumpId", "frame", "params", "type"}


@pytest.mark.parametrize("end, above_terrain", [("land", False), ("rtl", False),
                                                ("loiter", True), ("land", True)])
def test_plan_items(tmp_path, site, route, end, above_terrain):
    path = tmp_path / "m.mission"  # QGroundControl opens .mission as JSON
    with pytest.warns(UserWarning) if end == "rtl" else _no_warning():
        export(route, path, scenario=site, end=end, above_terrain=above_terrain,
               firmware="ardupilot")
    plan = json.loads(path.read_text())
    assert plan["fileType"] == "Plan" and plan["groundStation"] == f"uah-jax {uah_jax.__version__}"
    m = plan["mission"]
    assert m["firmwareType"] == 3 and m["cruiseSpeed"] == pytest.approx(200 / 3.6)
    items = m["items"]
    lat, lon = site.geo.to_latlon(route[:, 0], route[:, 1])
    amsl = route[:, 2] + OFFSET
    ground = [_ground_amsl(site, x, y) for x, y, _ in route]
    mode = 3 if above_terrain else 2
    want = ([(22, 0, route[0])] + [(178, 2, None)] + [(16, 0, p) for p in route[1:]]
            + [({"land": 21, "rtl": 20, "loiter": 17}[end], 2 if end == "rtl" else 0,
                None if end == "rtl" else route[-1])])
    assert [it["command"] for it in items] == [w[0] for w in want]
    for j, (item, (cmd, frame, _)) in enumerate(zip(items, want)):
        assert item["doJumpId"] == j + 1 and item["frame"] == frame
        assert item["type"] == "SimpleItem" and item["autoContinue"] is True
        assert len(item["params"]) == 7
        if frame == 2:
            assert set(item) == COMMAND_KEYS
            continue
        assert set(item) == COORD_KEYS and item["AltitudeMode"] == mode
        i = 0 if j == 0 else min(j - 1, len(route) - 1)
        assert abs(item["params"][4] - lat[i]) < 1e-7 and abs(item["params"][5] - lon[i]) < 1e-7
        alt = ground[-1] if cmd == 21 else amsl[i]
        assert item["params"][6] == pytest.approx(alt, abs=2e-3)
        if above_terrain:
            assert item["AMSLAltAboveTerrain"] == pytest.approx(alt, abs=2e-3)
            assert item["Altitude"] == pytest.approx(alt - ground[i], abs=0.05)
        else:
            assert item["Altitude"] == pytest.approx(alt, abs=2e-3)
    speed = items[1]
    assert speed["params"] == pytest.approx([1.0, 200 / 3.6, -1.0, 0.0, 0.0, 0.0, 0.0])
    if end == "rtl":
        assert items[-1]["params"] == [0.0] * 7
    meta = plan["uah_jax"]
    assert meta["end"] == end and meta["version"] == uah_jax.__version__
    assert [t["kind"] for t in meta["moving_threats"]] == ["radar"]  # the gun stands still


class _no_warning:
    def __enter__(self):
        import warnings

        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.simplefilter("error", UserWarning)

    def __exit__(self, *exc):
        return self._w.__exit__(*exc)


def test_plan_fences(tmp_path, site, route):
    export(route, tmp_path / "m.plan", scenario=site)
    fence = json.loads((tmp_path / "m.plan").read_text())["geoFence"]
    assert fence["version"] == 2
    # The stationary gun is fenced as a circle of R_max; the moving radar is not.
    (circle,) = fence["circles"]
    clat, clon = site.geo.to_latlon(45.0, 2.0)
    assert circle["inclusion"] is False and circle["circle"]["radius"] == pytest.approx(4000.0)
    assert circle["circle"]["center"] == pytest.approx([float(clat), float(clon)], abs=1e-9)
    # The zone buffered by its margin, its hole kept by cutting the ring open.
    pieces = []
    for poly in fence["polygons"]:
        assert poly["inclusion"] is False and poly["version"] == 1
        ll = np.asarray(poly["polygon"])
        x, y = site.geo.from_latlon(ll[:, 0], ll[:, 1])
        p = Polygon(np.stack([x, y], axis=-1))
        assert p.is_valid and not p.interiors
        pieces.append(p)
    assert len(pieces) >= 2
    union = unary_union(pieces)
    zone = Polygon(EXT, [HOLE])
    want = zone.buffer(fence_radius_km(1.0), quad_segs=FENCE_QUAD_SEGS)
    assert len(want.interiors) == 1  # the 6 x 6 km hole stays open with a 1 km margin
    assert abs(union.area - want.area) <= 1e-6 * want.area
    assert union.symmetric_difference(want).area <= 1e-6 * want.area
    assert abs(sum(p.area for p in pieces) - union.area) <= 1e-6 * want.area  # no overlap
    # Every point within the margin of the zone is fenced (the chords lie outside it).
    exact = zone.buffer(1.0, quad_segs=512)
    assert exact.difference(union).area <= 1e-9 * exact.area
    assert union.boundary.distance(zone) >= 1.0 - 1e-6


def test_hole_free_pieces_and_the_margin():
    """Three holes, two of them on one vertical line (one cut opens both): the pieces
    have no holes, do not overlap and make up the polygon exactly."""
    ext = [(0, 0), (30, 0), (30, 20), (0, 20), (0, 0)]
    holes = [[(2, 2), (2, 6), (6, 6), (6, 2), (2, 2)],
             [(3, 10), (3, 16), (5, 16), (5, 10), (3, 10)],
             [(15, 5), (20, 12), (25, 5), (15, 5)]]
    poly = Polygon(ext, holes)
    pieces = hole_free(poly)
    assert all(not p.interiors and p.is_valid for p in pieces)
    assert abs(unary_union(pieces).area - poly.area) <= 1e-9 * poly.area
    assert abs(sum(p.area for p in pieces) - poly.area) <= 1e-9 * poly.area
    assert unary_union(pieces).symmetric_difference(poly).area <= 1e-9 * poly.area
    # zone_fence on the same as a zone: every ring closed, hole-free, >= 1 km from it
    zone = NoFlyZone(polygons=((tuple(ext), *map(tuple, holes)),), margin_km=1.0)
    rings = zone_fence(zone, 1.0, max_edge_km=2.0)
    polys = [Polygon(r) for r in rings]
    assert all(np.array_equal(r[0], r[-1]) for r in rings)
    assert all(np.max(np.hypot(*np.diff(r, axis=0).T)) <= 2.0 + 1e-9 for r in rings)
    assert unary_union(polys).boundary.distance(poly) >= 1.0 - 1e-9
    # without the chord correction the plain buffer cuts inside the margin
    assert poly.buffer(1.0, quad_segs=FENCE_QUAD_SEGS).exterior.distance(poly) < 1.0 - 1e-4


# ---------------------------------------------------------------------------------------
# Time-stamped zones: KML and GeoJSON
# ---------------------------------------------------------------------------------------

def _mission(site, route):
    disc0 = np.zeros((2, 4, 3))
    disc0[1] = [[45.0, 33.0, 3.0], [44.0, 32.0, 4.0], [43.0, 31.0, 5.0], [42.0, 30.0, 6.0]]
    disc1 = np.zeros((2, 3, 3))
    disc1[1] = [[44.0, 31.5, 3.5], [43.0, 30.5, 4.5], [42.0, 29.5, 5.5]]
    mid = 0.5 * (route[0] + route[1])
    plans = [SimpleNamespace(waypoints=route, zone_times=np.array([0.0, 0.1, 0.2, 0.3]),
                             zone_disc=disc0),
             SimpleNamespace(waypoints=np.concatenate([mid[None], route[1:]]),
                             zone_times=np.array([0.15, 0.25, 0.35]), zone_disc=disc1)]
    expo = {"time_per_threat_h": np.zeros(3), "margin_km": np.full(3, 5.0)}
    return SimpleNamespace(scenario=site, plans=plans, track_xyz=route,
                           track_t=np.array([0.0, 0.2, 0.5]), exposure=expo)


def _data(pm):
    return {d.get("name"): d.find("k:value", KML).text
            for d in pm.findall("k:ExtendedData/k:Data", KML)}


def _utc(text):
    return datetime.datetime.fromisoformat(text.replace("Z", "+00:00"))


def test_kml_time_spans(tmp_path, site, route):
    export(_mission(site, route), tmp_path / "m.kml", start_time=START)
    root = ET.parse(tmp_path / "m.kml").getroot()
    t0 = _utc(START)
    spans, static = {}, []
    for pm in root.iter(f"{{{KML['k']}}}Placemark"):
        d = _data(pm)
        span = pm.find("k:TimeSpan", KML)
        for c in pm.iter(f"{{{KML['k']}}}coordinates"):
            pts = [p.split(",") for p in c.text.split()]
            assert all(len(p) == 3 for p in pts)  # lon,lat,alt
            lon, lat = np.asarray(pts, float)[:, :2].T
            assert np.all((105.0 < lon) & (lon < 106.2) & (-11.0 < lat) & (lat < -10.0))
        if span is None:
            static.append(d.get("role", "path"))
            continue
        b, e = (_utc(span.find(f"k:{tag}", KML).text) for tag in ("begin", "end"))
        spans.setdefault(int(d["threat"]), []).append(((b - t0).total_seconds() / 3600,
                                                       (e - t0).total_seconds() / 3600))
    # The zone, the stationary gun and the path carry no time.
    assert sorted(static) == ["no-fly zone", "path", "threat"]
    # The radar: plan 0's forecast until plan 1's first slice, then plan 1's; the last
    # slice to the mission's end. Its initial disc is left out (a forecast starts at 0).
    (radar,) = spans.values()
    begins = [b for b, _ in radar]
    assert begins == sorted(begins) and len(set(begins)) == len(begins)
    np.testing.assert_allclose(begins, [0.0, 0.1, 0.15, 0.25, 0.35], atol=1 / 3600)
    np.testing.assert_allclose([e for _, e in radar], [0.1, 0.15, 0.25, 0.35, 0.5],
                               atol=1 / 3600)
    assert list(spans) == [1]
    if HAS_NAMES:
        names = [pm.find("k:name", KML).text for pm in root.iter(f"{{{KML['k']}}}Placemark")]
        assert names.count("Battery A forecast") == 5


def test_kml_moving_threat_of_a_plain_path(tmp_path, site, route):
    """Without a forecast a moving threat's disc at its initial position spans the
    flight: what the plan was checked against."""
    export(route, tmp_path / "m.kml", scenario=site, start_time="2025-06-01T10:00:00+02:00")
    root = ET.parse(tmp_path / "m.kml").getroot()
    (span,) = root.iter(f"{{{KML['k']}}}TimeSpan")
    d = np.diff(route, axis=0) * np.array([1.0, 1.0, 1e-3])
    arrival = np.sqrt((d**2).sum(-1)).sum() / site.uah.speed_kmh
    assert span.find("k:begin", KML).text == "2025-06-01T08:00:00Z"
    end = _utc(span.find("k:end", KML).text) - _utc("2025-06-01T08:00:00Z")
    assert end.total_seconds() == pytest.approx(arrival * 3600, abs=0.5)


def test_geojson_valid_and_timed(tmp_path, site, route):
    export(_mission(site, route), tmp_path / "m.geojson", start_time=START)
    fc = json.loads((tmp_path / "m.geojson").read_text())
    assert fc["uah_jax"]["start_time"] == START and fc["uah_jax"]["checks"]["ok"] is True
    t0 = _utc(START)
    roles = {}
    for f in fc["features"]:
        g = shape(f["geometry"])
        assert g.is_valid, f["properties"]
        p = f["properties"]
        roles.setdefault(p["role"], []).append(p)
        if f["geometry"]["type"] == "Polygon":
            if p["t_h"] is None or p["role"] == "threat" and not p["moving"]:
                assert p["time_start"] is None and p["time_end"] is None
            else:
                b = (_utc(p["time_start"]) - t0).total_seconds() / 3600
                assert b == pytest.approx(p["t_h"], abs=1 / 3600)
                assert _utc(p["time_end"]) > _utc(p["time_start"])
    path = roles["path"][0]
    assert path["time_start"] == START and len(path["time"]) == len(path["t_h"])
    assert all(_utc(t) >= t0 for t in path["time"])
    assert [p["t_h"] for p in roles["forecast zone"]] == pytest.approx(
        [0.0, 0.1, 0.15, 0.25, 0.35])
    assert roles["threat"][0]["moving"] is False and roles["threat"][0]["t_h"] is None
    if HAS_NAMES:
        assert {p["name"] for p in roles["forecast zone"]} == {"Battery A"}


def test_start_time_default_is_now(tmp_path, site, route):
    before = datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0)
    export(route, tmp_path / "m.geojson", scenario=site)
    after = datetime.datetime.now(datetime.timezone.utc)
    got = _utc(json.loads((tmp_path / "m.geojson").read_text())["uah_jax"]["start_time"])
    assert before <= got <= after
    with pytest.raises(ValueError, match="ISO 8601"):
        export(route, tmp_path / "x.kml", scenario=site, start_time="tomorrow")
