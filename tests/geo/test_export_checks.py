"""What an export refuses to write: each check of ``check_route`` against an independent
computation, the refusal (one line, no file), a forced export's record, ``ok`` against
``assess``'s verdict, the destination check and the written files' mode.

The scenario is a hand-made site: a 60 x 40 km generated terrain (not square) placed on
the Earth with ``Geo.local``, a no-fly zone with a hole, a stationary gun and a moving
radar. Its straight S -> T line at 600 m clears everything; each refusal bends or lowers
it in one way.
"""

from __future__ import annotations

import json
import math
import os
import re
import xml.etree.ElementTree as ET
from types import SimpleNamespace

import jax
import numpy as np
import pytest

import uah_jax
from uah_jax._io import atomic_write, current_umask
from uah_jax.geo import (
    ExportRefused,
    Geo,
    RouteCheck,
    check_destination,
    check_route,
    export,
)
from uah_jax.scenario import NoFlyZone, Scenario, TerrainSpec, Threat

pytest.importorskip("pyproj")
shapely = pytest.importorskip("shapely")
from shapely.geometry import LineString, Polygon  # noqa: E402

EXT = ((20.0, 12.0), (32.0, 12.0), (32.0, 24.0), (20.0, 24.0), (20.0, 12.0))
HOLE = ((23.0, 15.0), (23.0, 21.0), (29.0, 21.0), (29.0, 15.0), (23.0, 15.0))
S, T = (2.0, 3.0, 600.0), (58.0, 11.0, 600.0)


@pytest.fixture(scope="module")
def site():
    zone = NoFlyZone(polygons=((EXT, HOLE),), name="range", margin_km=1.0)
    return Scenario(
        name="site", bounds=(0.0, 60.0, 0.0, 40.0, 0.0, 2000.0), start=S, target=T,
        cell_km=0.5,
        terrain=TerrainSpec(style="map1", seed=3,
                            geo=Geo.local(-10.5, 105.6, at_km=(30.0, 20.0),
                                          amsl_offset_m=15.0)),
        threats=(Threat("gun", 45.0, 2.0, speed_kmh=0.0, radius_km=4.0),
                 Threat("radar", 45.0, 33.0, radius_km=4.0)),
        zones=(zone,))


def _route(*pts):
    return np.asarray(pts, np.float64)


def _dense_ground(scenario, wp, per_leg=20001):
    """Independent terrain reading: SciPy's linear interpolation on the DEM grid (bilinear
    on a regular grid) at ``per_leg`` points of every leg. Returns the smallest height
    above the ground, its leg and point."""
    from scipy.interpolate import RegularGridInterpolator

    h = np.asarray(scenario.heights(), np.float64)
    x0, _, y0, _, _, _ = scenario.bounds
    c = scenario.cell_km
    ys = y0 + c * np.arange(h.shape[0])
    xs = x0 + c * np.arange(h.shape[1])
    f = RegularGridInterpolator((ys, xs), h, method="linear")
    best = (np.inf, -1, None)
    s = np.linspace(0.0, 1.0, per_leg)[:, None]
    for k in range(len(wp) - 1):
        p = wp[k] + s * (wp[k + 1] - wp[k])
        above = p[:, 2] - f(np.stack([p[:, 1], p[:, 0]], axis=-1))
        i = int(np.argmin(above))
        if above[i] < best[0]:
            best = (float(above[i]), k, p[i])
    return best


def _latlon_in(message):
    """The (lat, lon) a problem sentence names."""
    part = message.split("(lat ")[1]
    lat, rest = part.split(", lon ")
    return float(lat), float(rest.split(")")[0])


