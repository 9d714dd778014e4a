"""The mission as a loop over an immutable state: ``Flight.init`` / ``Flight.step`` (key
first), the picture of the threats the steps plan against, and the problems they solve."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import CROSS_WITH_RADAR
from jax import lax

import uah_jax
from uah_jax.mission import PlanOutcome, fly
from uah_jax.mission.driver import FlightState, flight
from uah_jax.scenario import Threat
from uah_jax.threats.motion import initial_states
from uah_jax.threats.picture import PICTURE_KINDS, threat_picture

FOPTS = dict(particles=16, crop_cells=40, distance_rows=40)
CROSS = CROSS_WITH_RADAR  # most worlds replan, some at the same step


def _recording_planner():
    """The straight line, recording every problem it is given (start, t0, field)."""
    seen = []

    def planner(key, problem):
        seen.append(problem)
        e = uah_jax.straight_line(problem)
        return PlanOutcome(e, jnp.zeros(1), jnp.int32(0), jnp.int32(1))

    return planner, seen


def _straight(key, problem):
    e = uah_jax.straight_line(problem)
    return PlanOutcome(e, lax.cummin(jnp.zeros(1)), jnp.int32(0), jnp.int32(1))


@pytest.mark.parametrize("strategy", ["replan"])  # static pictures: test_each_replan_...
def test_init_and_step_reproduce_fly(strategy):
    """Driving ``init``/``step`` by hand gives ``fly``'s track, plans and threats."""
    key, wk = jax.random.key(4), jax.random.key(9)
    # warn_confirm=1: 16 particles make a flickering picture that the default
    # confirmation (2 checks in a row) would not act on, and this test needs replans.
    m = fly(key, CROSS, strategy=strategy, planner=_straight, n_waypoints=5,
            forecast_options=FOPTS, world_key=wk, warn_confirm=1)
    fl = flight(CROSS, strategy=strategy, planner=_straight, n_waypoints=5,
                forecast_options=FOPTS, warn_confirm=1)
    state, info = fl.init(key, wk)
    infos = [info]
    while not state.done and state.step < fl.config.max_steps:
        state, info = fl.step(key, state)
        infos.append(info)
    assert isinstance(state, FlightState)
    np.testing.assert_array_equal(np.concatenate([i.flown for i in infos]), m.track_xyz)
    np.testing.assert_array_equal(np.concatenate([i.flown_t for i in infos]), m.track_t)
    np.testing.assert_array_equal([i.t for i in infos], m.threat_t)
    np.testing.assert_array_equal(np.stack([i.flown[-1] for i in infos]),
                                  np.stack([i.position for i in infos]))
    np.testing.assert_array_equal(np.stack([i.threat_xy for i in infos], 1), m.threat_xy)
    plans = [i.plan for i in infos if i.plan is not None]
    assert len(plans) == len(m.plans) >= 2  # the gun crosses: at least one replan
    for a, b in zip(plans, m.plans):
        np.testing.assert_array_equal(a.E, b.E)


def test_step_is_a_pure_function_of_key_and_state():
    """The same key and state give the same next state and info, however often."""
    key, wk = jax.random.key(1), jax.random.key(2)
    fl = flight(CROSS, planner=_straight, n_waypoints=5, forecast_options=FOPTS)
    s0, _ = fl.init(key, wk)
    s0, _ = fl.step(key, s0)
    a, ia = fl.step(key, s0)
    b, ib = fl.step(key, s0)
    assert a.step == b.step == s0.step + 1 and s0.step == 1  # s0 itself is unchanged
    np.testing.assert_array_equal(ia.position, ib.position)
    np.testing.assert_array_equal(np.asarray(a.true.x), np.asarray(b.true.x))
    np.testing.assert_array_equal(ia.observed_xy, ib.observed_xy)


def test_each_replan_solves_from_its_point_and_time():
    """Every replan's problem starts at the UAH's position at the warning and counts its
    times from the warning's time; the pre-plan starts at S at t = 0."""
    planner, seen = _recording_planner()
    m = fly(jax.random.key(3), CROSS, strategy="static-replan", planner=planner,
            n_waypoints=5, forecast_options=FOPTS, world_key=jax.random.key(5))
    assert m.n_replans >= 1 and len(seen) == len(m.plans)
    np.testing.assert_allclose(np.asarray(seen[0].start), CROSS.start, atol=1e-4)
    assert float(seen[0].t0) == 0.0
    for problem, rec in zip(seen[1:], m.plans[1:]):
        np.testing.assert_allclose(np.asarray(problem.start), rec.warning_point, atol=1e-3)
        i = int(np.flatnonzero(np.isclose(m.track_t, rec.t0_h))[0])
        np.testing.assert_allclose(np.asarray(problem.start), m.track_xyz[i], atol=1e-3)
        assert float(problem.t0) == pytest.approx(rec.t0_h, abs=1e-6)
        assert rec.t0_h > 0


