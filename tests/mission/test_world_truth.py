"""True worlds that move differently from the forecast's model (``mission/world.py``'s
:class:`Truth`; ``docs/model.md`` §7): faster threats, more or less persistent headings
(eqs. 2–3) and threats that turn toward the helicopter instead of eq. 12's roulette.

Every departure is checked against an independent computation: hand-worked positions
(eq. 16), eq. 2's turn probabilities × the factor against binomial frequencies, the
pursued heading against a NumPy bearing computation; and the model's ``Truth()`` (and
``truth=None``) against today's code path, ``motion.step_with_uniform`` called directly
on Map 1, bit for bit.
"""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uah_jax.mission import world as W
from uah_jax.scenario import MotionTable, Scenario, TerrainSpec, Threat
from uah_jax.terrain import Terrain
from uah_jax.threats import motion
from uah_jax.threats.forecast.inputs import default_horizon

DT = 1.0 / 60.0
TABLE = MotionTable()
GUN = TABLE["gun"]  # c1 0.6, tau1 0.6, zeta 0.6, v_mean 35 km/h


def flat(threats):
    """A 60 × 60 km flat map (slope 0 everywhere: no blocking, Pi_t = zeta)."""
    return Scenario(name="flat", bounds=(0.0, 60.0, 0.0, 60.0, 0.0, 1000.0),
                    start=(2.0, 30.0, 300.0), target=(58.0, 30.0, 300.0), cell_km=1.0,
                    terrain=TerrainSpec(style="flat"), threats=threats)


ONE_GUN = flat((Threat("gun", 30.0, 30.0, heading_deg=0.0),))


@pytest.fixture(scope="module")
def m1(map1):
    """Map 1's true-world inputs: params, initial states, terrain."""
    params = W.world_params(map1, dt_h=DT, t_total=default_horizon(map1))
    return map1, params, motion.initial_states(map1), map1.terrain_model()


@jax.jit
def old_step(wk, m, state, params, terrain, t):
    """Today's world step, written out (and compiled, as it was): eq. 12's uniforms from
    ``fold_in(wk, m)``."""
    u = jax.random.uniform(jax.random.fold_in(wk, m), (state.x.shape[0],), jnp.float32)
    return jax.vmap(motion.step_with_uniform, in_axes=(0, 0, 0, None, None))(
        u, state, params, terrain, t)[0]


def assert_states_equal(a, b):
    for fa, fb in zip(a, b):
        np.testing.assert_array_equal(np.asarray(fa), np.asarray(fb))


def many(state, n):
    return jax.tree.map(lambda a: jnp.broadcast_to(a, (n,) + a.shape), state)


# --- the model's truth is today's world, bit for bit -------------------------------------


@pytest.mark.parametrize("truth", [None, W.Truth(), "model", {}])
def test_model_truth_is_todays_world_step(m1, truth):
    """Catches the turn-factor or pursuit path changing the model's arithmetic."""
    sc, params, init, terrain = m1
    assert_states_equal(W.true_initial_states(sc, truth), init)
    p = W.world_params(sc, dt_h=DT, t_total=default_horizon(sc), truth=truth)
    assert_states_equal(p, params)
    wk = jax.random.key(11)
    new = old = init
    for m in range(25):
        t = jnp.asarray(m, jnp.float32) * DT
        new = W.world_step(wk, m, new, p, terrain, t, truth, jnp.array([20.0, 40.0]))
        old = old_step(wk, m, old, params, terrain, t)
        assert_states_equal(new, old)
    assert not np.array_equal(np.asarray(new.x), np.asarray(init.x))  # threats moved


@pytest.mark.parametrize("truth", [None, W.Truth()])
def test_model_truth_is_todays_world_tracks(m1, truth):
    sc, params, init, terrain = m1
    keys = jax.random.split(jax.random.key(5), 2)
    xy = np.asarray(W.world_tracks(keys, init, params, terrain, n_steps=20, truth=truth))
    for b in range(2):
        s = init
        for m in range(20):
            s = old_step(keys[b], m, s, params, terrain, jnp.asarray(m, jnp.float32) * DT)
            np.testing.assert_array_equal(xy[b, :, m + 1, 0], np.asarray(s.x))
            np.testing.assert_array_equal(xy[b, :, m + 1, 1], np.asarray(s.y))


