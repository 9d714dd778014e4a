"""Mission export: QGroundControl .plan, QGC WPL 110 .waypoints, GeoJSON, KML.

Each file is read back by an independent reader (pymavlink's own mission loader, the
json module against QGroundControl's documented plan schema, ElementTree) and all four
must agree with the library's lat/lon of the waypoints to 1e-7 degrees. The fixture's
path cuts the terrain, a zone and a threat on purpose (the files' layout is what is
tested here), so it is exported with ``force``; the checks themselves are
``test_export_checks.py``, the flight items and fences ``test_export_flight.py``.
"""

from __future__ import annotations

import argparse
import json
import xml.etree.ElementTree as ET
from types import SimpleNamespace

import numpy as np
import pytest

import uah_jax
from uah_jax.geo import Geo, export, route
from uah_jax.rings import contains, distance_to_edges
from uah_jax.scenario import NoFlyZone, TerrainSpec, Threat

pytest.importorskip("pyproj")

OFFSET = 120.0  # AMSL of the map datum


@pytest.fixture(scope="module")
def scenario():
    ext = ((60.0, 60.0), (90.0, 60.0), (95.0, 100.0), (70.0, 110.0), (60.0, 60.0))
    hole = ((70.0, 70.0), (70.0, 80.0), (80.0, 80.0), (80.0, 70.0), (70.0, 70.0))  # CW
    zone = NoFlyZone(polygons=((ext, hole), (((150.0, 20.0), (170.0, 20.0), (160.0, 40.0),
                                                (150.0, 20.0)),)), name="range", margin_km=2)
    geo = Geo.local(47.4, 8.55, at_km=(100.0, 100.0), amsl_offset_m=OFFSET)
    return uah_jax.scenarios.map1().replace(
        terrain=TerrainSpec(style="map1", seed=1, geo=geo), zones=(zone,),
        threats=(Threat("radar", 21, 117, radius_km=40), Threat("gun", 157, 135, radius_km=35)))


@pytest.fixture(scope="module")
def waypoints(scenario):
    p = uah_jax.make_problem(scenario, n_waypoints=8)
    E = np.asarray(uah_jax.straight_line(p)).copy()
    E[:8] += 15.0 * np.sin(np.arange(8))  # some wiggle in y
    E[8:] += 100.0
    return np.asarray(uah_jax.decode(p, E), np.float64)


def _expected(scenario, wp):
    lat, lon = scenario.geo.to_latlon(wp[:, 0], wp[:, 1])
    return lat, lon, wp[:, 2] + OFFSET


def test_waypoints_read_by_pymavlink(tmp_path, scenario, waypoints):
    mavwp = pytest.importorskip("pymavlink.mavwp")
    path = export(waypoints, tmp_path / "m.waypoints", scenario=scenario, force=True)
    lines = (tmp_path / "m.waypoints").read_text().splitlines()
    assert lines[0] == "QGC WPL 110"
    assert all(len(line.split("\t")) == 12 for line in lines[1:])
    loader = mavwp.MAVWPLoader()
    # home, takeoff, the speed item, the further waypoints, the end item (land)
    assert loader.load(str(path)) == len(waypoints) + 3
    lat, lon, alt = _expected(scenario, waypoints)
    home = loader.wp(0)
    assert home.current == 1 and home.frame == 0 and home.command == 16
    assert abs(home.x - lat[0]) < 1e-7 and abs(home.y - lon[0]) < 1e-7
    ground = float(scenario.terrain_model().height(waypoints[0, 0], waypoints[0, 1]))
    assert home.z == pytest.approx(ground + OFFSET, abs=2e-3)
    for i in range(len(waypoints)):
        seq = 1 if i == 0 else i + 2  # the speed item follows the takeoff
        w = loader.wp(seq)
        assert w.seq == seq and w.frame == 0 and w.autocontinue == 1
        assert w.command == (22 if i == 0 else 16)
        assert abs(w.x - lat[i]) < 1e-7 and abs(w.y - lon[i]) < 1e-7
        assert w.z == pytest.approx(alt[i], abs=1e-3)


