"""The replanning driver: flight, warnings, replans, record, exposure, worlds."""

import jax
import numpy as np
import pytest
from helpers import FAST_GUN, SMALL_FORECAST, jittered_line_planner

from uah_jax.mission import (
    Mission,
    evaluate_plans,
    exposure,
    fly,
    optim_planner,
    world_keys,
)
from uah_jax.mission import driver as _driver
from uah_jax.mission import world as _world
from uah_jax.scenario import MotionTable, Scenario, TerrainSpec, Threat
from uah_jax.threats import picture as _picture
from uah_jax.threats.forecast import stages

FAST, FOPTS = FAST_GUN, SMALL_FORECAST


DEFAULT_MOTION = MotionTable()


def tiny(threats, motion=DEFAULT_MOTION):
    """60 x 60 km flat map, S -> T along y = 30 (~0.3 h at 200 km/h)."""
    return Scenario(name="tiny", bounds=(0.0, 60.0, 0.0, 60.0, 0.0, 1000.0),
                    start=(2.0, 30.0, 300.0), target=(58.0, 30.0, 300.0), cell_km=1.0,
                    terrain=TerrainSpec(style="flat"), threats=threats, motion=motion)


FAR = tiny((Threat("radar", 30.0, 56.0, speed_kmh=0.0, radius_km=5.0),
            Threat("gun", 50.0, 3.0, speed_kmh=0.0, radius_km=5.0)))
# A fast, nearly straight gun driving north onto the S -> T line.
CROSS = tiny((Threat("gun", 40.0, 16.0, heading_deg=90, speed_kmh=60.0, radius_km=12.0),),
             motion=FAST)

TRACES = {"n": 0}


_near_straight = jittered_line_planner(TRACES)
near_straight = jax.jit(_near_straight)
SMALL_ABC = optim_planner("cts-abc-anchored", colony_size=20, max_iter=40)


@pytest.fixture(scope="module")
def far_mission():
    return fly(jax.random.key(0), FAR, planner=near_straight, n_waypoints=5,
               forecast_options=FOPTS)


@pytest.fixture(scope="module")
def cross_mission():
    return fly(jax.random.key(1), CROSS, strategy="static-replan", planner=SMALL_ABC,
               n_waypoints=5, forecast_options=FOPTS, world_key=jax.random.key(5))


def test_track_from_s_to_t_in_increasing_time(far_mission):
    m = far_mission
    assert m.status == "complete"
    np.testing.assert_allclose(m.track_xyz[0], FAR.start)
    np.testing.assert_allclose(m.track_xyz[-1], FAR.target, atol=1e-6)
    assert np.all(np.diff(m.track_t) > 0)
    # The track is the path flown: the control steps' positions and times among its
    # points, no two points further apart than the track step, every waypoint on it.
    assert np.all(np.isin(m.threat_t, m.track_t))
    assert m.threat_xy.shape == (2, len(m.threat_t), 2)
    step = np.sqrt((np.diff(m.track_xyz, axis=0) ** 2 * [1, 1, 1e-6]).sum(-1))
    assert step.max() <= m.options["track_step_km"] * (1 + 1e-9)
    wp = m.plans[0].waypoints
    dmin = np.min(np.linalg.norm(wp[:, None, :2] - m.track_xyz[None, :, :2], axis=-1), 1)
    assert dmin.max() < 1e-9  # no replan here: every waypoint of the plan was passed
    # stationary threats stay where they are; the flight takes the plan's length / speed
    np.testing.assert_allclose(m.threat_xy[:, -1], [[30.0, 56.0], [50.0, 3.0]])
    d = np.diff(m.plans[0].waypoints, axis=0) * [1.0, 1.0, 1e-3]
    length = np.sqrt((d**2).sum(-1)).sum()
    assert m.track_t[-1] == pytest.approx(length / 200.0, rel=1e-6)
    assert m.path_length_km <= length + 1e-9  # the track samples the plan at each step


def test_threats_far_from_the_path_give_no_warning(far_mission):
    assert far_mission.n_replans == 0 and len(far_mission.warning_points) == 0
    assert far_mission.exposure["time_h"] == 0.0
    assert far_mission.plans[0].clear


