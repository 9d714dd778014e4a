"""The path cost against an independent NumPy computation and hand-worked cases."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from jax.test_util import check_grads
from reference import ref_terms, ref_total

import uah_jax
from uah_jax import Scenario, TerrainSpec, Threat, UAHParams

TERMS = ("f1", "f2", "f3", "g1", "g2", "g3")
_jit_terms = jax.jit(uah_jax.cost_terms)
_jit_cost = jax.jit(uah_jax.path_cost)


def _random_E(rng, problem, k):
    lo, hi = np.asarray(problem.lower), np.asarray(problem.upper)
    return lo + rng.uniform(size=(k, lo.size)) * (hi - lo)


@pytest.mark.parametrize("name", ["map1", "map2"])
@pytest.mark.parametrize("samples", [0, 4])
def test_terms_match_numpy_reference(presets, name, samples):
    s = presets[name]
    n = 8
    problem = uah_jax.make_problem(s, n_waypoints=n, segment_samples=samples)
    rng = np.random.default_rng(1)
    Es = _random_E(rng, problem, 12)
    # Low, terrain-hugging paths exercise collision, altitude and threat branches.
    Es[6:, n:] = rng.uniform(0, 400, size=(6, n))
    terms = jax.jit(jax.vmap(uah_jax.cost_terms, in_axes=(None, 0)))(problem, jnp.asarray(Es))
    totals = jax.jit(jax.vmap(uah_jax.path_cost, in_axes=(None, 0)))(problem, jnp.asarray(Es))
    for i, E in enumerate(Es):
        ref = ref_terms(s, E.astype(np.float32), n, samples)
        for t in TERMS:
            np.testing.assert_allclose(float(getattr(terms, t)[i]), ref[t], rtol=2e-4, atol=1e-3,
                                       err_msg=f"{name} path {i} term {t}")
        np.testing.assert_allclose(float(totals[i]), ref_total(s, ref), rtol=2e-4)


def _flat(start, target, threats=(), **uah):
    return Scenario(name="flat", bounds=(0.0, 100.0, 0.0, 100.0, 0.0, 1000.0), start=start,
                    target=target, cell_km=1.0, terrain=TerrainSpec(style="flat"),
                    threats=threats, uah=UAHParams(**uah))


def test_straight_level_path_over_flat_terrain():
    s = _flat((0.0, 50.0, 100.0), (100.0, 50.0, 100.0))
    p = uah_jax.make_problem(s, n_waypoints=4)
    t = _jit_terms(p, jnp.array([50.0] * 4 + [100.0] * 4))
    # f1 = 100 km; z - H_t - H_safe = 70 > H_con = 50, so each waypoint costs z - H_t = 100.
    assert float(t.f1) == pytest.approx(100.0, rel=1e-6)
    assert float(t.f3) == pytest.approx(400.0, rel=1e-6)
    assert float(t.f2) == 0.0 and float(t.g1) == 0.0 and float(t.g2) == 0.0
    assert float(t.g3) == 0.0
    w = s.cost
    assert float(uah_jax.path_cost(p, jnp.array([50.0] * 4 + [100.0] * 4))) == \
        pytest.approx(w.w1 * 100 + w.w3 * 400, rel=1e-6)


@pytest.mark.parametrize("kind,expected", [
    # waypoint exactly on the threat: d_b clamps to d_min = 0.5 km
    ("gun", 1000.0 * (1 + 1 / 0.5)),
    ("radar", 1000.0 + 1000.0 / (1 + 0.01 * 0.25)),
    ("missile", 1000.0 + 1000.0 * 10**4 / ((0.25 + 0.07**2) ** 2 + 10**4)),
])
def test_path_through_a_threat(kind, expected):
    s = _flat((0.0, 50.0, 100.0), (100.0, 50.0, 100.0),
              threats=(Threat(kind, 50.0, 50.0, radius_km=10.0),))
    p = uah_jax.make_problem(s, n_waypoints=1, segment_samples=0)
    t = _jit_terms(p, jnp.array([50.0, 70.0]))
    assert float(t.f2) == pytest.approx(expected, rel=1e-5)
    # Outside R_max: cv / d_b. Waypoint 20 km away from the threat.
    t = _jit_terms(p, jnp.array([70.0, 70.0]))
    assert float(t.f2) == pytest.approx(1000.0 / 20.0, rel=1e-5)
    # Finite gradients even exactly on the threat.
    g = jax.jit(jax.grad(uah_jax.smooth_path_cost, argnums=1))(p, jnp.array([50.0, 70.0]), 0.1)
    assert np.all(np.isfinite(np.asarray(g)))


@pytest.mark.parametrize("delta,violated", [(-1.0, False), (1.0, True)])
def test_yaw_limit_capped(delta, violated):
    # Turn at p1 between (10, y1) and (10, -y1) is 2 atan(y1 / 10); cap 60 degrees binds.
    half = math.radians((60.0 + delta) / 2)
    y1 = 50.0 + 10.0 * math.tan(half)
    s = _flat((40.0, 50.0, 100.0), (60.0, 50.0, 100.0))
    p = uah_jax.make_problem(s, n_waypoints=1, segment_samples=0)
    t = _jit_terms(p, jnp.array([y1, 100.0]))
    assert float(t.g1) == (1e4 if violated else 0.0)


@pytest.mark.parametrize("delta,violated", [(-1.0, False), (1.0, True)])
def test_yaw_limit_uncapped_formula(delta, violated):
    # max_turn_deg=None: phi_max = g n_max L / v^2 (eq. 32) with L the incoming segment.
    v = 1000 / 3.6
    dx = 1.0
    s = _flat((49.0, 50.0, 100.0), (51.0, 50.0, 100.0), speed_kmh=1000.0, max_turn_deg=None)
    p = uah_jax.make_problem(s, n_waypoints=1, segment_samples=0)

    # Solve for y1 with turn angle 2 atan(y/dx) = phi_max(L = hypot(dx, y)) +- delta deg.
    def gap(y):
        return 2 * math.atan(y / dx) - 9.81 * 2 * math.hypot(dx, y) * 1000 / v**2

    lo, hi = 1e-6, 10.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if gap(mid) < 0 else (lo, mid)
    y = 0.5 * (lo + hi)
    y_test = math.tan(math.atan(y / dx) + math.radians(delta) / 2) * dx
    t = _jit_terms(p, jnp.array([50.0 + y_test, 100.0]))
    assert float(t.g1) == (1e4 if violated else 0.0)


@pytest.mark.parametrize("dz,violated", [(-10.0, False), (10.0, True)])
def test_pitch_limit(dz, violated):
    # First segment: 1 km horizontal, climb tan(30 deg) km +- 10 m.
    s = _flat((0.0, 50.0, 100.0), (100.0, 50.0, 800.0))
    p = uah_jax.make_problem(s, n_waypoints=1, segment_samples=0)
    # Move plane 1 to x = 1 km by choosing n so that (T.x - S.x) / (n + 1) = 1 ... use n=99.
    p = uah_jax.make_problem(s, n_waypoints=99, segment_samples=0)
    climb = 1000.0 * math.tan(math.radians(30.0)) + dz
    z = np.linspace(100.0 + climb, 800.0, 100)[:99]  # gentle afterwards
    E = jnp.asarray(np.concatenate([np.full(99, 50.0), z]), jnp.float32)
    t = _jit_terms(p, E)
    assert float(t.g2) == (1e4 if violated else 0.0)


@pytest.mark.parametrize("z,collide,f3", [(29.9, True, 50.0), (30.1, False, 50.0),
                                          (80.0, False, 50.0), (80.2, False, 80.2)])
def test_altitude_and_collision_thresholds(z, collide, f3):
    # Flat terrain at 0 m, H_safe = 30 m, H_con = 50 m.
    s = _flat((0.0, 50.0, 100.0), (100.0, 50.0, 100.0))
    p = uah_jax.make_problem(s, n_waypoints=1, segment_samples=0)
    t = _jit_terms(p, jnp.array([50.0, z]))
    assert float(t.g3) == (1e4 if collide else 0.0)
    assert float(t.f3) == pytest.approx(f3, rel=1e-5)


def test_segment_samples_catch_a_mountain_between_waypoints():
    s = uah_jax.scenarios.map2()
    h = np.array(s.heights())
    h[:15], h[-15:], h[:, :15], h[:, -15:] = 0, 0, 0, 0  # highest peak away from the edges
    i, j = np.unravel_index(np.argmax(h), h.shape)
    assert h[i, j] > 400.0
    peak_x = j * s.cell_km
    # Two planes around the peak (n = 1 gives a single plane at the middle).
    n = 1
    sc = s.replace(start=(peak_x - 20.0, i * s.cell_km, 800.0),
                   target=(peak_x + 20.0, i * s.cell_km, 800.0))
    p0 = uah_jax.make_problem(sc, n_waypoints=n, segment_samples=0)
    p4 = uah_jax.make_problem(sc, n_waypoints=n, segment_samples=4)
    E = jnp.array([i * s.cell_km + 0.0, 100.0])  # dives to 100 m at the peak's x
    assert float(_jit_terms(p4, E).g3) > float(_jit_terms(p0, E).g3)


def test_smooth_converges_to_exact(presets):
    p = uah_jax.make_problem(presets["map1"])
    rng = np.random.default_rng(3)
    Es = jnp.asarray(_random_E(rng, p, 16), jnp.float32)
    exact = jax.jit(jax.vmap(uah_jax.path_cost, in_axes=(None, 0)))(p, Es)
    smooth = jax.jit(jax.vmap(uah_jax.smooth_path_cost, in_axes=(None, 0, None)))
    errs = [float(jnp.max(jnp.abs(smooth(p, Es, t) - exact) / exact))
            for t in (1e-1, 1e-2, 1e-3, 1e-5)]
    assert errs[-1] < 1e-4
    assert errs[0] > errs[-1]


def test_check_grads_smooth_cost(presets):
    p = uah_jax.make_problem(presets["map1"], n_waypoints=6)
    rng = np.random.default_rng(4)
    E = _random_E(rng, p, 1)[0]
    with jax.enable_x64(True):
        p64 = jax.tree_util.tree_map(
            lambda a: a.astype(jnp.float64) if jnp.issubdtype(a.dtype, jnp.floating) else a, p)
        f = jax.jit(lambda e: uah_jax.smooth_path_cost(p64, e, 1.0))
        check_grads(f, (jnp.asarray(E),),
                    order=1, modes=("rev", "fwd"), eps=1e-4, atol=1e-3, rtol=1e-3)


def test_jit_vmap_grad_and_degenerate_paths(presets):
    s = presets["map1"]
    p = uah_jax.make_problem(s)
    n = p.n_waypoints
    lo, hi = np.asarray(p.lower), np.asarray(p.upper)
    on_threat = np.concatenate([np.full(n, s.threats[0].y), np.full(n, 500.0)])
    flat_line = np.concatenate([np.full(n, 100.0), np.full(n, 300.0)])  # dz = 0 everywhere
    Es = jnp.asarray(np.stack([lo, hi, on_threat, flat_line, 0.5 * (lo + hi)]), jnp.float32)
    vals = jax.jit(jax.vmap(uah_jax.path_cost, in_axes=(None, 0)))(p, Es)
    grads = jax.jit(jax.vmap(jax.grad(uah_jax.smooth_path_cost, argnums=1),
                             in_axes=(None, 0, None)))(p, Es, 0.1)
    assert np.all(np.isfinite(np.asarray(vals)))
    assert np.all(np.isfinite(np.asarray(grads)))
    loop = [float(_jit_cost(p, e)) for e in Es]
    np.testing.assert_allclose(np.asarray(vals), loop, rtol=1e-5)


def test_decode(presets):
    s = presets["map1"]
    p = uah_jax.make_problem(s, n_waypoints=3)
    wp = np.asarray(uah_jax.decode(p, jnp.array([1.0, 2.0, 3.0, 10.0, 20.0, 30.0])))
    assert wp.shape == (5, 3)
    np.testing.assert_allclose(wp[0], s.start, rtol=1e-6)
    np.testing.assert_allclose(wp[-1], s.target, rtol=1e-6)
    np.testing.assert_allclose(wp[1:4, 0], 16 + np.arange(1, 4) * (200 - 16) / 4, rtol=1e-6)
    np.testing.assert_allclose(wp[1:4, 1:], [[1, 10], [2, 20], [3, 30]])
    with pytest.raises(ValueError, match=r"`E` must have shape \(6,\)"):
        uah_jax.decode(p, jnp.zeros(5))


def test_make_problem_errors(presets):
    s = presets["map1"]
    with pytest.raises(ValueError, match=r"`n_waypoints` \(=0\) must be >= 1"):
        uah_jax.make_problem(s, n_waypoints=0)
    with pytest.raises(ValueError, match=r"`segment_samples` \(=-1\)"):
        uah_jax.make_problem(s, segment_samples=-1)
    with pytest.raises(ValueError, match=r"unknown cost option\(s\) \['w9'\]"):
        uah_jax.make_problem(s, w9=1.0)
    with pytest.raises(ValueError, match=r"`kappa2` \(=-1.0\) must be > 0"):
        uah_jax.make_problem(s, kappa2=-1.0)
    # Map 1 runs within 45 degrees of +x, so "auto" keeps the paper's x-planes (also for
    # a replan from a point below T); the st frame plans from there (docs/model.md §2.2).
    with pytest.raises(ValueError, match="must differ from the target in x for planes='x'"):
        uah_jax.make_problem(s, start=(200.0, 10.0, 100.0))
    north = uah_jax.make_problem(s, n_waypoints=3, start=(200.0, 10.0, 100.0), planes="st")
    wp = np.asarray(uah_jax.decode(north, uah_jax.straight_line(north)))
    np.testing.assert_allclose(wp[:, 0], 200.0, atol=1e-4)
    np.testing.assert_allclose(wp[:, 1], [10.0, 57.5, 105.0, 152.5, 200.0], rtol=1e-6)
    p = uah_jax.make_problem(s, w2=2.0, max_turn_deg=None, kappa2=2.0)
    assert float(p.weights[1]) == 2.0 and float(p.max_turn_rad) == pytest.approx(math.pi)
    # Integer exponent kappa2 = 2 against the reference.
    E = _random_E(np.random.default_rng(5), p, 1)[0]
    s2 = s.replace(cost=s.cost.__class__(**{**s.cost.__dict__, "w2": 2.0, "kappa2": 2.0}),
                   uah=s.uah.__class__(**{**s.uah.__dict__, "max_turn_deg": None}))
    ref = ref_terms(s2, E.astype(np.float32), 20, 4)
    np.testing.assert_allclose(float(_jit_terms(p, E).f2), ref["f2"], rtol=2e-4)


_box = st.floats(0.0, 1.0, allow_nan=False, width=32)


@pytest.fixture(scope="module")
def map1_problem(presets):
    return uah_jax.make_problem(presets["map1"], n_waypoints=6)


@settings(max_examples=40, deadline=None)
@given(st.lists(_box, min_size=12, max_size=12))
def test_terms_nonnegative_finite_and_f1_bound(map1_problem, u):
    p = map1_problem
    lo, hi = np.asarray(p.lower), np.asarray(p.upper)
    E = jnp.asarray(lo + np.asarray(u) * (hi - lo), jnp.float32)
    t = _jit_terms(p, E)
    for name in TERMS:
        v = float(getattr(t, name))
        assert np.isfinite(v) and v >= 0, name
    S, T = np.asarray(p.start, np.float64), np.asarray(p.target, np.float64)
    straight = math.sqrt((T[0] - S[0]) ** 2 + (T[1] - S[1]) ** 2 + ((T[2] - S[2]) / 1e3) ** 2)
    assert float(t.f1) >= straight * (1 - 1e-6)




@settings(max_examples=15, deadline=None)
@given(st.floats(-500, 500), st.floats(-500, 500), st.lists(_box, min_size=12, max_size=12))
def test_f1_invariant_under_translation(presets, dx, dy, u):
    s = presets["map1"]
    b = s.bounds
    moved = s.replace(
        bounds=(b[0] + dx, b[1] + dx, b[2] + dy, b[3] + dy, b[4], b[5]),
        start=(s.start[0] + dx, s.start[1] + dy, s.start[2]),
        target=(s.target[0] + dx, s.target[1] + dy, s.target[2]),
        threats=tuple(t.__class__(**{**t.__dict__, "x": t.x + dx, "y": t.y + dy})
                      for t in s.threats))
    p0 = uah_jax.make_problem(s, n_waypoints=6)
    p1 = uah_jax.make_problem(moved, n_waypoints=6)
    lo, hi = np.asarray(p0.lower), np.asarray(p0.upper)
    E0 = lo + np.asarray(u) * (hi - lo)
    E1 = E0.copy()
    E1[:6] += dy
    f0 = float(_jit_terms(p0, jnp.asarray(E0, jnp.float32)).f1)
    f1 = float(_jit_terms(p1, jnp.asarray(E1, jnp.float32)).f1)
    assert f1 == pytest.approx(f0, rel=1e-4)


def test_padding_threats_changes_nothing_and_new_data_does_not_recompile(presets):
    s = presets["map1"]
    p = uah_jax.make_problem(s)
    padded = uah_jax.make_problem(s, field=uah_jax.static_field(s, pad_to=6))
    E = jnp.asarray(_random_E(np.random.default_rng(7), p, 4), jnp.float32)
    traces = []

    def f(problem, E):
        traces.append(1)
        return jax.vmap(uah_jax.path_cost, in_axes=(None, 0))(problem, E)

    jf = jax.jit(f)
    base = jf(p, E)
    # New data of the same shapes (another start point and time, other weights): no retrace.
    moved = uah_jax.make_problem(s, start=(30.0, 40.0, 300.0), t0=0.25, w2=3.0)
    jf(moved, E)
    assert len(traces) == 1
    np.testing.assert_allclose(np.asarray(jax.jit(f)(padded, E)), np.asarray(base), rtol=1e-6)
    with pytest.raises(ValueError, match=r"`pad_to` \(=2\) must be >= the number of threats"):
        uah_jax.static_field(s, pad_to=2)


# -- behaviours pinned by mutation testing ---------------------------------------------


def test_missile_d_o_is_three_dimensional():
    """Catches eq. 26's d_o computed from the horizontal distance only (no height gap)."""
    # R = 1 km, waypoint 0.8 km from the threat horizontally and 800 m above the flat
    # (0 m) ground: d_o^2 = 0.8^2 + 0.8^2, comparable to d_b^2, so the height gap matters.
    s = _flat((0.0, 50.0, 100.0), (100.0, 50.0, 100.0),
              threats=(Threat("missile", 50.0, 50.8, radius_km=1.0),))
    p = uah_jax.make_problem(s, n_waypoints=1, segment_samples=0)
    E = np.array([50.0, 800.0], np.float32)
    do4 = (0.8**2 + 0.8**2) ** 2
    expected = 1000.0 + 1000.0 * 1.0 / (do4 + 1.0)  # 1379.0; horizontal d_o would give 1709.4
    got = float(_jit_terms(p, jnp.asarray(E)).f2)
    assert got == pytest.approx(expected, rel=1e-5)
    assert got == pytest.approx(ref_terms(s, E, 1, 0)["f2"], rel=1e-5)


