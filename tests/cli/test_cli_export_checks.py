"""Refusals through the command line: exports that fail their checks, bad destinations,
bad mission-file options and bad scenario JSON, for every command that takes them.

Every refusal is one line on stderr starting ``uah-jax: error:``, exit status 2, no
traceback (the commands run in-process: an uncaught exception fails the test) and no
file, finished or partial, at the destination. The scenarios are tiny (40 x 40 km, 2 km
cells, generated terrain with ``Geo.local``); one small static flight checks that a
refusal after ``plan`` loses nothing. The mission files written are read back by
independent readers: pymavlink for ``.waypoints``, ``json`` for ``.plan``/``.mission``
and GeoJSON, ElementTree for KML.
"""

from __future__ import annotations

import json
import time
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import uah_jax
from uah_jax import cli
from uah_jax.cli import plan as plan_cmd
from uah_jax.scenario import NoFlyZone, Scenario, TerrainSpec, Threat

pytest.importorskip("pyproj")

ZONE = ((18.0, 14.0), (22.0, 14.0), (22.0, 26.0), (18.0, 26.0), (18.0, 14.0))


def _scenario(zoned: bool) -> Scenario:
    geo = uah_jax.Geo.local(47.0, 8.0, at_km=(20.0, 20.0), amsl_offset_m=100.0)
    return Scenario(
        name="zoned" if zoned else "clear", bounds=(0.0, 40.0, 0.0, 40.0, 0.0, 1000.0),
        start=(2.0, 20.0, 500.0), target=(38.0, 20.0, 500.0), cell_km=2.0,
        terrain=TerrainSpec(style="map1", seed=1, geo=geo),
        threats=(Threat("gun", 35.0, 36.0, heading_deg=180, radius_km=2.0),),
        zones=(NoFlyZone(polygons=((ZONE,),), name="range"),) if zoned else ())


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("export_checks")
    out = {"dir": d}
    for zoned in (True, False):
        s = _scenario(zoned)
        s.to_json(d / f"{s.name}.json")
        out[s.name] = str(d / f"{s.name}.json")
    heights = np.asarray(_scenario(False).heights(), np.float64)
    assert heights.max() < 470.0  # the straight line at 500 m is above every hill
    for name, wp in (("under", [[2, 20, 500], [20, 21, 5.0], [38, 20, 500]]),
                     ("outside", [[2, 20, 500], [20, 45.0, 500], [38, 20, 500]])):
        (d / f"{name}.json").write_text(json.dumps({"waypoints": wp}))
        out[name] = str(d / f"{name}.json")
    return out


def _fail(capsys, argv):
    """Runs ``argv``: exit status 2, the last stderr line ``uah-jax: error: ...`` and no
    other line but progress (``\\r``-joined) lines; returns that line."""
    rc = cli.main(["--no-cache", *argv])
    err = capsys.readouterr().err
    lines = [line for line in err.replace("\r", "\n").splitlines() if line.strip()]
    assert rc == 2, err
    assert lines and lines[-1].startswith("uah-jax: error: "), err
    assert [line for line in lines[:-1] if not line.startswith(("flying:", "warning:"))] == []
    return lines[-1]


def _no_files(folder, *names):
    for name in names:
        assert not (folder / name).exists(), name
    assert not [p for p in folder.rglob(".*") if p.is_file()]  # no temporary file left


# ---------------------------------------------------------------------------------------
# export: a route that fails its checks
# ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("case, needle", [("zone", "zone"), ("under", "terrain"),
                                          ("outside", "DEM")])
@pytest.mark.parametrize("suffix", [".waypoints", ".plan"])
def test_export_refuses_a_failing_route(files, tmp_path, capsys, case, needle, suffix):
    argv = ["export", files["zoned" if case == "zone" else "clear"], "--out",
            str(tmp_path / f"m{suffix}")]
    if case != "zone":  # the straight line (no --waypoints) crosses the zone
        argv += ["--waypoints", files[case]]
    line = _fail(capsys, argv)
    assert needle in line and "--force" in line, line
    _no_files(tmp_path, f"m{suffix}", f"m{suffix}.json")  # nor its metadata sidecar


