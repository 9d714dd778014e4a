"""The replanning driver's timing, against hand-worked flights (``docs/model.md`` §7).

Three behaviours that no other test reaches:

* every replan's problem (eqs. 19–37 from a new start) carries the replan's start point
  and time: a jitted planner stub records every problem it is given through a host
  callback, and each is compared with the position and time of the control step whose
  warning made it, worked out from the previous plan's waypoints and the step count;
* the warning look-ahead ``lookahead_h`` counts from now: a stationary gun on the S→T
  line, a straight-line planner and a 0.1 h look-ahead give the first warning at the
  first control step whose window reaches the gun's range, worked out by hand;
* the threats' positions at arrival on the last, partial control step, in ``fly`` and
  in ``evaluate_plans``: a gun that keeps its heading reaches the end of a straight plan
  during that step, so the closest approach and the time within R_max have a closed
  form; with ``control_slices=2`` the recorded threat times and positions are the
  one-slice world's every second step, and the exposure is recomputed in NumPy with the
  threats linear between control steps.

All maps are 60 × 60 km and flat, S = (2, 30), T = (58, 30), 200 km/h: a straight plan
is 56 km and 0.28 h long.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import FAST_GUN, SMALL_FORECAST

import uah_jax
from uah_jax.mission import PlanOutcome, evaluate_plans, fly, world_keys
from uah_jax.mission import world as _world
from uah_jax.scenario import Scenario, TerrainSpec, Threat
from uah_jax.threats.forecast.inputs import default_horizon
from uah_jax.threats.motion import initial_states

V = 200.0  # the UAH's speed, km/h (UAHParams default)
S, T = (2.0, 30.0, 300.0), (58.0, 30.0, 300.0)
T_ARR = 56.0 / V  # 0.28 h along the straight line


def flat(name, threats):
    """A 60 × 60 km flat map, S → T along y = 30."""
    return Scenario(name=name, bounds=(0.0, 60.0, 0.0, 60.0, 0.0, 1000.0), start=S,
                    target=T, cell_km=1.0, terrain=TerrainSpec(style="flat"),
                    threats=threats, motion=FAST_GUN)


@jax.jit
def straight(key, problem):
    """The straight line from the problem's start to T (the driver's planner interface)."""
    e = uah_jax.straight_line(problem)
    return PlanOutcome(e, jnp.zeros(1), jnp.int32(0), jnp.int32(1))


def recording_planner():
    """A jitted straight-line planner that records, through a host callback, the start,
    t0, target and n of every problem the driver hands it (so it records what reached
    the compiled solve as data, not the Python object)."""
    seen = []

    def record(start, t0, target, n):
        seen.append(dict(start=np.asarray(start, np.float64), t0=float(t0),
                         target=np.asarray(target, np.float64), n=int(n)))

    @jax.jit
    def planner(key, problem):
        jax.debug.callback(record, problem.start, problem.t0, problem.target,
                           jnp.int32(problem.n_waypoints), ordered=True)
        return straight(key, problem)

    return planner, seen


def along(waypoints, s_km):
    """NumPy: the point ``s_km`` (3-D arc length, z in m) along a waypoint polyline."""
    w = np.asarray(waypoints, np.float64)
    d = np.diff(w, axis=0) * np.array([1.0, 1.0, 1e-3])
    cum = np.concatenate([[0.0], np.cumsum(np.sqrt((d * d).sum(-1)))])
    return np.array([np.interp(s_km, cum, w[:, c]) for c in range(3)])


# -- 1. each replan's problem: the warning's point and the control step's time --------

# A fast gun driving north onto the S -> T line (as test_mission.CROSS).
CROSS = flat("cross", (Threat("gun", 40.0, 16.0, heading_deg=90, speed_kmh=60.0,
                              radius_km=12.0),))


@pytest.fixture(scope="module")
def recorded():
    """A forecast mission with replans, every problem its planner saw, and the control
    step at which each replan came (from ``progress``, not from the record). (The static
    pictures' replans: ``test_flight_steps.py``.)"""
    planner, seen = recording_planner()
    steps = []  # (step, n_replans) after every control step
    # warn="any" with two checks in a row: the straight plan through the gun's zone
    # warns at the second check after each plan, so replan i comes at step 2 i (a step
    # count that differs from the plan count).
    m = fly(jax.random.key(2), CROSS, strategy="replan", planner=planner,
            n_waypoints=5, forecast_options=SMALL_FORECAST, world_key=jax.random.key(5),
            warn="any", warn_confirm=2, max_replans=3, obs_sigma_km=0.5,
            progress=lambda step, t, n: steps.append((step, n)))
    jax.effects_barrier()
    replan_steps = [s for (s, n), (_, before) in zip(steps, [(0, 0)] + steps) if n > before]
    return m, seen, replan_steps


def test_each_replan_problem_starts_at_the_warning_point_and_time(recorded):
    """Problem i starts where the helicopter is after the control steps flown on plan
    i − 1 (its waypoints, arc length v (t_i − t_{i−1})), at t_i = step · control_h; the
    pre-plan at S at t = 0; every one towards T with the mission's n."""
    m, seen, replan_steps = recorded
    ctrl = m.options["control_slices"] * m.options["dt_h"]
    assert m.n_replans >= 1 and len(seen) == len(m.plans) == 1 + len(replan_steps)
    for p in seen:
        np.testing.assert_allclose(p["target"], T, atol=1e-4)
        assert p["n"] == 5
    np.testing.assert_allclose(seen[0]["start"], S, atol=1e-4)
    assert seen[0]["t0"] == 0.0
    t_prev = 0.0
    for i, step in enumerate(replan_steps, start=1):
        t_i = step * ctrl  # hand: the control step's time
        assert seen[i]["t0"] == pytest.approx(t_i, abs=1e-5)
        assert m.plans[i].t0_h == pytest.approx(t_i, abs=1e-9)
        here = along(m.plans[i - 1].waypoints, V * (t_i - t_prev))
        np.testing.assert_allclose(seen[i]["start"][:2], here[:2], atol=1e-4)
        assert seen[i]["start"][2] == pytest.approx(here[2], abs=1e-2)  # m
        # the same point is on the flown track at that time, and is the warning point
        k = int(np.argmin(np.abs(m.track_t - t_i)))
        assert m.track_t[k] == pytest.approx(t_i, abs=1e-9)
        np.testing.assert_allclose(seen[i]["start"][:2], m.track_xyz[k, :2], atol=1e-4)
        np.testing.assert_allclose(m.plans[i].warning_point[:2], here[:2], atol=1e-4)
        t_prev = t_i
    assert replan_steps == [2, 4, 6]


# -- 2. the look-ahead window counts from now ----------------------------------------

# A stationary gun on the line, R_max 5 km: in range for x in [45, 55], reached after
# 43 km, at t = 0.215 h.
STILL = flat("still", (Threat("gun", 50.0, 30.0, speed_kmh=0.0, radius_km=5.0),))
DT = 1.0 / 30.0  # 2 min control steps, 6.67 km each


def _fly_still(lookahead_h):
    # static picture, exact observations, "any" and no confirmation: a check warns
    # exactly when a checked point of the window is within R_max of the gun.
    return fly(jax.random.key(0), STILL, strategy="static-replan", planner=straight,
               n_waypoints=5, forecast_options=SMALL_FORECAST, obs_sigma_km=0.0,
               warn="any", warn_confirm=1, lookahead_h=lookahead_h)


@pytest.fixture(scope="module")
def still_missions():
    return {h: _fly_still(h) for h in (None, 0.1)}


def test_the_lookahead_window_counts_from_now(still_missions):
    """Hand-worked: at step k (t = k/30 h, x = 2 + 200 t) the window reaches
    x + 200 · 0.1 = x + 20 km; the range starts at x = 45, so the first window inside it
    is k = 4 (t = 0.133 h, window to 48.7 km, 3.7 km deep, the checked points 0.6 km
    apart); k = 3 ends at 42 km. Then every step warns while T is more than two control
    steps (13.3 km) away: steps 4, 5, 6 (x = 28.7, 35.3, 42.0). Without a look-ahead every
    step from the first warns: steps 1–6."""
    assert still_missions[0.1].options["dt_h"] == pytest.approx(DT)
    t_entry = (45.0 - S[0]) / V  # 0.215 h
    k_first = int(np.ceil((t_entry - 0.1) / DT - 1e-9))
    assert k_first == 4
    m = still_missions[0.1]
    assert m.status == "complete" and m.options["lookahead_h"] == 0.1
    np.testing.assert_allclose([p.t0_h for p in m.plans[1:]],
                               np.array([4, 5, 6]) * DT, atol=1e-9)
    np.testing.assert_allclose(m.warning_points[0, :2], [S[0] + V * 4 * DT, 30.0],
                               atol=1e-4)
    every = still_missions[None]
    np.testing.assert_allclose([p.t0_h for p in every.plans[1:]],
                               np.arange(1, 7) * DT, atol=1e-9)
    # The recorded margin of the plan's rest is taken over the window only: at step 4
    # the window ends 3.67 km past the range's edge (45 km), so its deepest checked point
    # is 3.67 km deep less at most one point spacing ((58 − 28.67) / 48 = 0.61 km); the
    # whole rest (no look-ahead) holds points within 0.61 km of the gun (margin −5 km).
    x4 = S[0] + V * 4 * DT
    gap = (T[0] - x4) / (8 * (5 + 1))
    assert -(x4 + 20 - 45) - 1e-3 <= m.plans[1].old_margin_km[0] <= -(x4 + 20 - 45) + gap
    assert -5.0 - 1e-3 <= every.plans[1].old_margin_km[0] <= -5.0 + gap


# -- 3. the threats at arrival, on the last, partial control step ---------------------

# A gun at (57, 10) driving north at 60 km/h: in world 0 it keeps its heading and speed
# until past the arrival (checked), so it is at (57, 10 + 60 t). The helicopter is at
# (2 + 200 t, 30); the straight plan arrives at 0.28 h, in the 17th control step of 1 min
# (frac 0.8 of it), when the gun is at (57, 26.8).
END = flat("end", (Threat("gun", 57.0, 10.0, heading_deg=90, speed_kmh=60.0,
                          radius_km=4.0),))


def wk(world):
    """World ``world`` of ``world_keys(0, 2)`` (the worlds ``evaluate_plans`` scores)."""
    return world_keys(0, 2)[world]


def _fly_end(world, control_slices, dt_h):
    return fly(jax.random.key(0), END, strategy="static", planner=straight, n_waypoints=5,
               world_key=wk(world), control_slices=control_slices,
               forecast_options={**SMALL_FORECAST, "dt_h": dt_h})


@pytest.fixture(scope="module")
def end_runs():
    """The straight plan flown in 1 min slices: one slice per control step in worlds 0
    and 1, two in world 1 (where the gun turns after the arrival's motion step 17), and
    evaluated over both worlds with one and two slices."""
    m = {(w, cs): _fly_end(w, cs, DT / 2) for w, cs in ((0, 1), (1, 1), (1, 2))}
    wps = m[(0, 1)].plans[0].waypoints
    e = {cs: evaluate_plans(world_keys(0, 2), END, [wps], control_slices=cs, dt_h=DT / 2)[0]
         for cs in (1, 2)}
    return m, e, wps


def world_steps(world, dt_h, n):
    """``[n + 1, 2]`` the gun's true positions at motion steps 0..n."""
    p = _world.world_params(END, dt_h=dt_h, t_total=default_horizon(END))
    xy = _world.world_tracks(wk(world)[None], initial_states(END), p, END.terrain_model(),
                             n_steps=n)
    return np.asarray(xy, np.float64)[0, 0]


def exposure_np(ctimes, cxy, radius=4.0, n=280001):
    """NumPy: closest approach and time within ``radius`` of the straight flight, the
    threat linear between its control-step positions ``cxy`` at ``ctimes``."""
    t = np.linspace(0.0, T_ARR, n)
    gx, gy = np.interp(t, ctimes, cxy[:, 0]), np.interp(t, ctimes, cxy[:, 1])
    d = np.hypot(S[0] + V * t - gx, 30.0 - gy)
    return float(d.min()), float(t[np.argmin(d)]), float((d <= radius).mean() * T_ARR)


def test_closest_approach_on_the_last_partial_step(end_runs):
    """Hand-worked (world 0, 1 min steps): d(t)^2 = (200 t − 55)^2 + (20 − 60 t)^2 is
    least at t* = 12200 / 43600 = 0.2798 h, inside the last step (16/60 = 0.267 h to
    0.28 h), and equals 16 (R_max 4 km) at t = (24400 − sqrt(830400)) / 87200 = 0.2694
    h: the flight is within range for the last 0.0106 h, all in the last step. The gun
    at arrival is interpolated between motion steps 16 and 17 at frac 0.8: (57, 26.8)."""
    m, e, wps = end_runs
    m, e = m[(0, 1)], e[1]
    dt = DT / 2
    w = world_steps(0, dt, 18)
    np.testing.assert_allclose(w, np.stack([np.full(19, 57.0), 10 + 60 * dt * np.arange(19)],
                                           -1), atol=1e-4)  # the gun keeps its heading
    np.testing.assert_allclose(wps[[0, -1]], [S, T], atol=1e-4)
    t_star = 12200.0 / 43600.0
    closest = np.hypot(V * t_star - 55.0, 20.0 - 60.0 * t_star)
    t_in = (24400.0 - np.sqrt(24400.0**2 - 4 * 43600.0 * 3409.0)) / 87200.0
    assert 16 * dt < t_in < t_star < T_ARR
    # fly's record: the control steps, then the arrival at 0.28 h, frac 0.8 of step 17
    np.testing.assert_allclose(m.threat_t, np.append(np.arange(17) * dt, T_ARR), atol=1e-9)
    np.testing.assert_allclose(m.threat_xy[0, -1], [57.0, 26.8], atol=1e-4)
    np.testing.assert_allclose(m.threat_xy[0, :-1], w[:17], atol=1e-4)
    # the NumPy recomputation from the world's steps agrees with the closed form
    arr = 0.2 * w[16] + 0.8 * w[17]
    c_np, t_np, in_np = exposure_np(m.threat_t, np.vstack([w[:17], arr]))
    assert c_np == pytest.approx(closest, abs=1e-5) and t_np > 16 * dt
    assert in_np == pytest.approx(T_ARR - t_in, abs=1e-5)
    for got_margin, got_time in ((m.exposure["margin_km"][0], m.exposure["time_h"]),
                                 (e["margin_km"][0, 0], e["time_h"][0])):
        assert float(got_margin) == pytest.approx(closest - 4.0, abs=2e-3)
        # the midpoint rule on track pieces of 0.5 / 8 km: within about one (3e-4 h)
        assert float(got_time) == pytest.approx(T_ARR - t_in, abs=4e-4)


def test_control_slices_two_records_every_second_step_and_scores_alike(end_runs):
    """``control_slices=2`` of 1 min: the record holds the threats every 2 min (motion
    steps 0, 2, .., 16 of the 1 min world, which the one-slice flight records as
    steps 0..16) and at arrival, 0.28 h = step 8.4 of 2 min: 0.6 · step 16 + 0.4 · step 18.
    World 1's gun turns at motion step 17 (0.283 h), so the one-slice arrival
    (0.2 · step 16 + 0.8 · step 17) differs. ``fly`` and ``evaluate_plans`` agree on the
    exposure, and both agree with NumPy with the threats linear between control steps."""
    m, e, _ = end_runs
    two, one = m[(1, 2)], m[(1, 1)]
    assert two.options["control_slices"] == 2 and two.options["dt_h"] == pytest.approx(DT / 2)
    w = world_steps(1, DT / 2, 18)
    assert np.hypot(*(w[18] - w[16])) < 2.0 - 0.1  # the turn: not 2 km straight on
    np.testing.assert_allclose(two.threat_t, np.append(np.arange(9) * DT, T_ARR), atol=1e-9)
    np.testing.assert_allclose(np.diff(two.threat_t[:-1]), DT, atol=1e-12)
    np.testing.assert_allclose(one.threat_t, np.append(np.arange(17) * DT / 2, T_ARR),
                               atol=1e-9)
    np.testing.assert_array_equal(two.threat_xy[:, :-1], one.threat_xy[:, 0:17:2])
    np.testing.assert_allclose(one.threat_xy[0, :-1], w[:17], atol=1e-4)
    arr2, arr1 = 0.6 * w[16] + 0.4 * w[18], 0.2 * w[16] + 0.8 * w[17]
    np.testing.assert_allclose(two.threat_xy[0, -1], arr2, atol=1e-4)
    np.testing.assert_allclose(one.threat_xy[0, -1], arr1, atol=1e-4)
    c2, t2, in2 = exposure_np(two.threat_t, np.vstack([w[0:17:2], arr2]))
    c1, _, in1 = exposure_np(one.threat_t, np.vstack([w[:17], arr1]))
    assert t2 > 8 * DT and abs(c2 - c1) > 0.05  # the closest approach is the arrival's
    for mission, ev, c, tin in ((two, e[2], c2, in2), (one, e[1], c1, in1)):
        assert float(mission.exposure["margin_km"][0]) == pytest.approx(c - 4.0, abs=2e-3)
        assert float(mission.exposure["time_h"]) == pytest.approx(tin, abs=4e-4)
        # evaluate_plans's world 1 is fly's world (wk(1)), at the same control steps
        assert float(ev["margin_km"][1, 0]) == pytest.approx(
            float(mission.exposure["margin_km"][0]), abs=1e-4)
        assert float(ev["time_h"][1]) == pytest.approx(float(mission.exposure["time_h"]),
                                                       abs=1e-6)