@pytest.mark.parametrize("start_y,target_y,violated", [
    # Incoming (1, 1) km: L_in = sqrt(2) km -> phi_max 52.7 deg > the 45 deg turn (ok);
    # the outgoing (1, 0) km segment would allow only 37.3 deg.
    (49.0, 50.0, False),
    # Incoming (1, 0) km: phi_max 37.3 deg < 45 deg (violated); outgoing would allow 52.7.
    (50.0, 51.0, True),
])
def test_yaw_limit_uses_the_incoming_segment_length(start_y, target_y, violated):
    """Catches eq. 32's phi_max computed from the outgoing instead of the incoming segment."""
    s = _flat((49.0, start_y, 100.0), (51.0, target_y, 100.0), speed_kmh=625.0,
              max_turn_deg=None)
    p = uah_jax.make_problem(s, n_waypoints=1, segment_samples=0)
    coef = 9.81 * 2.0 / (625.0 / 3.6) ** 2 * 1000.0  # rad per km of incoming length
    assert coef * 1.0 < math.radians(45.0) < coef * math.sqrt(2.0)
    E = np.array([50.0, 100.0], np.float32)
    g1 = float(_jit_terms(p, jnp.asarray(E)).g1)
    assert g1 == (1e4 if violated else 0.0)
    assert g1 == ref_terms(s, E, 1, 0)["g1"]