def test_step_keywords_at_their_neutral_values_change_nothing(m1):
    """``turn_factor=1`` and a point never chased give step_with_uniform's own output
    (states and info) on Map 1's terrain, for many random states."""
    sc, params, init, terrain = m1
    n = 512
    ks = jax.random.split(jax.random.key(2), 5)
    p0 = jax.tree.map(lambda a: a[0], params)
    st = motion.ThreatState(jax.random.uniform(ks[0], (n,), minval=5.0, maxval=75.0),
                            jax.random.uniform(ks[1], (n,), minval=5.0, maxval=75.0),
                            jax.random.randint(ks[2], (n,), 0, 8),
                            jax.random.uniform(ks[3], (n,), minval=0.0, maxval=50.0))
    u = jax.random.uniform(ks[4], (n,))
    ref = jax.vmap(motion.step_with_uniform, in_axes=(0, 0, None, None, None))(
        u, st, p0, terrain, 0.1)
    bent = jax.vmap(lambda u_, s_: motion.step_with_uniform(
        u_, s_, p0, terrain, 0.1, turn_factor=jnp.float32(1.0),
        toward=jnp.array([40.0, 40.0]), chase=jnp.bool_(False)))(u, st)
    assert_states_equal(ref[0], bent[0])
    assert_states_equal(ref[1], bent[1])


# --- speed_factor --------------------------------------------------------------------------


def test_faster_truth_advances_by_factor_v_dt():
    """Hand-worked eq. 16: a gun at v_mean heading east keeps its heading (turn_factor 0)
    and, at 1.5 × v_mean against a mean of 1.5 × v_mean, its speed: x = 30 + m 1.5 v dt."""
    truth = W.Truth(speed_factor=1.5, turn_factor=0.0)
    p = W.world_params(ONE_GUN, dt_h=DT, t_total=1.0, truth=truth)
    s = W.true_initial_states(ONE_GUN, truth)
    assert float(p.mean_speed[0]) == pytest.approx(1.5 * 35.0)
    assert float(s.speed[0]) == pytest.approx(1.5 * 35.0)
    for m in range(1, 13):
        s = W.world_step(jax.random.key(m), m - 1, s, p, ONE_GUN.terrain_model(),
                         (m - 1) * DT, truth)
        assert float(s.x[0]) == pytest.approx(30.0 + m * 52.5 / 60.0, abs=1e-4)
        assert float(s.y[0]) == pytest.approx(30.0, abs=1e-6)
        assert int(s.heading[0]) == 0


def test_speed_factor_scales_given_speeds_and_leaves_static_threats():
    sc = flat((Threat("radar", 10.0, 10.0, speed_kmh=12.0),
               Threat("gun", 20.0, 20.0, speed_kmh=0.0)))
    s = W.true_initial_states(sc, W.Truth(speed_factor=2.0))
    np.testing.assert_allclose(np.asarray(s.speed), [24.0, 0.0])
    p = W.world_params(sc, dt_h=DT, t_total=1.0, truth="faster")
    np.testing.assert_allclose(np.asarray(p.mean_speed), [25.0 * 1.5, 35.0 * 1.5])
    np.testing.assert_array_equal(np.asarray(p.mobile), [True, False])


# --- turn_factor ---------------------------------------------------------------------------