# QGroundControl's documented plan file format: key -> type (or nested schema).
PLAN_SCHEMA = {
    "fileType": str, "version": int, "groundStation": str,
    "mission": {"version": int, "firmwareType": int, "vehicleType": int,
                "cruiseSpeed": float, "hoverSpeed": float, "plannedHomePosition": list,
                "items": list, "globalPlanAltitudeMode": int},
    "geoFence": {"version": int, "circles": list, "polygons": list},
    "rallyPoints": {"version": int, "points": list},
    "uah_jax": dict,  # our metadata: QGroundControl reads only the keys above
}
ITEM_SCHEMA = {"type": str, "autoContinue": bool, "command": int, "doJumpId": int,
               "frame": int, "params": list, "AMSLAltAboveTerrain": (type(None), float),
               "Altitude": float, "AltitudeMode": int}
# An item without a position (the speed item, RTL): QGroundControl writes no altitude keys.
COMMAND_SCHEMA = {k: ITEM_SCHEMA[k] for k in
                  ("type", "autoContinue", "command", "doJumpId", "frame", "params")}


def _check_schema(obj, schema, where="plan"):
    assert set(obj) == set(schema), (where, sorted(set(obj) ^ set(schema)))
    for k, t in schema.items():
        if isinstance(t, dict):
            _check_schema(obj[k], t, f"{where}.{k}")
        else:
            assert isinstance(obj[k], t) and not (t is int and isinstance(obj[k], bool)), \
                (f"{where}.{k}", obj[k])


@pytest.mark.parametrize("above_terrain", [False, True])
def test_plan_matches_qgroundcontrol_schema(tmp_path, scenario, waypoints, above_terrain):
    export(waypoints, tmp_path / "m.plan", scenario=scenario, above_terrain=above_terrain,
           force=True)
    plan = json.loads((tmp_path / "m.plan").read_text())
    _check_schema(plan, PLAN_SCHEMA)
    assert plan["fileType"] == "Plan" and plan["version"] == 1
    assert plan["groundStation"] == f"uah-jax {uah_jax.__version__}"
    m = plan["mission"]
    assert m["version"] == 2 and m["firmwareType"] == 12 and m["vehicleType"] == 4
    assert m["cruiseSpeed"] == pytest.approx(200 / 3.6)
    lat, lon, alt = _expected(scenario, waypoints)
    items = m["items"]
    assert len(items) == len(waypoints) + 2  # + the speed item and the end item (land)
    assert [it["doJumpId"] for it in items] == list(range(1, len(items) + 1))
    _check_schema(items[1], COMMAND_SCHEMA, "items[1]")
    assert items[1]["command"] == 178 and items[1]["frame"] == 2
    assert items[1]["params"] == pytest.approx([1, 200 / 3.6, -1, 0, 0, 0, 0])
    ground = [float(scenario.terrain_model().height(x, y)) for x, y, _ in waypoints]
    for i in range(len(waypoints)):
        j = 0 if i == 0 else i + 1
        item = items[j]
        _check_schema(item, ITEM_SCHEMA, f"items[{j}]")
        assert item["type"] == "SimpleItem" and item["autoContinue"] is True
        assert item["command"] == (22 if i == 0 else 16) and item["doJumpId"] == j + 1
        assert item["frame"] == 0 and len(item["params"]) == 7
        assert abs(item["params"][4] - lat[i]) < 1e-7 and abs(item["params"][5] - lon[i]) < 1e-7
        assert item["params"][6] == pytest.approx(alt[i], abs=1e-3)
        if above_terrain:
            assert item["AltitudeMode"] == 3
            assert item["AMSLAltAboveTerrain"] == pytest.approx(alt[i], abs=1e-3)
            assert item["Altitude"] == pytest.approx(waypoints[i, 2] - ground[i], abs=0.05)
        else:
            assert item["AltitudeMode"] == 2 and item["AMSLAltAboveTerrain"] is None
            assert item["Altitude"] == pytest.approx(alt[i], abs=1e-3)
    land = items[-1]
    _check_schema(land, ITEM_SCHEMA, "items[-1]")
    assert land["command"] == 21 and land["frame"] == 0
    assert abs(land["params"][4] - lat[-1]) < 1e-7 and abs(land["params"][5] - lon[-1]) < 1e-7
    assert land["params"][6] == pytest.approx(ground[-1] + OFFSET, abs=2e-3)  # on the ground
    home = m["plannedHomePosition"]
    assert len(home) == 3 and abs(home[0] - lat[0]) < 1e-7 and abs(home[1] - lon[0]) < 1e-7
    fence = plan["geoFence"]
    # Both threats move (speed None: their type's mean speed): a fence cannot follow them.
    assert fence["circles"] == []
    # The zone's holed polygon is cut open into hole-free pieces, its triangle is one more.
    assert len(fence["polygons"]) >= 3
    for poly in fence["polygons"]:
        assert poly["inclusion"] is False and poly["version"] == 1
        assert len(poly["polygon"]) >= 3 and all(len(v) == 2 for v in poly["polygon"])
    # Every fence vertex is on the buffered outline, at least the 2 km margin from the
    # zone, or on a cut through the zone's solid part (inside it).
    vertices = np.asarray([v for poly in fence["polygons"] for v in poly["polygon"]])
    x, y = scenario.geo.from_latlon(vertices[:, 0], vertices[:, 1])
    zone = scenario.zones[0]
    d = np.min([distance_to_edges(p, x, y) for p in zone.polygons], axis=0)
    inside = np.any([contains(p, x, y) for p in zone.polygons], axis=0)
    assert np.all(inside | (d >= 2.0 - 1e-6)) and np.any(d >= 2.0 - 1e-6)
    assert plan["rallyPoints"] == {"version": 2, "points": []}
    assert plan["uah_jax"]["forced"] == "forced without a reason"
    assert plan["uah_jax"]["checks"]["ok"] is False


