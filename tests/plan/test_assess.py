"""assess: verdicts and counts against an independent NumPy computation (float64 loops)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from reference import bilinear_ref, ref_dense_check, ref_terms, ref_total

import uah_jax

N, M = 12, 3


@pytest.fixture(scope="module")
def scenario(map1):
    return map1


@pytest.fixture(scope="module")
def problem(scenario):
    return uah_jax.make_problem(scenario, n_waypoints=N, segment_samples=M)


def ref_assess(scenario, E, n, m):
    """Independent verdicts: the sampled ones at the points by explicit interpolation,
    the whole-path ones per segment (closest point by projection, terrain by a dense walk
    every half cell), distances by hypot."""
    E = np.asarray(E, np.float64)
    h = np.asarray(scenario.heights(), np.float64)
    cell, x0, y0 = scenario.cell_km, scenario.bounds[0], scenario.bounds[2]
    S, T = np.asarray(scenario.start, float), np.asarray(scenario.target, float)
    wps = [S] + [np.array([S[0] + k * (T[0] - S[0]) / (n + 1), E[k - 1], E[n + k - 1]])
                 for k in range(1, n + 1)] + [T]
    pts = [wps[k] for k in range(1, n + 1)]
    for k in range(n + 1):
        for s in range(1, m + 1):
            pts.append(wps[k] + (s / (m + 1)) * (wps[k + 1] - wps[k]))
    threats = scenario.threats
    sampled_in = sum(math.hypot(p[0] - t.x, p[1] - t.y) <= t.radius_km
                     for p in pts for t in threats)
    sampled_coll = sum(p[2] < bilinear_ref(h, cell, x0, y0, p[0], p[1]) + scenario.uah.h_safe
                       for p in pts)

    def seg_dist(a, b, t):  # closest point of the horizontal segment a -> b
        e = np.asarray(b[:2] - a[:2])
        w = np.array([t.x, t.y]) - a[:2]
        s = 0.0 if e @ e == 0 else min(max(float(w @ e) / float(e @ e), 0.0), 1.0)
        return float(np.hypot(*(w - s * e)))

    segs = list(zip(wps[:-1], wps[1:]))
    intr = [sum(seg_dist(a, b, t) <= t.radius_km for a, b in segs) for t in threats]
    closest = [min(seg_dist(a, b, t) for a, b in segs) - t.radius_km for t in threats]
    dense = ref_dense_check(h, cell, x0, y0, np.stack(wps), scenario.uah.h_safe,
                            scenario.uah.speed_kmh, 0.0)
    coll = int(np.sum(dense["clearance"] < -1e-2))
    terms = ref_terms(scenario, E, n, m)
    c = scenario.cost
    return dict(intrusions=intr, closest=closest, collisions=coll,
                sampled_clear=sampled_in == 0, sampled_collisions=sampled_coll,
                yaw=round(terms["g1"] / c.lambda_yaw), pitch=round(terms["g2"] / c.lambda_pitch),
                cost=ref_total(scenario, terms), terms=terms)


def _xs(scenario, n):
    s, t = scenario.start, scenario.target
    return s[0] + (t[0] - s[0]) * np.arange(1, n + 1) / (n + 1)


def path_through_threats(scenario):  # the straight line, high above the terrain
    s, t = scenario.start, scenario.target
    fr = np.arange(1, N + 1) / (N + 1)
    return np.concatenate([s[1] + fr * (t[1] - s[1]), np.full(N, 700.0)])


def path_under_terrain(scenario):  # far from every threat, at sea level
    y = np.interp(_xs(scenario, N), [16, 60, 120, 170, 200], [17, 100, 160, 185, 200])
    return np.concatenate([y, np.zeros(N)])


def path_over_yaw(scenario):  # clear corridor, zig-zag of +-5 km every plane (turns ~70 deg)
    y = np.interp(_xs(scenario, N), [16, 60, 120, 170, 200], [17, 100, 160, 185, 200])
    y = y + 5.0 * (-1.0) ** np.arange(N)
    return np.concatenate([y, np.full(N, 700.0)])


def path_clear(scenario):  # between the radar and the first missile, above the gun
    y = np.interp(_xs(scenario, N), [16, 60, 120, 170, 200], [17, 100, 160, 185, 200])
    return np.concatenate([y, np.full(N, 700.0)])


PATHS = dict(through=path_through_threats, under=path_under_terrain, yaw=path_over_yaw,
             clear=path_clear)
EXPECT = dict(  # (feasible, clear)
    through=(True, False), under=(False, True), yaw=(False, True), clear=(True, True))


@pytest.mark.parametrize("name", sorted(PATHS))
def test_assess_matches_numpy(scenario, problem, name):
    E = PATHS[name](scenario)
    a = jax.jit(uah_jax.assess)(problem, jnp.asarray(E, jnp.float32))
    r = ref_assess(scenario, E, N, M)
    feasible, clear = EXPECT[name]
    assert bool(a.feasible) == feasible and bool(a.clear) == clear
    assert bool(a.success) == (feasible and clear)
    np.testing.assert_array_equal(np.asarray(a.intrusions), r["intrusions"])
    np.testing.assert_allclose(np.asarray(a.closest), r["closest"], atol=2e-3)
    assert int(a.collisions) == r["collisions"]
    assert bool(a.sampled_clear) == r["sampled_clear"]
    assert bool(a.sampled_feasible) == (r["sampled_collisions"] == 0 and r["yaw"] == 0
                                        and r["pitch"] == 0)
    assert int(a.yaw_violations) == r["yaw"]
    assert int(a.pitch_violations) == r["pitch"]
    np.testing.assert_allclose(float(a.cost), r["cost"], rtol=2e-4)
    for f in ("f1", "f2", "f3", "g1", "g2", "g3"):
        np.testing.assert_allclose(float(getattr(a.terms, f)), r["terms"][f], rtol=2e-4,
                                   atol=1e-3)
    np.testing.assert_allclose(float(a.cost), float(uah_jax.path_cost(problem, E)), rtol=1e-6)


def test_the_hand_made_paths_show_each_failure(scenario, problem):
    a = {k: uah_jax.assess(problem, jnp.asarray(f(scenario), jnp.float32))
         for k, f in PATHS.items()}
    assert int(a["through"].intrusions.sum()) > 0 and float(a["through"].closest.min()) < 0
    assert int(a["under"].collisions) > 0 and int(a["under"].yaw_violations) == 0
    assert int(a["yaw"].yaw_violations) > 0 and int(a["yaw"].collisions) == 0
    assert float(a["clear"].closest.min()) > 0


def test_vmap_and_padding(scenario):
    field = uah_jax.static_field(scenario, pad_to=6)
    p = uah_jax.make_problem(scenario, field=field, n_waypoints=N, segment_samples=M)
    Es = jnp.stack([jnp.asarray(f(scenario), jnp.float32) for f in PATHS.values()])
    batch = jax.vmap(uah_jax.assess, in_axes=(None, 0))(p, Es)
    assert batch.closest.shape == (4, 6) and batch.intrusions.shape == (4, 6)
    assert bool(jnp.all(jnp.isinf(batch.closest[:, 4:])))
    assert int(batch.intrusions[:, 4:].sum()) == 0
    for i, E in enumerate(Es):
        one = uah_jax.assess(p, E)
        assert bool(one.success) == bool(batch.success[i])
        np.testing.assert_array_equal(np.asarray(one.intrusions), np.asarray(batch.intrusions[i]))


def test_bad_shape_raises(problem):
    with pytest.raises(ValueError, match="`E` must have shape"):
        uah_jax.assess(problem, jnp.zeros(3))


def test_assess_many_is_assess_per_path_and_checks_its_input(scenario, problem):
    Es = jnp.stack([jnp.asarray(f(scenario), jnp.float32) for f in PATHS.values()])
    many = uah_jax.assess_many(problem, Es)
    for i, (name, E) in enumerate(zip(PATHS, Es)):
        r = ref_assess(scenario, E, N, M)
        assert (bool(many.feasible[i]), bool(many.clear[i])) == EXPECT[name]
        assert bool(many.success[i]) == all(EXPECT[name])
        np.testing.assert_array_equal(np.asarray(many.intrusions[i]), r["intrusions"])
        assert int(many.collisions[i]) == r["collisions"]
        one = uah_jax.assess(problem, E)
        np.testing.assert_allclose(float(many.cost[i]), float(one.cost), rtol=1e-6)
    with pytest.raises(ValueError, match=r"\[B, 24\]"):
        uah_jax.assess_many(problem, Es[0])
    with pytest.raises(ValueError, match=r"\[B, 24\]"):
        uah_jax.assess_many(problem, Es[:, :-1])
    with pytest.raises(TypeError, match="must be a Problem"):
        uah_jax.assess_many(scenario, Es)