def test_static_picture_margins_are_distance_minus_radius():
    """A static picture's margins against a hand computation: |q - p_k| - R_max_k."""
    pic = threat_picture(CROSS, "static")
    states = initial_states(CROSS)
    view = pic.observe(None, 0.0, states)
    q = np.array([[10.0, 30.0, 0.0], [40.0, 20.0, 0.0], [20.0, 44.0, 0.0]])
    got = pic.margins(view, q, np.zeros(3))
    p = np.array([[40.0, 16.0], [20.0, 50.0]])
    want = np.hypot(q[None, :, 0] - p[:, None, 0], q[None, :, 1] - p[:, None, 1]) \
        - np.array([12.0, 6.0])[:, None]
    np.testing.assert_allclose(got, want, atol=1e-4)
    times, discs = pic.zone_record(view)
    np.testing.assert_array_equal(times, [0.0])
    np.testing.assert_allclose(discs[:, 0, :2], p, atol=1e-5)
    np.testing.assert_array_equal(discs[:, 0, 2], 0.0)
    assert pic.kinds == ("gun", "radar")


def test_forecast_picture_completes_a_partial_view_with_the_same_zones():
    """A check-only view (zones up to ``live_h``) completed for planning equals the view
    computed whole at once with the same key; its margins do not need the table."""
    pic = threat_picture(CROSS, "forecast", forecast_options=FOPTS)
    states = initial_states(CROSS)
    k = jax.random.key(7)
    part = pic.observe(k, 0.1, states, 0.5, live_h=0.1)
    whole = pic.observe(k, 0.1, states, 0.5)
    assert part.pending is not None and whole.pending is None and part.field is None
    done = pic.for_planning(part)
    assert done.field is not None and done.pending is None
    np.testing.assert_array_equal(np.asarray(done.forecast.zone_crop),
                                  np.asarray(whole.forecast.zone_crop))
    q = np.array([[30.0, 30.0], [45.0, 25.0], [10.0, 10.0]])
    t = np.array([0.1, 0.15, 0.2])
    np.testing.assert_array_equal(pic.margins(done, q, t), pic.margins(whole, q, t))
    with pytest.raises(ValueError, match="complete"):
        pic.with_table(part)


def test_picture_rejects_bad_input_naming_it():
    with pytest.raises(ValueError, match="kind"):
        threat_picture(CROSS, "oracle")
    with pytest.raises(ValueError, match="horizon_h"):
        threat_picture(CROSS, forecast_options=dict(horizon_h=1.0))
    with pytest.raises(ValueError, match="unknown forecast option"):
        threat_picture(CROSS, forecast_options=dict(particle=3))
    with pytest.raises(TypeError, match="scenario"):
        threat_picture("map1")
    assert PICTURE_KINDS == ("forecast", "static")


def test_a_warning_needs_warn_confirm_checks_in_a_row():
    """A stationary threat on the straight line is a conflict at every check (static
    picture, ``warn="any"``): with ``warn_confirm=1`` the first warning comes at the
    first control step, with 2 (the default) at the second, never from one refresh
    alone; the streak counts checks per threat and resets on a replan."""
    sc = CROSS.replace(threats=(Threat("gun", 40.0, 30.0, speed_kmh=0.0, radius_km=5.0),))
    first = {}
    for confirm in (1, 2, 3):
        fl = flight(sc, strategy="static-replan", planner=_straight, n_waypoints=5,
                    warn="any", warn_confirm=confirm, max_replans=1)
        state, _ = fl.init(jax.random.key(0), jax.random.key(1))
        streaks = []
        while not state.done and state.n_plans == 1:
            state, info = fl.step(jax.random.key(0), state)
            streaks.append(int(state.streak[0]))
        first[confirm] = state.step
        assert streaks[-1] == 0 and streaks[:-1] == list(range(1, confirm))
    assert first == {1: 1, 2: 2, 3: 3}