def _ring_area(ring):
    r = np.asarray(ring)[:, :2]
    return 0.5 * np.sum(r[:-1, 0] * r[1:, 1] - r[1:, 0] * r[:-1, 1])


@pytest.mark.parametrize("geoid", [None, 48.5])
def test_geojson_order_closed_rings_and_orientation(tmp_path, scenario, waypoints, geoid):
    export(waypoints, tmp_path / "m.geojson", scenario=scenario, force=True,
           geoid_undulation_m=geoid)
    fc = json.loads((tmp_path / "m.geojson").read_text())
    assert fc["type"] == "FeatureCollection"
    path = [f for f in fc["features"] if f["properties"].get("role") == "path"]
    assert len(path) == 1 and path[0]["geometry"]["type"] == "LineString"
    coords = np.asarray(path[0]["geometry"]["coordinates"])
    lat, lon, alt = _expected(scenario, waypoints)
    # [lon, lat] (RFC 7946); a third coordinate only as ellipsoidal height, AMSL + N
    assert coords.shape == (len(waypoints), 2 if geoid is None else 3)
    np.testing.assert_allclose(coords[:, 0], lon, atol=1e-7)
    np.testing.assert_allclose(coords[:, 1], lat, atol=1e-7)
    if geoid is not None:
        np.testing.assert_allclose(coords[:, 2], alt + geoid, atol=1e-6)
    props = path[0]["properties"]
    np.testing.assert_allclose(props["amsl_m"], alt, atol=1e-6)  # AMSL always in properties
    assert len(props["agl_m"]) == len(waypoints) and props["t_h"][0] == 0.0
    polys = [f for f in fc["features"] if f["geometry"]["type"] == "Polygon"]
    zones = [f for f in polys if f["properties"]["role"] == "no-fly zone"]
    discs = [f for f in polys if f["properties"]["role"] == "threat"]
    assert len(zones) == 2 and len(discs) == 2
    assert zones[0]["properties"]["t_h"] is None and discs[0]["properties"]["t_h"] == 0.0
    assert zones[0]["properties"]["margin_m"] == pytest.approx(2000.0)
    for f in polys:
        rings = f["geometry"]["coordinates"]
        for k, ring in enumerate(rings):
            assert ring[0] == ring[-1] and len(ring) >= 4
            assert all(-180 <= p[0] <= 180 and -90 <= p[1] <= 90 for p in ring)
            area = _ring_area(ring)
            assert (area > 0) if k == 0 else (area < 0)  # exterior CCW, holes CW
    assert len(zones[0]["geometry"]["coordinates"]) == 2  # the hole is kept