def test_a_threat_driving_onto_the_path_triggers_replanning(cross_mission):
    m = cross_mission
    assert m.status == "complete" and m.n_replans >= 1
    times = list(m.track_t)
    for p in m.plans[1:]:
        # every replan starts at its warning point, a point of the flown track at t0
        np.testing.assert_array_equal(p.start, p.warning_point)
        i = times.index(p.t0_h)
        np.testing.assert_allclose(m.track_xyz[i], p.warning_point)
        np.testing.assert_allclose(p.waypoints[0], p.warning_point, atol=1e-3)
        # the old plan's rest came within R_max of the newest field; the new plan is no
        # worse against that field (J)
        assert np.nanmin(p.old_margin_km) <= 0.0
        assert p.cost <= p.old_cost
    # the first replan (the threat reaching the path) has fewer points inside R_max
    first = m.plans[1]
    assert not first.kept_previous
    assert first.intrusions.sum() < first.old_intrusions.sum()
    np.testing.assert_allclose(m.track_xyz[-1], CROSS.target, atol=1e-6)


def test_same_keys_same_mission(far_mission):
    again = fly(jax.random.key(0), FAR, planner=near_straight, n_waypoints=5,
                forecast_options=FOPTS)
    np.testing.assert_array_equal(again.track_xyz, far_mission.track_xyz)
    np.testing.assert_array_equal(again.threat_xy, far_mission.threat_xy)
    np.testing.assert_array_equal(again.plans[0].E, far_mission.plans[0].E)


def test_replanning_does_not_recompile():
    TRACES["n"] = 0
    # warn_confirm=1: 16 particles flicker too much for the default confirmation.
    m = fly(jax.random.key(2), CROSS, strategy="replan", planner=near_straight,
            n_waypoints=5, forecast_options=FOPTS, world_key=jax.random.key(5),
            warn_confirm=1, obs_sigma_km=0.5)
    assert m.n_replans >= 1
    assert TRACES["n"] <= 1  # 0 if an earlier test compiled these shapes already
    programs = (stages.zones_program, stages.keys_program,
                _picture._forecast_margins, _driver._assess)
    before = [p._cache_size() for p in programs]
    TRACES["n"] = 0
    m2 = fly(jax.random.key(3), CROSS, strategy="replan", planner=near_straight,
             n_waypoints=5, forecast_options=FOPTS, world_key=jax.random.key(6),
             warn_confirm=1, obs_sigma_km=0.5)
    assert m2.n_replans >= 1 and len(m2.plans) > 1
    assert TRACES["n"] == 0  # new forecasts, starts and times are data
    assert [p._cache_size() for p in programs] == before


def test_save_load_round_trip(cross_mission, tmp_path):
    m = cross_mission
    m.save(tmp_path / "rec")
    back = Mission.load(tmp_path / "rec")
    assert back.table() == m.table() and back.summary() == m.summary()
    for nm in ("track_t", "track_xyz", "threat_t", "threat_xy", "observed_xy", "radius"):
        np.testing.assert_array_equal(getattr(back, nm), getattr(m, nm))
    for a, b in zip(back.plans, m.plans):
        for nm in ("E", "waypoints", "history", "zone_disc", "closest_km"):
            np.testing.assert_array_equal(getattr(a, nm), getattr(b, nm))
        assert a.terms == b.terms and a.iterations == b.iterations
        assert (a.warning_point is None) == (b.warning_point is None)
    np.testing.assert_array_equal(back.exposure["margin_km"], m.exposure["margin_km"])
    assert sorted(p.name for p in (tmp_path / "rec").iterdir()) == ["mission.json",
                                                                   "mission.npz"]


def test_table_layout(cross_mission):
    lines = cross_mission.table().splitlines()
    assert lines[0].split()[:4] == ["Performances", "f1", "f2", "f3"]
    assert lines[2].startswith("Pre-planning") and lines[2].rstrip().endswith("-")
    assert lines[3].startswith("1th re-planning") and "[" in lines[3]