def test_the_straight_line_at_600_m_is_clear(site):
    c = check_route(_route(S, T), site)
    assert isinstance(c, RouteCheck)
    assert c.ok and c.problems == () and c.basis == "static threats"
    assert c.outside_km == 0.0 and c.outside_m == 0.0
    assert c.yaw_violations == 0 and c.pitch_violations == 0
    ground, _, _ = _dense_ground(site, _route(S, T))
    assert c.ground_clearance_m == pytest.approx(ground, abs=0.05)
    assert c.clearance_m == pytest.approx(ground - site.uah.h_safe, abs=0.05)
    # closest approach minus R_max: the gun, the radar (point-to-segment), then the zone.
    a, b = np.asarray(S[:2]), np.asarray(T[:2])
    for k, th in enumerate(site.threats):
        q = np.array([th.x, th.y])
        f = np.clip(np.dot(q - a, b - a) / np.dot(b - a, b - a), 0, 1)
        d = np.linalg.norm(a + f * (b - a) - q)
        assert c.closest_km[k] == pytest.approx(d - th.radius_km, abs=1e-4)
    d_zone = LineString([S[:2], T[:2]]).distance(Polygon(EXT, [HOLE]))
    assert c.closest_km[2] == pytest.approx(d_zone - 1.0, abs=1e-4)


def test_under_the_terrain_along_a_leg(site):
    wp = _route((2.0, 3.0, 400.0), (58.0, 11.0, 400.0))  # both ends clear, the ridge not
    ground, leg, at = _dense_ground(site, wp)
    assert ground < -100.0  # the independent reading agrees the leg cuts the hill
    c = check_route(wp, site)
    assert not c.ok and len(c.problems) == 1
    assert c.ground_clearance_m == pytest.approx(ground, abs=0.05)
    assert c.clearance_leg == leg == 0
    msg = c.problems[0]
    assert msg.startswith(f"leg 0 passes {-ground:.1f} m under the terrain at (lat ")
    lat, lon = site.geo.to_latlon(at[0], at[1])
    got = _latlon_in(msg)
    assert got[0] == pytest.approx(float(lat), abs=2e-5)
    assert got[1] == pytest.approx(float(lon), abs=2e-5)


def test_below_h_safe_with_the_takeoff_allowance(site):
    """A leg that clears the ground but not H_safe is refused; the first leg may start as
    far below H_safe as S is (assess's allowance), so a low start alone is not."""
    h = site.terrain_model()
    a = np.array([10.0, 4.0])
    ga = float(h.height(a[0], a[1]))
    low = _route((a[0], a[1], ga + 10.0), (20.0, 5.0, 600.0), T)  # starts 10 m up
    c = check_route(low, site)
    assert c.ok, c.problems
    flat = _route((a[0], a[1], ga + 10.0), (a[0] + 2.0, a[1], ga + 10.0), (20.0, 5.0, 600.0), T)
    ground, _, _ = _dense_ground(site, flat)
    c = check_route(flat, site)
    assert not c.ok and c.ground_clearance_m == pytest.approx(ground, abs=0.05) and ground > 0
    # lowest where leg 0 (allowance spent) meets leg 1 (none)
    assert re.match(r"leg [01] passes [0-9.]+ m below terrain \+ H_safe \(30 m\) at \(lat ",
                    c.problems[0]), c.problems


def test_outside_the_dem_and_the_altitude_range(site):
    c = check_route(_route(S, (20.0, -2.0, 600.0), T), site)
    assert not c.ok and len(c.problems) == 1, c.problems
    assert c.outside_km == pytest.approx(2.0, abs=1e-12)
    assert "waypoint 1 (lat " in c.problems[0] and "2.000 km outside the map" in c.problems[0]
    lat, lon = site.geo.to_latlon(20.0, -2.0)
    assert _latlon_in(c.problems[0]) == pytest.approx((float(lat), float(lon)), abs=1e-5)
    c = check_route(_route(S, (30.0, 10.0, 2100.0), T), site)
    assert not c.ok and c.outside_m == pytest.approx(100.0)
    assert "outside the map's altitude range [0, 2000] m" in c.problems[0]