def test_kml_parses_and_agrees(tmp_path, scenario, waypoints):
    export(waypoints, tmp_path / "m.kml", scenario=scenario, force=True)
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    root = ET.parse(tmp_path / "m.kml").getroot()
    line = root.find(".//k:LineString", ns)
    assert line.find("k:altitudeMode", ns).text == "absolute"
    pts = np.asarray([[float(v) for v in p.split(",")]
                      for p in line.find("k:coordinates", ns).text.split()])
    lat, lon, alt = _expected(scenario, waypoints)
    np.testing.assert_allclose(pts[:, 0], lon, atol=1e-7)
    np.testing.assert_allclose(pts[:, 1], lat, atol=1e-7)
    np.testing.assert_allclose(pts[:, 2], alt, atol=1e-3)
    polys = root.findall(".//k:Polygon", ns)
    assert len(polys) == 4  # two zone polygons and two threat discs
    assert len(polys[0].findall("k:innerBoundaryIs", ns)) == 1


def test_all_four_formats_agree(tmp_path, scenario, waypoints):
    mavwp = pytest.importorskip("pymavlink.mavwp")
    for suffix in (".plan", ".waypoints", ".geojson", ".kml"):
        export(waypoints, tmp_path / f"m{suffix}", scenario=scenario, force=True)
    loader = mavwp.MAVWPLoader()
    loader.load(str(tmp_path / "m.waypoints"))
    nav = (22, 16)  # the takeoff and the waypoints: the route's points
    a = np.asarray([[loader.wp(i).x, loader.wp(i).y] for i in range(1, loader.count())
                    if loader.wp(i).command in nav])
    items = json.loads((tmp_path / "m.plan").read_text())["mission"]["items"]
    b = np.asarray([it["params"][4:6] for it in items if it["command"] in nav])
    fc = json.loads((tmp_path / "m.geojson").read_text())
    c = np.asarray(fc["features"][0]["geometry"]["coordinates"])[:, 1::-1]
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    text = ET.parse(tmp_path / "m.kml").getroot().find(".//k:LineString/k:coordinates", ns).text
    d = np.asarray([[float(v) for v in p.split(",")[:2]] for p in text.split()])[:, ::-1]
    for other in (b, c, d):
        assert other.shape == a.shape and np.max(np.abs(other - a)) < 1e-7


def test_inputs_route_pair_result_and_mission_record(tmp_path, scenario, waypoints):
    r0 = route(waypoints, scenario)
    for obj in [(waypoints, scenario), r0, SimpleNamespace(waypoints=waypoints,
                                                           scenario=scenario)]:
        r = route(obj)
        np.testing.assert_array_equal(r.waypoints, waypoints)
        assert r.scenario == scenario
    plans = [SimpleNamespace(waypoints=waypoints[::-1], zone_times=np.array([0.0, 0.5]),
                             zone_disc=np.array([[[50, 50, 3.0], [52, 50, 4.0]],
                                                 [[0, 0, 0.0], [0, 0, 0.0]]]))]
    mission = SimpleNamespace(scenario=scenario.to_dict(), plans=plans, track_xyz=waypoints,
                              track_t=np.linspace(0, 1, len(waypoints)))
    r = route(mission, which="track")
    np.testing.assert_array_equal(r.waypoints, waypoints)
    np.testing.assert_array_equal(r.times_h, mission.track_t)
    np.testing.assert_array_equal(route(mission).waypoints, waypoints[::-1])  # one plan
    assert r.discs.shape == (2, 5)  # the point threat's zero-radius discs are left out
    np.testing.assert_array_equal(route(mission, which="first").waypoints, waypoints[::-1])
    export(mission, tmp_path / "m.geojson", force="the route cuts the terrain")
    fc = json.loads((tmp_path / "m.geojson").read_text())
    times = sorted(f["properties"]["t_h"] for f in fc["features"]
                   if f["properties"].get("role") == "forecast zone")
    assert times == [0.0, 0.5]
    with pytest.raises(ValueError, match="which"):
        route(mission, which="middle")
    # Two plans: the first is cut where the second took over (a warning point on its
    # segment 3), then the second follows from there.
    start1 = 0.5 * (waypoints[3] + waypoints[4])
    second = np.concatenate([start1[None], waypoints[5:] + [0.0, 5.0, 0.0]])
    two = SimpleNamespace(scenario=scenario, track_xyz=np.zeros((0, 3)), plans=[
        SimpleNamespace(waypoints=waypoints), SimpleNamespace(waypoints=second)])
    np.testing.assert_array_equal(route(two).waypoints,
                                  np.concatenate([waypoints[:4], second]))