def one_step_turns(truth, n, uah=None, seed=0):
    """The turn k of one step of ONE_GUN in ``n`` worlds (from the heading change)."""
    p = W.world_params(ONE_GUN, dt_h=DT, t_total=1.0, truth=truth)
    init = W.true_initial_states(ONE_GUN, truth)
    keys = jax.random.split(jax.random.key(seed), n)
    if uah is None:
        f = jax.vmap(functools.partial(W.world_step, truth=truth),
                     in_axes=(0, None, None, None, None, None))
        new = f(keys, 0, init, p, ONE_GUN.terrain_model(), 0.0)
    else:
        f = jax.vmap(lambda k_, xy: W.world_step(k_, 0, init, p, ONE_GUN.terrain_model(),
                                                 0.0, truth, xy))
        new = f(keys, jnp.broadcast_to(jnp.asarray(uah, jnp.float32), (n, 2)))
    h = np.asarray(new.heading)[:, 0]
    return (h + 2) % 8 - 2, keys  # heading 0 -> k in -2..2


def test_turn_factor_zero_never_turns_on_flat_ground():
    """Away from the edges: one step in 4000 worlds, always straight."""
    k, _ = one_step_turns(W.Truth(turn_factor=0.0), 4000)
    assert np.all(k == 0)
    k1, _ = one_step_turns(None, 4000)
    assert np.mean(k1 != 0) > 0.7  # the model turns on ~78 % of steps


def test_turn_factor_zero_only_bounces_at_the_edges():
    """Random states over a flat map near its edges, 40 steps: a heading only ever
    changes by 180° on a step that stayed in place (eq. 16's map-edge rule)."""
    n = 64
    p0 = jax.tree.map(lambda a: a[0], W.world_params(ONE_GUN, dt_h=0.1, t_total=1.0))
    terrain = ONE_GUN.terrain_model()
    ks = jax.random.split(jax.random.key(7), 3)
    st = motion.ThreatState(jax.random.uniform(ks[0], (n,), maxval=60.0),
                            jax.random.uniform(ks[1], (n,), maxval=60.0),
                            jax.random.randint(ks[2], (n,), 0, 8), jnp.full((n,), 35.0))
    stepf = jax.jit(jax.vmap(lambda u, s: motion.step_with_uniform(
        u, s, p0, terrain, 0.0, turn_factor=0.0), in_axes=(0, 0)))
    bounces = 0
    for m in range(40):
        u = jax.random.uniform(jax.random.key(100 + m), (n,))
        new, info = stepf(u, st)
        dh = (np.asarray(new.heading) - np.asarray(st.heading)) % 8
        moved = np.hypot(np.asarray(new.x - st.x), np.asarray(new.y - st.y))
        b = np.asarray(info.bounced)
        assert np.all(np.asarray(info.turn) == 0)
        assert np.all(dh[~b] == 0) and np.all(dh[b] == 4) and np.all(moved[b] == 0)
        bounces += b.sum()
        st = new
    assert bounces > 10  # the edges were reached


@pytest.mark.parametrize("factor", [0.5, 1.2, 3.0])
def test_turn_frequencies_follow_eq2_times_the_factor(factor):
    """On flat ground p = c1 tau1 zeta (eqs. 3, 10) for a gun at v_mean; the turn
    probability q = 1 - p becomes min(factor q, 1), split by eq. 2 into q/6, q/3, 1 - q,
    q/3, q/6. 20000 worlds, 5-sigma binomial bounds."""
    n = 20000
    q = min(factor * (1.0 - GUN.c1 * GUN.tau1 * GUN.zeta), 1.0)
    expect = {-2: q / 6, -1: q / 3, 0: 1 - q, 1: q / 3, 2: q / 6}
    k, _ = one_step_turns(W.Truth(turn_factor=factor), n)
    for turn, pr in expect.items():
        freq = np.mean(k == turn)
        assert abs(freq - pr) <= 5 * math.sqrt(max(pr * (1 - pr), 1e-12) / n) + 1e-12, turn


# --- pursue --------------------------------------------------------------------------------


def closest_heading_np(x, y, h, ux, uy):
    """NumPy: the candidate heading h + k (k in -2..2) nearest in angle to the bearing to
    (ux, uy); also the gap to the runner-up (rad) to skip near-ties."""
    bearing = np.arctan2(uy - y, ux - x)[:, None]
    cand = (h[:, None] + np.arange(-2, 3)[None]) % 8
    diff = np.abs(np.angle(np.exp(1j * (cand * np.pi / 4 - bearing))))
    order = np.sort(diff, axis=1)
    return cand[np.arange(len(h)), np.argmin(diff, axis=1)], order[:, 1] - order[:, 0]