def test_through_a_zone_margin(site):
    wp = _route(S, (26.0, 11.5, 600.0), T)  # 0.5 km south of the zone, margin 1 km
    c = check_route(wp, site)
    assert not c.ok and len(c.problems) == 1, c.problems
    d = LineString(wp[:, :2]).distance(Polygon(EXT, [HOLE]))
    assert d == pytest.approx(0.5)
    assert c.closest_km[2] == pytest.approx(d - 1.0, abs=1e-4)
    assert c.problems[0] == ("leg 0 passes 0.50 km from no-fly zone 0 'range', inside its "
                             "1.00 km margin")
    # Straight through the hole is clear of the zone (the hole is open: 6 x 6 km, 1 km
    # margin), in and out across the ring is not.
    through = _route(S, (26.0, 8.0, 600.0), (26.0, 18.0, 600.0), T)
    c = check_route(through, site)
    assert any("enters no-fly zone 0 'range'" in p for p in c.problems)


def test_inside_a_threat_radius(site):
    wp = _route(S, (45.0, 5.0, 600.0), T)
    c = check_route(wp, site)
    assert not c.ok and len(c.problems) == 1, c.problems
    # independent: the closest point of each leg to the gun at (45, 2)
    q = np.array([45.0, 2.0])
    d = []
    for a, b in zip(wp[:-1, :2], wp[1:, :2]):
        f = np.clip(np.dot(q - a, b - a) / np.dot(b - a, b - a), 0, 1)
        d.append(np.linalg.norm(a + f * (b - a) - q))
    assert c.closest_km[0] == pytest.approx(min(d) - 4.0, abs=1e-4)
    assert c.problems[0] == (f"leg {int(np.argmin(d))} comes within R_max (4.0 km) of threat 0 "
                             f"(gun) at its initial position (closest {min(d):.2f} km)")


def test_yaw_and_pitch_limits(site):
    wp = _route(S, (40.0, 8.4, 600.0), (44.0, 20.0, 600.0), T)
    c = check_route(wp, site)
    assert not c.ok and c.yaw_violations == 2 and len(c.problems) == 1, c.problems
    d = np.diff(wp[:, :2], axis=0)
    h = np.hypot(d[:, 0], d[:, 1])
    phi = np.degrees(np.arccos(np.sum(d[0] * d[1]) / (h[0] * h[1])))
    v = site.uah.speed_kmh / 3.6
    limit = min(np.degrees(9.81 * site.uah.n_max / v**2 * 1000.0 * h[0]), 60.0)  # eq. 32
    assert phi > limit
    assert c.problems[0].startswith(f"waypoint 1 turns {phi:.1f} deg, more than the "
                                    f"{limit:.1f} deg allowed")
    wp = _route(S, (10.0, 4.1, 600.0), (11.0, 4.3, 1500.0), T)
    c = check_route(wp, site)
    assert not c.ok and c.pitch_violations == 1 and len(c.problems) == 1, c.problems
    ang = math.degrees(math.atan2(0.9, math.hypot(1.0, 0.2)))
    assert c.problems[0] == (f"leg 1 climbs at {ang:.1f} deg, steeper than the 30 deg pitch "
                             "limit (eqs. 33-35)")


@pytest.mark.parametrize("suffix", [".plan", ".mission", ".waypoints", ".geojson", ".kml"])
def test_a_refused_export_writes_nothing(tmp_path, site, suffix):
    wp = _route(S, (26.0, 11.5, 600.0), T)
    with pytest.raises(ExportRefused) as e:
        export(wp, tmp_path / f"m{suffix}", scenario=site)
    text = str(e.value)
    assert "\n" not in text and text.startswith(f"not writing {str(tmp_path / ('m' + suffix))!r}")
    assert "no-fly zone 0 'range'" in text
    assert text.endswith("(pass force=True / --force to write it anyway)")
    assert isinstance(e.value, ValueError) and not e.value.check.ok
    assert os.listdir(tmp_path) == []  # no file, no sidecar, no temporary file


