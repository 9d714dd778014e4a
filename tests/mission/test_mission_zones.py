"""The replanning driver with static no-fly zones (docs/model.md §7, §10.5): every field
holds the zones, the record's per-threat arrays run over K threats + Z zones, the true
exposure counts the zones, save/load, pictures, export and the CLI."""

import json
import subprocess
import sys

import jax
import numpy as np
import pytest
from helpers import FAST_GUN, SMALL_FORECAST, jittered_line_planner

import uah_jax
from uah_jax.mission import (
    STRATEGIES,
    Mission,
    evaluate_plans,
    exposure,
    fly,
    optim_planner,
    world_keys,
)
from uah_jax.mission import driver as _driver
from uah_jax.scenario import NoFlyZone, Scenario, TerrainSpec, Threat
from uah_jax.threats import picture as _picture
from uah_jax.threats import polygon_field
from uah_jax.threats.forecast import stages

pytest.importorskip("pyproj")
from uah_jax.geo import Geo  # noqa: E402

# 16 particles of a fast gun leave the small crop now and then (docs/model.md §4.6).
pytestmark = pytest.mark.filterwarnings("ignore:a particle cloud overflowed its crop")

FAST, FOPTS = FAST_GUN, SMALL_FORECAST
GEO = Geo.local(47.0, 8.0, at_km=(30.0, 30.0))
# A box across the straight S -> T line (y = 30), margin 1 km.
BOX = ((27.0, 22.0), (34.0, 22.0), (34.0, 38.0), (27.0, 38.0), (27.0, 22.0))


# 60 x 60 km flat map, S -> T along y = 30, a fast gun driving north onto the line behind
# the box.
ZONED = Scenario(name="zoned", bounds=(0.0, 60.0, 0.0, 60.0, 0.0, 1000.0),
                 start=(2.0, 30.0, 300.0), target=(58.0, 30.0, 300.0), cell_km=1.0,
                 terrain=TerrainSpec(style="flat", geo=GEO),
                 threats=(Threat("gun", 45.0, 16.0, heading_deg=90, speed_kmh=60.0,
                                 radius_km=8.0),),
                 zones=(NoFlyZone(polygons=((BOX,),), name="box", margin_km=1.0),),
                 motion=FAST)
TRACES = {"n": 0}


# the jittered straight line goes through the box
_near_straight = jittered_line_planner(TRACES)


near_straight = jax.jit(_near_straight)


def _fly(strategy, planner=near_straight, key=1, world=5):
    # warn_confirm=1: these tests need the warnings of a 16-particle picture, which
    # flickers too much for the default confirmation (two checks in a row).
    return fly(jax.random.key(key), ZONED, strategy=strategy, planner=planner,
               n_waypoints=5, forecast_options=FOPTS, world_key=jax.random.key(world),
               warn_confirm=1, obs_sigma_km=0.5)


@pytest.fixture(scope="module")
def straight():
    """Every strategy with the cheap planner (its plans cross the box)."""
    return {s: _fly(s) for s in STRATEGIES}


@pytest.fixture(scope="module")
def clear_mission():
    return _fly("static-replan", optim_planner("cts-abc-anchored", colony_size=20,
                                               max_iter=40))