def test_errors(tmp_path, scenario, waypoints):
    with pytest.raises(ValueError, match="format"):
        export(waypoints, tmp_path / "m.gpx", scenario=scenario)
    with pytest.raises(ValueError, match="format"):
        export(waypoints, tmp_path / "m.plan", "gpx", scenario=scenario)
    with pytest.raises(ValueError, match="scenario"):
        export(waypoints, tmp_path / "m.plan")
    with pytest.raises(ValueError, match=r"\[m >= 2, 3\]"):
        export(waypoints[:, :2], tmp_path / "m.plan", scenario=scenario)
    with pytest.raises(ValueError, match="geographic reference"):
        export(waypoints, tmp_path / "m.plan", scenario=uah_jax.scenarios.map1())
    with pytest.raises(ValueError, match="firmware"):
        export(waypoints, tmp_path / "m.plan", scenario=scenario, firmware="inav")
    with pytest.raises(ValueError, match="end"):
        export(waypoints, tmp_path / "m.plan", scenario=scenario, end="crash")
    with pytest.raises(TypeError, match="force"):
        export(waypoints, tmp_path / "m.plan", scenario=scenario, force=1)
    with pytest.raises(ValueError, match="time zone"):
        export(waypoints, tmp_path / "m.plan", scenario=scenario, start_time="2025-06-01T08:00")
    assert not (tmp_path / "m.plan").exists()
    export(waypoints, tmp_path / "m.plan", scenario=scenario, firmware="ardupilot", force=True)
    plan = json.loads((tmp_path / "m.plan").read_text())
    assert plan["mission"]["firmwareType"] == 3


def _cli(argv):
    from uah_jax.cli import export as cmd

    parser = argparse.ArgumentParser(prog="uah-jax")
    cmd.add_parser(parser.add_subparsers(dest="command")).set_defaults(_run=cmd.run)
    args = parser.parse_args(argv)
    return args._run(args)


def test_cli_export(tmp_path, scenario, waypoints, capsys):
    from uah_jax.cli._common import CliError

    scenario.to_json(tmp_path / "s.json")
    # The straight line crosses the zone: refused (one line, no file), then forced.
    with pytest.raises(CliError, match="--force"):
        _cli(["export", str(tmp_path / "s.json"), "--out", str(tmp_path / "a.plan"),
              "--n", "5"])
    assert not (tmp_path / "a.plan").exists()
    assert _cli(["export", str(tmp_path / "s.json"), "--out", str(tmp_path / "a.plan"),
                 "--n", "5", "--force"]) == 0
    items = json.loads((tmp_path / "a.plan").read_text())["mission"]["items"]
    assert len(items) == 9  # S, 5 waypoints, T: the straight line; the speed and end items
    assert "wrote" in capsys.readouterr().out
    np.save(tmp_path / "w.npy", waypoints)
    (tmp_path / "w.json").write_text(json.dumps({"waypoints": waypoints.tolist()}))
    for w in ("w.npy", "w.json"):
        assert _cli(["export", str(tmp_path / "s.json"), "--out", str(tmp_path / "b.kml"),
                     "--waypoints", str(tmp_path / w), "--force"]) == 0
    assert _cli(["export", str(tmp_path / "s.json"), "--out", str(tmp_path / "c.out"),
                 "--format", "waypoints", "--force"]) == 0
    assert (tmp_path / "c.out").read_text().startswith("QGC WPL 110")
    uah_jax.scenarios.map1().to_json(tmp_path / "plain.json")
    bad = [
        (["--out", str(tmp_path / "x.plan")], "geographic reference", "plain.json"),
        (["--out", str(tmp_path / "x.gpx")], "export format", "s.json"),
        (["--out", str(tmp_path / "no" / "x.plan")], "does not exist", "s.json"),
        (["--out", str(tmp_path / "x.plan"), "--waypoints", str(tmp_path / "nope.npy")],
         "cannot read", "s.json"),
    ]
    for extra, match, scn in bad:
        with pytest.raises(CliError, match=match):
            _cli(["export", str(tmp_path / scn)] + extra)