def test_a_forced_export_records_why(tmp_path, site):
    wp = _route((2.0, 3.0, 400.0), (58.0, 11.0, 400.0))
    reason = "survey flight, terrain waiver 17"
    export(wp, tmp_path / "m.plan", scenario=site, force=reason)
    meta = json.loads((tmp_path / "m.plan").read_text())["uah_jax"]
    assert meta["forced"] == reason and meta["checks"]["ok"] is False
    assert meta["checks"]["problems"][0].startswith("leg 0 passes")
    assert meta["version"] == uah_jax.__version__ and meta["scenario"] == "site"
    export(wp, tmp_path / "m.waypoints", scenario=site, force=True)
    side = json.loads((tmp_path / "m.waypoints.json").read_text())
    assert side["forced"] == "forced without a reason" and side["file"] == "m.waypoints"
    export(wp, tmp_path / "m.geojson", scenario=site, force=reason)
    assert json.loads((tmp_path / "m.geojson").read_text())["uah_jax"]["forced"] == reason
    export(wp, tmp_path / "m.kml", scenario=site, force=reason)
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    doc = ET.parse(tmp_path / "m.kml").getroot().find("k:Document", ns)
    value = doc.find("k:ExtendedData/k:Data[@name='uah_jax']/k:value", ns).text
    assert json.loads(value)["forced"] == reason
    # a clear route: nothing forced, whatever force says
    export(_route(S, T), tmp_path / "ok.plan", scenario=site, force=True)
    meta = json.loads((tmp_path / "ok.plan").read_text())["uah_jax"]
    assert meta["forced"] is None and meta["checks"]["ok"] is True


def _verdicts(scenario, cases, problem):
    """check_route on each decoded path, against one batched assess of them all."""
    from uah_jax.plan import assess_many

    a = jax.device_get(assess_many(problem, np.stack(cases).astype(np.float32)))
    out = []
    for i, E in enumerate(cases):
        wp = np.asarray(uah_jax.decode(problem, E), np.float64)
        c = check_route(wp, scenario)
        assert c.ok == bool(a.success[i]), (scenario.name, i, c.problems)
        assert c.clearance_m == pytest.approx(float(np.min(a.clearance[i])), abs=1e-3)
        out.append(c.ok)
    return out


def test_ok_is_the_verdict_of_assess_on_map1():
    """On a problem's planes check_route's ok is assess(problem, E).success: Map 1's
    straight line and the same lifted over the terrain (lift_path) fail (threats), the
    planner's paths (a small budget) succeed."""
    from uah_jax.plan import lift_path, plan_paths

    map1 = uah_jax.scenarios.map1()
    problem = uah_jax.make_problem(map1, n_waypoints=8)
    E = np.asarray(uah_jax.straight_line(problem), np.float32)
    r = plan_paths(jax.random.split(jax.random.key(0), 2), problem, colony_size=20,
                   max_evals=3000)
    cases = [E, np.asarray(lift_path(problem, E))] + list(np.asarray(r.E))
    got = _verdicts(map1, cases, problem)
    assert got[:2] == [False, False] and any(got[2:])


@pytest.mark.parametrize("frame", ["x", "st"])
def test_ok_is_the_verdict_of_assess_on_the_site(site, frame):
    """The site in the paper's frame and, with T moved north, in the st frame (planes
    perpendicular to S -> T): the straight line at 600 m passes, its waypoints put 10 m
    under the ground fail, wiggled it meets the zone or turns too sharply."""
    scenario = site if frame == "x" else site.replace(target=(10.0, 38.0, 600.0))
    problem = uah_jax.make_problem(scenario, n_waypoints=8)
    assert problem.planes == frame
    n = problem.n_waypoints
    E = np.asarray(uah_jax.straight_line(problem), np.float32)
    low = E.copy()
    wp = np.asarray(uah_jax.decode(problem, E))
    low[n:] = np.asarray(problem.terrain.height(wp[1:-1, 0], wp[1:-1, 1])) - 10.0
    wiggle = E.copy()
    wiggle[:n] += np.float32(6.0) * np.sin(np.arange(n, dtype=np.float32) * 2.0)
    got = _verdicts(scenario, [E, low, wiggle], problem)
    assert got[0] and not got[1]


def _mission(site, wp, exposure):
    plan = SimpleNamespace(waypoints=wp, zone_times=np.array([0.0]),
                           zone_disc=np.zeros((2, 1, 3)))
    return SimpleNamespace(scenario=site, plans=[plan], track_xyz=wp,
                           track_t=np.linspace(0.0, 0.3, len(wp)), exposure=exposure)