def test_path_objective_adapters_match_the_numpy_reference(presets):
    """Catches an adapter (objective(x, data) order) that drifts from eq. 19 as written."""
    s = presets["map1"]
    p = uah_jax.make_problem(s, n_waypoints=6)
    E = _random_E(np.random.default_rng(11), p, 3).astype(np.float32)
    E[1, 6:] = 150.0  # low: collision and altitude branches
    for e in E:
        ref = ref_total(s, ref_terms(s, e, 6, 4))
        got = float(jax.jit(uah_jax.path_objective)(jnp.asarray(e), p))
        assert got == pytest.approx(ref, rel=2e-4)
        smooth = float(jax.jit(uah_jax.smooth_path_objective)(jnp.asarray(e), p, 1e-6))
        assert smooth == pytest.approx(ref, rel=2e-4)


@pytest.mark.parametrize("dz,violated", [(-10.0, False), (10.0, True)])
def test_pitch_limit_applies_to_descents(dz, violated):
    """Catches eq. 34's |alpha_k| compared without the absolute value (dives pass)."""
    s = _flat((0.0, 50.0, 800.0), (100.0, 50.0, 100.0))
    p = uah_jax.make_problem(s, n_waypoints=99, segment_samples=0)  # planes 1 km apart
    drop = 1000.0 * math.tan(math.radians(30.0)) + dz
    z = np.linspace(800.0 - drop, 100.0, 100)[:99]  # gentle afterwards
    E = np.concatenate([np.full(99, 50.0), z]).astype(np.float32)
    g2 = float(_jit_terms(p, jnp.asarray(E)).g2)
    assert g2 == (1e4 if violated else 0.0)
    assert g2 == ref_terms(s, E, 99, 0)["g2"]