def _mission_record(scenario, waypoints):
    """A real :class:`uah_jax.Mission` (not a stand-in), filled field by field."""
    import dataclasses

    from uah_jax.mission.record import _PLAN_ARRAYS, PlanRecord

    given = {"index": 0, "waypoints": waypoints, "zone_times": np.array([0.0, 0.25]),
             "zone_disc": np.array([[[60.0, 60.0, 5.0], [62.0, 61.0, 6.0]]]),
             "terms": {k: 0.0 for k in ("f1", "f2", "f3", "g1", "g2", "g3")},
             "warning_point": None, "field_kind": "forecast"}
    kw = {}
    for f in dataclasses.fields(PlanRecord):
        if f.name in given:
            kw[f.name] = given[f.name]
        elif f.name in _PLAN_ARRAYS:
            kw[f.name] = np.zeros(1)
        elif f.type in ("bool",) or f.name in ("feasible", "clear", "success",
                                                "kept_previous"):
            kw[f.name] = True
        elif f.type == "int":
            kw[f.name] = 0
        else:
            kw[f.name] = 0.0
    plan = PlanRecord(**kw)
    slots = len(scenario.threats) + len(scenario.zones)
    exposure = dict(time_h=0.0, distance_km=0.0, time_per_threat_h=np.zeros(slots),
                    closest_km=np.full(slots, 50.0), margin_km=np.full(slots, 10.0))
    return uah_jax.Mission(scenario=scenario.to_dict(), strategy="static", options={},
                           status="complete", plans=[plan], track_xyz=waypoints[::2],
                           track_t=np.linspace(0.0, 1.0, len(waypoints[::2])),
                           exposure=exposure)


def test_cli_export_mission_record(tmp_path, scenario, waypoints):
    from uah_jax.cli._common import CliError

    mission = _mission_record(scenario, waypoints)
    mission.save(tmp_path / "rec")
    assert _cli(["export", "--mission", str(tmp_path / "rec"), "--which", "track", "--out",
                 str(tmp_path / "m.geojson"), "--force"]) == 0
    fc = json.loads((tmp_path / "m.geojson").read_text())
    coords = np.asarray(fc["features"][0]["geometry"]["coordinates"])
    assert coords.shape == (len(waypoints[::2]), 2)  # the flown track, [lon, lat]
    assert sorted(f["properties"]["t_h"] for f in fc["features"]
                  if f["properties"].get("role") == "forecast zone") == [0.0, 0.25]
    assert _cli(["export", "--mission", str(tmp_path / "rec"), "--which", "0", "--out",
                 str(tmp_path / "m.plan"), "--force"]) == 0
    items = json.loads((tmp_path / "m.plan").read_text())["mission"]["items"]
    assert len(items) == len(waypoints) + 2  # plan 0's waypoints, the speed and end items
    assert _cli(["export", "--mission", str(tmp_path / "rec"), "--out",
                 str(tmp_path / "m.waypoints"), "--force"]) == 0  # default: the route flown
    # header, home, takeoff, speed, the further waypoints, land
    assert len((tmp_path / "m.waypoints").read_text().splitlines()) == len(waypoints) + 4
    with pytest.raises(CliError, match="which"):
        _cli(["export", "--mission", str(tmp_path / "rec"), "--which", "5", "--out",
              str(tmp_path / "x.plan")])
    with pytest.raises(CliError, match="cannot read mission record"):
        _cli(["export", "--mission", str(tmp_path / "none"), "--out", str(tmp_path / "x.plan")])
    with pytest.raises(CliError, match="SCENARIO"):
        _cli(["export", "--out", str(tmp_path / "x.plan")])