def test_a_mission_is_judged_by_its_true_exposure(tmp_path, site):
    """Moving threats: the record's own exposure, not the threats' initial positions (the
    route passes the gun's initial position within R_max, yet the record says the track
    never came within it); zones and geometry as for any route."""
    wp = _route(S, (45.0, 5.0, 600.0), T)
    none = {"time_per_threat_h": np.zeros(3), "margin_km": np.array([0.5, 9.0, 3.0])}
    c = check_route(_mission(site, wp, none))
    assert c.ok and c.basis == "mission exposure" and c.exposure_min == (0.0, 0.0)
    assert c.closest_km[:2] == (0.5, 9.0)
    hit = {"time_per_threat_h": np.array([0.0, 0.05, 0.0]), "margin_km": np.zeros(3)}
    c = check_route(_mission(site, wp, hit))
    assert not c.ok and c.exposure_min == pytest.approx((0.0, 3.0))
    assert c.problems == ("the flown track spent 3.0 min within R_max (4.0 km) of threat 1 "
                          "(radar) (the record's true exposure)",)
    c = check_route(_mission(site, wp, {}))
    assert not c.ok and "no true exposure" in c.problems[0]
    through = _route(S, (26.0, 11.5, 600.0), T)
    c = check_route(_mission(site, through, none))
    assert not c.ok and "no-fly zone 0 'range'" in c.problems[0]
    with pytest.raises(ExportRefused, match="3.0 min within R_max"):
        export(_mission(site, wp, hit), tmp_path / "m.plan")
    assert not (tmp_path / "m.plan").exists()


def test_check_destination(tmp_path):
    assert check_destination(tmp_path / "a.plan") == "plan"
    assert check_destination(tmp_path / "a.mission") == "plan"  # QGroundControl's JSON
    assert check_destination(tmp_path / "a.WAYPOINTS") == "waypoints"
    assert check_destination(tmp_path / "a.txt") == "waypoints"
    assert check_destination(tmp_path / "a.out", "kml") == "kml"
    with pytest.raises(ValueError, match=r"\.mission"):
        check_destination(tmp_path / "a.gpx")
    with pytest.raises(ValueError, match="format"):
        check_destination(tmp_path / "a.plan", "gpx")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        check_destination(tmp_path / "no" / "a.plan")
    (tmp_path / "f").write_text("")
    with pytest.raises(NotADirectoryError, match="not a folder"):
        check_destination(tmp_path / "f" / "a.plan")
    (tmp_path / "d.plan").mkdir()
    with pytest.raises(IsADirectoryError, match="is a folder"):
        check_destination(tmp_path / "d.plan")
    assert sorted(os.listdir(tmp_path)) == ["d.plan", "f"]  # nothing written
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        try:
            with pytest.raises(PermissionError, match="not writable"):
                check_destination(ro / "a.plan")
        finally:
            ro.chmod(0o700)


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_written_files_take_the_umask(tmp_path, mask, mode):
    old = os.umask(mask)
    try:
        assert current_umask() == mask
        atomic_write(tmp_path / "a.txt", "x\n")
        atomic_write(tmp_path / "b.bin", lambda fh: fh.write(b"\0"))
    finally:
        os.umask(old)
    for name in ("a.txt", "b.bin"):
        assert (tmp_path / name).stat().st_mode & 0o777 == mode


def test_a_failed_write_leaves_nothing(tmp_path):
    def fail(fh):
        fh.write(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_write(tmp_path / "a.plan", fail)
    assert os.listdir(tmp_path) == []
    (tmp_path / "a.plan").write_text("old\n")
    with pytest.raises(RuntimeError):
        atomic_write(tmp_path / "a.plan", fail)
    assert os.listdir(tmp_path) == ["a.plan"] and (tmp_path / "a.plan").read_text() == "old\n"
    with pytest.raises(FileNotFoundError, match="does not exist"):
        atomic_write(tmp_path / "no" / "a.plan", "x")