def _in_box_or_margin(x, y, margin):
    """Independent NumPy: even-odd point-in-polygon, else distance to the edges."""
    ring = np.asarray(BOX, np.float64)
    a, b = ring[:-1], ring[1:]
    px, py = np.asarray(x)[:, None], np.asarray(y)[:, None]
    ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
    straddle = (ay > py) != (by > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = ax + (py - ay) * (bx - ax) / (by - ay)
    inside = np.sum(straddle & (px < xc), axis=1) % 2 == 1
    dx, dy = bx - ax, by - ay
    s = np.clip(((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy), 0, 1)
    d = np.hypot(px - (ax + s * dx), py - (ay + s * dy)).min(axis=1)
    return inside | (d <= margin), np.where(inside, 0.0, d)


def test_every_strategy_plans_and_warns_against_the_zone(straight):
    for strat, m in straight.items():
        assert m.kinds == ["gun", "zone"] and m.n_threats == 1 and m.n_zones == 1
        np.testing.assert_allclose(m.radius, [8.0, 1.0])
        p = m.plans[0]
        assert p.closest_km.shape == (2,) and p.intrusions.shape == (2,)
        # the straight line crosses the box: the field the plan was assessed on has it
        assert p.intrusions[1] > 0 and p.closest_km[1] == pytest.approx(-1.0) and not p.clear
        if strat in ("replan", "static-replan"):
            # the gun drives onto the line: a warning and a replan, whose old margin
            # sees the zone the rest of the plan is in
            assert m.n_replans >= 1
            assert m.plans[1].old_margin_km.shape == (2,)
            assert m.plans[1].old_margin_km[1] <= 0.0
        else:
            assert m.n_replans == 0
        assert m.threat_xy.shape[0] == 1 and p.zone_disc.shape[0] == 1


def test_flown_plans_clear_the_zone(clear_mission):
    m = clear_mission
    assert m.status == "complete"
    for p in m.plans:
        assert p.intrusions[1] == 0 and p.closest_km[1] > 0.0
    tr = m.track_xyz
    near, _ = _in_box_or_margin(tr[:, 0], tr[:, 1], 1.0)
    assert not near.any()
    assert m.exposure["time_per_threat_h"][1] == 0.0 and m.exposure["margin_km"][1] > 0.0


def test_exposure_counts_a_hand_made_track_through_the_zone(straight):
    # A track at 100 km/h along y = 0.8 x + 6 through the box (clipping its corner), a
    # far threat; zone margin 0.5 km.
    t = np.linspace(0.0, 0.6, 13)
    x = 100 * t
    pts = np.stack([x, 0.8 * x + 6.0, np.full_like(t, 200.0)], -1)
    thr = np.stack([np.full_like(t, 5.0), np.full_like(t, 55.0)], -1)[None]
    zones = polygon_field(ZONED.replace(zones=(NoFlyZone(polygons=((BOX,),),
                                                         margin_km=0.5),)))
    e = jax.jit(exposure, static_argnames="substeps")(
        t, pts, thr, np.array([3.0]), np.array([True]), zones=zones, substeps=200)
    tt = np.linspace(0.0, 0.6, 600001)
    xx = 100 * tt
    hit, dist = _in_box_or_margin(xx, 0.8 * xx + 6.0, 0.5)
    assert hit.any() and float(e.time_per_threat_h[0]) == 0.0
    assert float(e.time_per_threat_h[1]) == pytest.approx(hit.mean() * 0.6, abs=2e-4)
    assert float(e.time_h) == pytest.approx(hit.mean() * 0.6, abs=2e-4)
    seg = np.hypot(1.0, 0.8) * 100  # km per h along the track
    assert float(e.distance_km) == pytest.approx(hit.mean() * 0.6 * seg, abs=0.05)
    assert float(e.closest_km[1]) == 0.0 and float(e.margin_km[1]) == -0.5
    # the mission's own exposure: the straight static plan flies through the box
    m = straight["static"]
    tr = m.track_xyz
    fine = np.linspace(0.0, 1.0, 2001)[:-1]
    cnt = 0.0
    for i in range(len(tr) - 1):
        q = tr[i] + (fine[:, None] + 0.5 / 2000) * (tr[i + 1] - tr[i])
        cnt += _in_box_or_margin(q[:, 0], q[:, 1], 1.0)[0].mean() * (m.track_t[i + 1]
                                                                    - m.track_t[i])
    assert m.exposure["time_per_threat_h"][1] == pytest.approx(cnt, abs=2e-3)
    assert m.exposure["time_per_threat_h"][1] > 0.02  # ~9 km at 200 km/h
    assert m.exposure["time_h"] >= m.exposure["time_per_threat_h"][1] - 1e-9


def test_evaluate_plans_counts_the_zone_as_fly_does(straight):
    m = straight["static"]
    wk = world_keys(0, 3)
    ms = fly(jax.random.key(1), ZONED, strategy="static", planner=near_straight,
             n_waypoints=5, forecast_options=FOPTS, world_key=wk[2])
    e = evaluate_plans(wk, ZONED, [m.plans[0].waypoints], dt_h=FOPTS["dt_h"])[0]
    assert e["margin_km"].shape == (3, 2)
    np.testing.assert_array_equal(ms.plans[0].E, m.plans[0].E)
    assert e["time_h"][2] == pytest.approx(ms.exposure["time_h"], abs=1e-6)
    np.testing.assert_allclose(e["margin_km"][2], ms.exposure["margin_km"], atol=1e-4)
    assert np.all(e["margin_km"][:, 1] == pytest.approx(-1.0)) and np.all(e["any"])


def test_replanning_with_zones_does_not_recompile():
    m = _fly("replan", key=2, world=6)
    assert m.n_replans >= 1
    programs = (stages.zones_program, stages.keys_program,
                _driver._assess, _picture._forecast_margins, _picture._field_margins)
    caches = [p._cache_size() for p in programs]
    TRACES["n"] = 0
    m2 = _fly("replan", key=3, world=7)
    assert m2.n_replans >= 1 and len(m2.plans) > 1
    assert TRACES["n"] == 0  # new forecasts (with the same zones), starts, times are data
    assert [p._cache_size() for p in programs] == caches


def test_save_load_round_trip_with_zones(straight, tmp_path):
    m = straight["static-replan"]
    m.save(tmp_path / "rec")
    back = Mission.load(tmp_path / "rec")
    assert back.kinds == m.kinds and back.n_zones == 1
    assert back.table() == m.table() and back.summary() == m.summary()
    assert back.assessment_table() == m.assessment_table()
    assert "no-fly zone box" in m.table() and "per no-fly zone" in m.summary()
    assert "| -1.0" in m.assessment_table().splitlines()[1]
    np.testing.assert_array_equal(back.radius, m.radius)
    for nm in ("time_per_threat_h", "closest_km", "margin_km"):
        np.testing.assert_array_equal(back.exposure[nm], m.exposure[nm])
        assert back.exposure[nm].shape == (2,)
    for a, b in zip(back.plans, m.plans):
        for nm in ("closest_km", "intrusions", "old_margin_km", "old_intrusions"):
            np.testing.assert_array_equal(getattr(a, nm), getattr(b, nm))
    # the exposure recomputed from the loaded record (zones from its scenario dict)
    e = _driver.exposure_of(back)
    np.testing.assert_allclose(e["time_per_threat_h"], m.exposure["time_per_threat_h"])


def test_pictures_draw_the_zone_outlines(straight):
    pytest.importorskip("matplotlib")
    from uah_jax.plot.mission import plot_mission_3d, plot_replanning
    from uah_jax.plot.style import pyplot

    m = straight["replan"]
    heights = np.asarray(ZONED.heights())
    for fig in (plot_replanning(m, heights), plot_mission_3d(m, heights)):
        ax = fig.axes[0]
        lines = [ln for ln in ax.get_lines() if ln.get_label() == "no-fly zone box"]
        assert len(lines) == 1
        np.testing.assert_allclose(np.asarray(lines[0].get_xdata()), np.asarray(BOX)[:, 0])
        pyplot().close(fig)


def _fence_box(plan: dict):
    """The fence is the box grown by its 1 km margin: one exclusion polygon (the box has
    no hole) holding every point 1 km from the box, with the area of the box buffered by
    1 km (7 x 16 + 2 (7 + 16) + pi km², by hand) or a hair more."""
    from matplotlib.path import Path

    (poly,) = plan["geoFence"]["polygons"]
    assert poly["inclusion"] is False
    got = np.asarray(poly["polygon"], np.float64)  # [lat, lon]
    x, y = GEO.from_latlon(got[:, 0], got[:, 1])
    ring = np.stack([x, y], -1)
    area = 0.5 * abs(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    r = 1.0
    exact = 7 * 16 + 2 * (7 + 16) * r + np.pi * r * r
    assert exact <= area <= exact * 1.002
    a = np.linspace(0, 2 * np.pi, 73)
    ring_pts = 0.999 * r * np.stack([np.cos(a), np.sin(a)], -1)
    at_margin = (np.asarray(BOX)[:-1, None, :] + ring_pts[None]).reshape(-1, 2)
    assert Path(ring).contains_points(at_margin).all()
    # a moving threat gets no fence circle (a fence cannot follow it)
    assert plan["geoFence"]["circles"] == []


def test_export_of_a_mission_with_zones(clear_mission, tmp_path):
    # The route clears the box, but the fast gun drove onto it (minutes inside its
    # R_max in the true world): the export is refused unless forced, and writes nothing.
    assert clear_mission.exposure["time_per_threat_h"][0] > 0
    with pytest.raises(uah_jax.geo.ExportRefused, match="gun"):
        uah_jax.export(clear_mission, tmp_path / "m.plan")
    assert not (tmp_path / "m.plan").exists()
    force = dict(force="the test reads the fences")
    uah_jax.export(clear_mission, tmp_path / "m.plan", **force)
    plan = json.loads((tmp_path / "m.plan").read_text())
    _fence_box(plan)
    uah_jax.export(clear_mission, tmp_path / "m.geojson", **force)
    fc = json.loads((tmp_path / "m.geojson").read_text())
    roles = [f["properties"]["role"] for f in fc["features"]]
    assert roles.count("no-fly zone") == 1


def test_cli_plan_export_with_zones(tmp_path):
    sc = tmp_path / "zoned.json"
    ZONED.to_json(sc)
    out = tmp_path / "m.plan"
    r = subprocess.run([sys.executable, "-m", "uah_jax.cli", "plan", str(sc), "--out",
                        str(tmp_path / "out"), "--worlds", "0", "--export", str(out),
                        "--strategy", "static-replan", "--algo", "cts-abc-anchored",
                        "--particles", "16", "--n-waypoints", "4", "--colony", "8",
                        "--max-iter", "8"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "no-fly zone box" in r.stdout and "per no-fly zone" in r.stdout
    _fence_box(json.loads(out.read_text()))
    m = Mission.load(tmp_path / "out")
    assert m.kinds == ["gun", "zone"] and m.plans[0].closest_km.shape == (2,)


@pytest.mark.parametrize("strategy", ["static-replan", "replan"])
def test_warning_criteria_on_an_unchanged_zone(strategy):
    """warn="new" (default): a plan made through the box does not warn for the same,
    unchanged conflict; warn="any": it warns (and replans) at every check."""
    sc = _quiet()
    kw = dict(strategy=strategy, planner=near_straight, n_waypoints=5, forecast_options=FOPTS,
              world_key=jax.random.key(5), max_steps=12)
    new = fly(jax.random.key(1), sc, **kw)
    assert new.plans[0].intrusions[1] > 0  # the plan crosses the box
    assert new.n_replans == 0
    every = fly(jax.random.key(1), sc, warn="any", warn_confirm=1, **kw)
    assert every.n_replans >= 3  # at the checks until the box is behind
    for p in every.plans[1:]:
        assert p.old_margin_km[1] <= 0.0


def _quiet():
    import dataclasses

    still = Threat("gun", 45.0, 55.0, heading_deg=90, speed_kmh=0.0, radius_km=8.0)
    return dataclasses.replace(ZONED, threats=(still,))


@pytest.mark.parametrize("kw, match", [(dict(warn="maybe"), "warn"),
                                       (dict(warn_tol_km=-1.0), "warn_tol_km")])
def test_warning_options_are_validated(kw, match):
    with pytest.raises(ValueError, match=match):
        fly(jax.random.key(0), ZONED, **kw)