def test_export_force_writes_and_records_the_reason(files, tmp_path, capsys):
    out = tmp_path / "m.plan"
    assert cli.main(["--no-cache", "export", files["zoned"], "--out", str(out), "--force",
                     "range closed today, cleared by ATC"]) == 0
    text = out.read_text()
    plan = json.loads(text)
    assert plan["fileType"] == "Plan"
    assert "range closed today, cleared by ATC" in text  # the reason, in its metadata
    assert "wrote" in capsys.readouterr().out
    # --force without a reason (last on the line) also writes it
    assert cli.main(["--no-cache", "export", files["zoned"], "--out",
                     str(tmp_path / "n.kml"), "--force"]) == 0
    ET.parse(tmp_path / "n.kml")


def test_export_passes_a_route_that_is_clear(files, tmp_path):
    """The straight line of the scenario without the zone: above the ground, inside the
    DEM, clear of the threat; written without --force."""
    p = uah_jax.make_problem(_scenario(False), n_waypoints=6)
    a = uah_jax.assess(p, uah_jax.straight_line(p))
    assert bool(a.success)  # the library's own verdict, so the export must accept it
    assert cli.main(["--no-cache", "export", files["clear"], "--out",
                     str(tmp_path / "m.geojson"), "--n", "6"]) == 0
    fc = json.loads((tmp_path / "m.geojson").read_text())
    assert fc["type"] == "FeatureCollection"


# ---------------------------------------------------------------------------------------
# export: destinations and options
# ---------------------------------------------------------------------------------------

def test_mission_suffix_is_a_qgroundcontrol_json_plan(files, tmp_path):
    out = tmp_path / "m.mission"
    assert cli.main(["--no-cache", "export", files["clear"], "--out", str(out),
                     "--n", "6"]) == 0
    plan = json.loads(out.read_text())  # QGroundControl opens .mission as JSON
    assert plan["fileType"] == "Plan" and plan["mission"]["items"]


@pytest.mark.parametrize("case", ["missing folder", "unknown suffix", "a folder",
                                  "folder before scenario"])
def test_export_destination_checked_first(files, tmp_path, capsys, case):
    scenario = files["clear"]
    if case == "missing folder":
        out, needles = tmp_path / "no" / "m.plan", ["does not exist"]
    elif case == "unknown suffix":
        out, needles = tmp_path / "m.gpx", [".plan", ".waypoints", ".geojson", ".kml"]
    elif case == "a folder":
        (tmp_path / "dir.plan").mkdir()
        out, needles = tmp_path / "dir.plan", ["folder"]
    else:  # the destination is refused before the (missing) scenario is read
        scenario = str(tmp_path / "nope.json")
        out, needles = tmp_path / "no" / "m.plan", ["does not exist", "no"]
    line = _fail(capsys, ["export", scenario, "--out", str(out), "--n", "4"])
    for needle in needles:
        assert needle in line, line
    assert "nope.json" not in line
    _no_files(tmp_path, "m.plan", "m.gpx")


@pytest.mark.parametrize("flags, needle", [
    (["--start-time", "yesterday"], "--start-time"),
    (["--start-time", "2025-06-01T08:00:00"], "time zone"),
    (["--geoid-m", "nan"], "--geoid-m"),
    (["--geoid-m", "500"], "--geoid-m"),
])
def test_export_bad_option_values(files, tmp_path, capsys, flags, needle):
    line = _fail(capsys, ["export", files["clear"], "--out", str(tmp_path / "m.kml"), *flags])
    assert needle in line, line
    _no_files(tmp_path, "m.kml")


@pytest.mark.parametrize("end, commands", [("land", {21}), ("rtl", {20}),
                                           ("loiter", {17, 18, 19})])