def test_full_pursuit_takes_the_candidate_closest_to_the_bearing():
    """pursue=1 on flat ground, 3000 random threats and helicopters, vmapped over
    (world_key, state, uah_xy): the new heading is NumPy's nearest candidate and the
    threat moved v dt along it (eq. 16)."""
    n = 3000
    truth = W.Truth(pursue=1.0)
    p = W.world_params(ONE_GUN, dt_h=DT, t_total=1.0, truth=truth)
    rng = np.random.default_rng(3)
    x, y = rng.uniform(5, 55, n), rng.uniform(5, 55, n)
    h = rng.integers(0, 8, n)
    v = rng.uniform(5, 60, n)
    uah = rng.uniform(0, 60, (n, 2))
    f32 = np.float32
    st = motion.ThreatState(jnp.asarray(x[:, None], f32), jnp.asarray(y[:, None], f32),
                            jnp.asarray(h[:, None], jnp.int32), jnp.asarray(v[:, None], f32))
    terrain = ONE_GUN.terrain_model()
    f = jax.vmap(lambda k_, s_, xy: W.world_step(k_, 0, s_, p, terrain, 0.0, truth, xy))
    new = f(jax.random.split(jax.random.key(1), n), st, jnp.asarray(uah, f32))
    # Rebuild the inputs from their float32 values, as the step saw them.
    xs, ys = np.asarray(st.x)[:, 0].astype(float), np.asarray(st.y)[:, 0].astype(float)
    ux, uy = uah.astype(f32).astype(float).T
    want, gap = closest_heading_np(xs, ys, h, ux, uy)
    got = np.asarray(new.heading)[:, 0]
    ok = gap > 1e-4
    assert ok.mean() > 0.99
    np.testing.assert_array_equal(got[ok], want[ok])
    ang = got * np.pi / 4
    vs = np.asarray(st.speed)[:, 0]
    np.testing.assert_allclose(np.asarray(new.x)[:, 0], xs + vs * np.cos(ang) * DT, atol=1e-4)
    np.testing.assert_allclose(np.asarray(new.y)[:, 0], ys + vs * np.sin(ang) * DT, atol=1e-4)


def test_half_pursuit_pursues_half_the_steps_and_keeps_the_roulette():
    """pursue=0.5 with turn_factor=0 and the helicopter due north of an east-bound gun: the
    roulette goes straight, pursuit turns +90°. The pursuing worlds are ~half, exactly
    those whose stream ``fold_in(fold_in(key, 0), 2)`` is below 0.5; with the default
    turn_factor the others take the model's step (the roulette's uniforms unchanged)."""
    n = 8000
    k, keys = one_step_turns(W.Truth(turn_factor=0.0, pursue=0.5), n, uah=(30.0, 45.0))
    assert set(np.unique(k)) <= {0, 2}
    frac = np.mean(k == 2)
    assert abs(frac - 0.5) <= 5 * math.sqrt(0.25 / n)
    u2 = jax.vmap(lambda kk: jax.random.uniform(
        jax.random.fold_in(jax.random.fold_in(kk, 0), 2), (1,)))(keys)[:, 0]
    np.testing.assert_array_equal(k == 2, np.asarray(u2) < 0.5)
    km, _ = one_step_turns(W.Truth(pursue=0.5), n, uah=(30.0, 45.0))
    k0, _ = one_step_turns(None, n)
    chased = np.asarray(u2) < 0.5
    np.testing.assert_array_equal(km[~chased], k0[~chased])
    assert np.all(km[chased] == 2)