def test_exposure_matches_an_independent_computation():
    # Straight track along y = 0 at 100 km/h past a threat at (50, 6) with R = 10 km
    # that moves +x at 20 km/h; and one far away; and an inactive slot on the track.
    t = np.linspace(0.0, 1.0, 11)
    pts = np.stack([100 * t, np.zeros_like(t), np.full_like(t, 200.0)], -1)
    thr = np.stack([np.stack([50 + 20 * t, np.full_like(t, 6.0)], -1),
                    np.stack([np.full_like(t, 80.0), np.full_like(t, 90.0)], -1),
                    np.stack([100 * t, np.zeros_like(t)], -1)])
    e = exposure(t, pts, thr, np.array([10.0, 5.0, 3.0]), np.array([True, True, False]),
                 substeps=200)
    # Relative motion 80 km/h along x; inside while |50 - 80 t| <= 8 (chord of R=10 at
    # offset 6): t in [0.525, 0.725] -> 0.2 h and 20 km flown.
    tt = np.linspace(0, 1, 200001)
    inside = np.hypot(100 * tt - (50 + 20 * tt), 6.0) <= 10.0
    assert float(e.time_h) == pytest.approx(inside.mean(), abs=2e-3)
    assert float(e.time_h) == pytest.approx(0.2, abs=2e-3)
    assert float(e.distance_km) == pytest.approx(20.0, abs=0.2)
    np.testing.assert_allclose(np.asarray(e.closest_km)[:2],
                               [6.0, np.hypot(80 - 80, 90.0)], atol=0.05)
    assert np.isinf(float(e.closest_km[2])) and float(e.time_per_threat_h[2]) == 0.0
    assert float(e.margin_km[0]) == pytest.approx(-4.0, abs=0.05)


def test_evaluate_plans_sees_the_worlds_fly_sees():
    sc = tiny((Threat("gun", 30.0, 20.0, heading_deg=90, radius_km=8.0),
               Threat("radar", 20.0, 45.0, heading_deg=270, radius_km=10.0)))
    wk = world_keys(0, 6)
    ms = [fly(jax.random.key(0), sc, strategy="static", planner=near_straight, n_waypoints=5,
              world_key=wk[i], forecast_options=FOPTS) for i in (0, 3)]
    e = evaluate_plans(wk, sc, [ms[0].plans[0].waypoints], dt_h=FOPTS["dt_h"])[0]
    assert e["time_h"].shape == (6,)
    for m, i in zip(ms, (0, 3)):
        assert e["time_h"][i] == pytest.approx(m.exposure["time_h"], abs=1e-6)
        np.testing.assert_allclose(e["margin_km"][i], m.exposure["margin_km"], atol=1e-4)


def test_evaluate_plans_shares_one_world_program_across_plan_lengths():
    sc = tiny((Threat("gun", 30.0, 20.0, heading_deg=90, radius_km=8.0),))
    wk = world_keys(1, 4)
    straight = np.array([[2.0, 30.0, 300.0], [30.0, 30.0, 300.0], [58.0, 30.0, 300.0]])
    detour = np.array([[2.0, 30.0, 300.0], [30.0, 50.0, 300.0], [58.0, 30.0, 300.0]])
    alone = [evaluate_plans(wk, sc, [straight])[0]]
    n0 = _world.world_tracks._cache_size()
    alone.append(evaluate_plans(wk, sc, [detour])[0])
    assert alone[1]["length_km"] > alone[0]["length_km"] + 10.0  # more control steps
    both = evaluate_plans(wk, sc, [straight, detour])
    assert _world.world_tracks._cache_size() == n0  # the longer plan compiled nothing
    for a, b in zip(both, alone):
        for name in ("time_h", "distance_km", "margin_km"):
            np.testing.assert_array_equal(a[name], b[name])


@pytest.mark.parametrize("kw, match", [
    (dict(strategy="wild"), "strategy"),
    (dict(predict_every=0), "predict_every"),
    (dict(obs_sigma_km=-1.0), "obs_sigma_km"),
    (dict(forecast_options=dict(horizon_h=1.0)), "horizon_h"),
])
def test_fly_validation(kw, match):
    with pytest.raises(ValueError, match=match):
        fly(jax.random.key(0), FAR, **kw)