def test_export_end_and_speed_items_read_by_pymavlink(files, tmp_path, capsys, end,
                                                      commands):
    """The last item is the chosen end (MAV_CMD_NAV_LAND 21, RETURN_TO_LAUNCH 20, a
    LOITER 17/18/19) and a DO_CHANGE_SPEED (178) sets the plan's speed, m/s."""
    mavwp = pytest.importorskip("pymavlink.mavwp")
    out = tmp_path / "m.waypoints"
    assert cli.main(["--no-cache", "export", files["clear"], "--out", str(out), "--n", "4",
                     "--end", end]) == 0
    loader = mavwp.MAVWPLoader()
    n = loader.load(str(out))
    items = [loader.wp(i) for i in range(n)]
    assert items[-1].command in commands, [w.command for w in items]
    speed = [w for w in items if w.command == 178]
    assert speed and speed[0].param2 == pytest.approx(200.0 / 3.6, rel=1e-6)
    # QGC WPL 110 has no room for metadata: it goes beside the file, and the line says so
    assert f"wrote {out} and {out}.json" in capsys.readouterr().out
    assert json.loads((tmp_path / "m.waypoints.json").read_text())


def test_export_start_time_and_geoid(files, tmp_path):
    base = ["--no-cache", "export", files["clear"], "--n", "4"]
    assert cli.main(base + ["--out", str(tmp_path / "a.kml"), "--start-time",
                            "2025-06-01T08:00:00Z"]) == 0
    text = (tmp_path / "a.kml").read_text()
    ET.fromstring(text.encode())
    assert "2025-06-01T08:00:00" in text
    assert cli.main(base + ["--out", str(tmp_path / "b.kml"), "--start-time",
                            "2025-06-01T10:00:00+02:00"]) == 0  # the same instant
    assert "2025-06-01T08:00:00" in (tmp_path / "b.kml").read_text() or \
        "2025-06-01T10:00:00+02:00" in (tmp_path / "b.kml").read_text()
    # GeoJSON positions: 2-D without --geoid-m (RFC 7946 reads a third value as an
    # ellipsoidal height, which AMSL is not); AMSL + N with it
    assert cli.main(base + ["--out", str(tmp_path / "amsl.geojson")]) == 0
    assert cli.main(base + ["--out", str(tmp_path / "ell.geojson"), "--geoid-m",
                            "-31.5"]) == 0

    def path_feature(name):
        fc = json.loads((tmp_path / name).read_text())
        (f,) = [f for f in fc["features"] if f["geometry"]["type"] == "LineString"]
        return np.asarray(f["geometry"]["coordinates"]), np.asarray(f["properties"]["amsl_m"])

    flat, amsl = path_feature("amsl.geojson")
    assert flat.shape == (6, 2)  # S, 4 waypoints, T
    np.testing.assert_allclose(amsl, 500.0 + 100.0, atol=1e-6)  # z + the datum's AMSL
    ell, amsl2 = path_feature("ell.geojson")
    np.testing.assert_allclose(ell[:, :2], flat, atol=0)
    np.testing.assert_allclose(ell[:, 2], amsl2 - 31.5, atol=1e-6)
    np.testing.assert_allclose(amsl2, amsl, atol=0)


# ---------------------------------------------------------------------------------------
# plan --export: checked before the flight; refused after it, nothing lost
# ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("case, needle", [("missing folder", "does not exist"),
                                          ("unknown suffix", ".plan"),
                                          ("bad start time", "--start-time")])
def test_plan_export_destination_checked_before_any_work(files, tmp_path, capsys,
                                                        monkeypatch, case, needle):
    def no_flight(*a, **k):
        raise AssertionError("flew before checking --export")

    monkeypatch.setattr(plan_cmd, "fly", no_flight)
    monkeypatch.setattr(plan_cmd, "load_scenario", no_flight)
    export = {"missing folder": "/no/such/dir/m.plan", "unknown suffix": str(tmp_path / "m.gpx"),
              "bad start time": str(tmp_path / "m.kml")}[case]
    extra = ["--start-time", "noon"] if case == "bad start time" else []
    t0 = time.perf_counter()
    line = _fail(capsys, ["plan", files["clear"], "--out", str(tmp_path / "out"),
                          "--export", export, *extra])
    assert time.perf_counter() - t0 < 5.0
    assert needle in line, line
    assert not (tmp_path / "out").exists()  # no mission record folder
    _no_files(tmp_path, "m.gpx", "m.kml")