def test_pursuit_skips_blocked_candidates_and_stays_when_all_are_blocked():
    """700 m per km along y: a radar heading east has its ±90° candidates blocked (35° >
    30°); with the helicopter due north it takes +45° instead. On a plane rising 2000 m/km
    in x and 1000 m/km in y every candidate is blocked: it stays, as the model says."""
    prm = motion.step_params(TABLE["radar"], 1, dt=0.1, t_total=1.0)
    f = jnp.float32
    st = motion.ThreatState(f(20.0), f(20.0), jnp.int32(0), f(20.0))
    yy, xx = np.mgrid[:41, :41].astype(np.float32)
    ridge = Terrain.from_array(500.0 + 700.0 * (yy - 20.0), 1.0)
    new, info = motion.step_with_uniform(f(0.5), st, prm, ridge, 0.0,
                                         toward=jnp.array([20.0, 35.0]))
    assert int(info.turn) == 1 and int(new.heading) == 1
    assert float(new.x) == pytest.approx(20.0 + 2.0 * math.sqrt(0.5), abs=1e-5)
    steep = Terrain.from_array(2000.0 * xx + 1000.0 * yy, 1.0)
    new, info = motion.step_with_uniform(f(0.5), st, prm, steep, 0.0,
                                         toward=jnp.array([20.0, 35.0]))
    assert np.all(np.asarray(info.probs) == 0)
    assert_states_equal(new, st)


# --- world_tracks, vmap, sweeps ------------------------------------------------------------


def test_world_tracks_with_a_truth_equals_a_loop_of_world_steps(m1):
    sc, _, _, terrain = m1
    truth = W.Truth(speed_factor=1.3, turn_factor=0.4, pursue=0.6)
    p = W.world_params(sc, dt_h=DT, t_total=default_horizon(sc), truth=truth)
    init = W.true_initial_states(sc, truth)
    n = 24
    uah = jnp.stack([jnp.linspace(10.0, 60.0, n), jnp.linspace(20.0, 50.0, n)], axis=-1)
    keys = jax.random.split(jax.random.key(9), 3)
    xy = np.asarray(W.world_tracks(keys, init, p, terrain, n_steps=n, truth=truth,
                                   uah_xy=uah))
    model = np.asarray(W.world_tracks(keys, motion.initial_states(sc), m1[1], terrain,
                                      n_steps=n))
    assert np.abs(xy - model).max() > 1.0  # the truth changed the worlds
    for b in range(3):
        s = init
        for m in range(n):
            s = W.world_step(keys[b], m, s, p, terrain, jnp.asarray(m, jnp.float32) * DT,
                             truth, uah[m])
            np.testing.assert_allclose(xy[b, :, m + 1, 0], np.asarray(s.x), atol=1e-5)
            np.testing.assert_allclose(xy[b, :, m + 1, 1], np.asarray(s.y), atol=1e-5)


def test_vmapped_world_step_equals_a_loop(m1):
    sc, params, init, terrain = m1
    truth = W.Truth(turn_factor=2.0, pursue=0.7)
    keys = jax.random.split(jax.random.key(4), 4)
    uah = jnp.array([[10.0, 10.0], [70.0, 20.0], [40.0, 70.0], [5.0, 60.0]])
    f = jax.vmap(lambda k_, s_, xy: W.world_step(k_, 3, s_, params, terrain, 0.05, truth,
                                                 xy))
    got = f(keys, many(init, 4), uah)
    for b in range(4):
        one = W.world_step(keys[b], 3, init, params, terrain, 0.05, truth, uah[b])
        assert_states_equal(jax.tree.map(lambda a, i=b: a[i], got), one)


def test_a_truth_sweep_compiles_once_and_needs_no_uah_without_pursuit():
    p = W.world_params(ONE_GUN, dt_h=DT, t_total=1.0)
    init = W.true_initial_states(ONE_GUN)
    keys = jax.random.split(jax.random.key(0), 2)
    terrain = ONE_GUN.terrain_model()
    W.world_tracks(keys, init, p, terrain, n_steps=7, truth=W.Truth(turn_factor=0.5))
    n0 = W.world_tracks._cache_size()
    out = [np.asarray(W.world_tracks(keys, init, p, terrain, n_steps=7,
                                     truth=W.Truth(turn_factor=f))) for f in (0.0, 3.0)]
    assert W.world_tracks._cache_size() == n0
    assert not np.array_equal(out[0], out[1])
    # turn_factor 0: a straight line east at 35 km/h (eq. 16 by hand).
    east = 30.0 + np.arange(8) * 35.0 * DT
    np.testing.assert_allclose(out[0][:, 0, :, 0], np.tile(east, (2, 1)), atol=1e-4)