FAST = ["--strategy", "static", "--algo", "cts-abc-anchored", "--particles", "16",
        "--n-waypoints", "4", "--colony", "8", "--max-iter", "8", "--worlds", "0"]


def test_plan_export_refused_after_the_flight_keeps_the_record(files, tmp_path, capsys,
                                                              monkeypatch):
    """The flight avoids no zone (its scenario has none); the export checks the route
    against the zoned scenario, whose zone lies across it, and refuses: the record, the
    tables and the pictures are still written, then exit 2 with the refusal's line."""
    from uah_jax.geo import export as real_export

    zoned = _scenario(True)
    monkeypatch.setattr(plan_cmd, "export",
                        lambda m, path, scenario, **kw: real_export(m, path, scenario=zoned,
                                                                    **kw))
    out, dest = tmp_path / "out", tmp_path / "m.plan"
    line = _fail(capsys, ["plan", files["clear"], "--out", str(out), "--export", str(dest),
                          *FAST])
    assert "zone" in line and "--force" in line and str(out) in line, line
    assert not dest.exists()
    m = uah_jax.Mission.load(out)
    assert m.status == "complete" and m.plans
    names = sorted(p.name for p in out.iterdir())
    for suffix in ("mission3d", "replanning", "convergence"):
        assert f"clear_{suffix}.png" in names
    assert not [n for n in names if n.startswith(".")]
    _no_files(tmp_path, "m.plan")


# ---------------------------------------------------------------------------------------
# Bad scenario JSON, for every command that reads one
# ---------------------------------------------------------------------------------------

def _bad_scenario(folder, case):
    d = uah_jax.scenarios.map2().to_dict()
    path = folder / f"{case.replace(' ', '_')}.json"
    if case == "invalid json":
        path.write_text('{"name": "x", "bounds": [0, 1,')
        return str(path), ["not valid JSON"]
    if case == "bounds a string":
        d["bounds"] = "0,200,0,200,0,2000"
        needles = ["bounds"]
    elif case == "bounds missing":
        del d["bounds"]
        needles = ["bounds"]
    else:  # threats[1] with a negative radius
        d["threats"][1]["radius_km"] = -0.1
        needles = ["threats[1]", "radius_km"]
    path.write_text(json.dumps(d))
    return str(path), needles


COMMANDS = {
    "show": lambda s, o: ["show", s, "--out", o, "--n", "4"],
    "forecast": lambda s, o: ["forecast", s, "--out", o, "--particles", "8"],
    "plan": lambda s, o: ["plan", s, "--out", o, *FAST],
    "export": lambda s, o: ["export", s, "--out", f"{o}.plan"],
    "bench": lambda s, o: ["bench", "--problems", s, "--algos", "abc", "--seeds", "1",
                           "--evals", "150", "--devices", "1", "--no-pictures", "--out", o],
}


@pytest.mark.parametrize("case", ["invalid json", "bounds a string", "bounds missing",
                                  "threats[1] radius"])
@pytest.mark.parametrize("command", list(COMMANDS))
def test_bad_scenario_json_is_one_line_for_every_command(tmp_path, capsys, command, case):
    path, needles = _bad_scenario(tmp_path, case)
    line = _fail(capsys, COMMANDS[command](path, str(tmp_path / "o")))
    for needle in needles:
        assert needle in line, line
    assert "Scenario.__init__" not in line and "could not convert" not in line, line
    assert path.rsplit("/", 1)[1] in line, line  # the file, and the field in it
    assert not list(tmp_path.rglob("*.png")) and not (tmp_path / "o.plan").exists()
    assert not (tmp_path / "o").exists()  # refused before the output folder is made