def test_world_tracks_vmap_over_a_traced_truth_equals_a_loop():
    """A Truth's fields may be traced: ``vmap`` over turn_factor gives each value's worlds."""
    p = W.world_params(ONE_GUN, dt_h=DT, t_total=1.0)
    init = W.true_initial_states(ONE_GUN)
    keys = jax.random.split(jax.random.key(8), 3)
    terrain = ONE_GUN.terrain_model()
    factors = jnp.array([0.0, 0.7, 2.5])
    got = jax.vmap(lambda f: W.world_tracks(keys, init, p, terrain, n_steps=6,
                                            truth=W.Truth(turn_factor=f)))(factors)
    for i, f in enumerate([0.0, 0.7, 2.5]):
        one = W.world_tracks(keys, init, p, terrain, n_steps=6, truth=W.Truth(turn_factor=f))
        np.testing.assert_allclose(np.asarray(got[i]), np.asarray(one), atol=1e-5)


# --- validation ----------------------------------------------------------------------------


def test_truth_of_names_dicts_and_none():
    assert W.truth_of(None) == W.Truth()
    assert W.truth_of("persistent") == W.Truth(turn_factor=0.25)
    assert W.truth_of({"pursue": 0.3}) == W.Truth(pursue=0.3)
    assert set(W.TRUTHS) == {"model", "faster", "persistent", "pursuit"}


@pytest.mark.parametrize("spec, match", [
    ("sideways", r"`truth` \(='sideways'\) must be one of \['model', 'faster'"),
    ({"speed": 2.0}, r"unknown Truth field\(s\) \['speed'\].*'speed_factor'"),
    ({"speed_factor": 0.0}, r"`truth.speed_factor` \(=0.0\) must be > 0"),
    ({"speed_factor": -1.0}, r"speed_factor"),
    ({"turn_factor": -0.1}, r"`truth.turn_factor` \(=-0.1\) must be >= 0"),
    ({"turn_factor": float("nan")}, r"turn_factor.*finite"),
    ({"pursue": 1.5}, r"`truth.pursue` \(=1.5\) must be <= 1"),
    ({"pursue": -0.5}, r"`truth.pursue` \(=-0.5\) must be >= 0"),
    (W.Truth(pursue="a lot"), r"truth.pursue"),
    (3, r"`truth` \(=3\) must be a name"),
])
def test_bad_truths_name_the_field(spec, match):
    with pytest.raises(ValueError, match=match):
        W.truth_of(spec)


def test_pursuit_needs_the_helicopter():
    p = W.world_params(ONE_GUN, dt_h=DT, t_total=1.0)
    init = W.true_initial_states(ONE_GUN)
    terrain = ONE_GUN.terrain_model()
    k = jax.random.key(0)
    with pytest.raises(ValueError, match="`uah_xy` is required"):
        W.world_step(k, 0, init, p, terrain, 0.0, "pursuit")
    with pytest.raises(ValueError, match=r"`uah_xy` must have shape \(2,\)"):
        W.world_step(k, 0, init, p, terrain, 0.0, "pursuit", jnp.zeros(3))
    with pytest.raises(ValueError, match="`uah_xy` is required"):
        W.world_tracks(k[None], init, p, terrain, n_steps=4, truth="pursuit")
    with pytest.raises(ValueError, match=r"`uah_xy` must have shape \(4, 2\)"):
        W.world_tracks(k[None], init, p, terrain, n_steps=4, truth="pursuit",
                       uah_xy=jnp.zeros((5, 2)))
    with pytest.raises(ValueError, match="speed_factor"):
        W.world_params(ONE_GUN, dt_h=DT, t_total=1.0, truth={"speed_factor": 0})
