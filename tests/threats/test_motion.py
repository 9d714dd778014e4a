"""The ground-threat motion model (eqs. 2–16; docs/model.md) against the equations.

Frequencies are compared with binomial tolerances: |f - p| <= 5 sqrt(p (1 - p) / N).
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uah_jax.scenario import MotionTable
from uah_jax.terrain import Terrain
from uah_jax.threats import motion

TABLE = MotionTable()
N = 20000
DT = 1.0 / 30.0


def plane(ax=0.0, ay=0.0, n=41, cell=1.0):
    """Terrain h = 500 + ax * x + ay * y (m, x/y in km), centred at (20, 20) km."""
    y, x = np.mgrid[:n, :n] * cell
    return Terrain.from_array(500.0 + ax * (x - 20) + ay * (y - 20), cell)


def state(x=20.0, y=20.0, heading=0, speed=25.0):
    f = jnp.float32
    return motion.ThreatState(f(x), f(y), jnp.int32(heading), f(speed))


_DRAW = jax.jit(jax.vmap(motion.step, in_axes=(0, None, None, None, None)))


def draws(key, st, prm, terrain, n=N, t=0.0):
    return _DRAW(jax.random.split(key, n), st, prm, terrain, jnp.float32(t))


def tol(p, n):
    return 5.0 * math.sqrt(max(p * (1 - p), 1e-12) / n) + 1e-9


def expected_p(mp, intention, v, slopes_deg, flat_deg=0.5):
    """Independent NumPy reading of eqs. 3, 6–8, 10–11 (straight-ahead candidate)."""
    pi_i = mp.c1 if intention == 1 else mp.c2
    pi_v = mp.tau1 if v >= mp.mean_speed_kmh else mp.tau2
    a = np.abs(np.radians(slopes_deg))
    a0 = a[2]
    z = mp.zeta
    if a0 <= math.radians(flat_deg):
        pi_t = z if intention == 1 else 1 - z
    elif a0 <= math.radians(mp.max_slope_deg):
        pi_t = (1 - z if intention == 1 else z) * (1 - a0 / a.sum())
    else:
        pi_t = 0.0
    return pi_i * pi_v * pi_t


@pytest.mark.parametrize("kind", ["radar", "missile", "gun"])
@pytest.mark.parametrize("intention", [1, 2])
@pytest.mark.parametrize("fast", [True, False])
@pytest.mark.parametrize("grade", [0.0, 200.0])
def test_keep_heading_frequency_matches_p(key, kind, intention, fast, grade):
    mp = TABLE[kind]
    v = mp.mean_speed_kmh * (1.2 if fast else 0.6)
    terrain = plane(ax=grade)
    prm = motion.step_params(mp, intention, dt=DT, t_total=2.0, lookahead_km=1.0)
    # Candidate slopes heading east on h = grade * x: atan(grade cos(phi) / 1000).
    phis = np.radians([-90, -45, 0, 45, 90])
    slopes = np.degrees(np.arctan(grade * np.cos(phis) / 1000.0))
    p = expected_p(mp, intention, v, slopes)
    _, info = draws(key, state(speed=v), prm, terrain)
    assert float(info.p[0]) == pytest.approx(p, rel=1e-5)
    turn = np.asarray(info.turn)
    f0 = np.mean(turn == 0)
    assert abs(f0 - p) <= tol(p, N)
    # eq. 2: +-45 deg twice as likely as +-90 deg; left and right symmetric.
    turned = turn[turn != 0]
    f1 = np.mean(np.abs(turned) == 1)
    assert abs(f1 - 2 / 3) <= tol(2 / 3, turned.size)
    fl = np.mean(turned < 0)
    assert abs(fl - 0.5) <= tol(0.5, turned.size)


def test_turn_probabilities_eq2(key):
    terrain = plane()
    prm = motion.step_params(TABLE["radar"], 1, dt=DT, t_total=2.0)
    _, info = motion.step(key, state(), prm, terrain, 0.0)
    p = float(info.p)
    np.testing.assert_allclose(np.asarray(info.probs),
                               [(1 - p) / 6, (1 - p) / 3, p, (1 - p) / 3, (1 - p) / 6], rtol=1e-6)
    assert p == pytest.approx(0.7 * 0.8 * 0.8)  # radar, intention 1, v = mean, flat


def test_blocked_slopes_are_never_taken_and_rest_renormalised(key):
    mp = TABLE["radar"]  # max slope 30 deg
    a = 1000.0 * math.tan(math.radians(35.0))
    terrain = plane(ay=a)  # heading east: +-90 deg climb/descend 35 deg, +-45 deg 26.3 deg
    prm = motion.step_params(mp, 1, dt=DT, t_total=2.0, lookahead_km=1.0)
    new, info = draws(key, state(), prm, terrain)
    turn = np.asarray(info.turn)
    assert not np.any(np.abs(turn) == 2)
    p = 0.7 * 0.8 * 0.8  # straight ahead is flat
    keep = p / (p + 2 * (1 - p) / 3)
    assert abs(np.mean(turn == 0) - keep) <= tol(keep, N)
    # Without the extension the steep candidates are drawn again.
    prm_off = motion.step_params(mp, 1, dt=DT, t_total=2.0, lookahead_km=1.0,
                                 slope_block=False)
    _, info_off = draws(key, state(), prm_off, terrain)
    f2 = np.mean(np.abs(np.asarray(info_off.turn)) == 2)
    assert abs(f2 - (1 - p) / 3) <= tol((1 - p) / 3, N)


def test_straight_ahead_too_steep_is_never_kept(key):
    mp = TABLE["radar"]
    a = 1000.0 * math.tan(math.radians(35.0))
    terrain = plane(ax=a)  # straight ahead climbs 35 deg > 30 deg
    prm = motion.step_params(mp, 1, dt=DT, t_total=2.0, lookahead_km=1.0, slope_block=False)
    _, info = draws(key, state(), prm, terrain, n=2000)
    assert float(info.p[0]) == 0.0
    assert not np.any(np.asarray(info.turn) == 0)


def test_all_blocked_stays_in_place(key):
    n = 41
    y, x = np.mgrid[:n, :n].astype(float)
    cone = 2000.0 * np.hypot(x - 20, y - 20)  # every direction climbs ~63 deg
    terrain = Terrain.from_array(cone, 1.0)
    prm = motion.step_params(TABLE["gun"], 2, dt=DT, t_total=2.0, lookahead_km=1.0)
    st = state(heading=3, speed=20.0)
    new, info = motion.step(key, st, prm, terrain, 0.0)
    assert float(new.x) == 20.0 and float(new.y) == 20.0
    assert int(new.heading) == 3 and float(new.speed) == 20.0
    assert float(jnp.sum(info.probs)) == 0.0


def test_never_leaves_the_map_and_bounces(key):
    terrain = Terrain.from_array(np.zeros((11, 11)), 1.0)  # 10 x 10 km, flat
    prm = motion.step_params(TABLE["gun"], 2, dt=DT, t_total=1.0)
    k0, k1 = jax.random.split(key)
    n = 256
    xy = jax.random.uniform(k0, (2, n), minval=0.0, maxval=10.0)
    st = motion.ThreatState(xy[0], xy[1], jnp.arange(n, dtype=jnp.int32) % 8,
                            jnp.full(n, 70.0, jnp.float32))
    one = jax.vmap(motion.step, in_axes=(0, 0, None, None, None))

    def body(s, kk):
        new, info = one(jax.random.split(kk, n), s, prm, terrain, 0.0)
        return new, (new.x, new.y, info.bounced)

    _, (xs, ys, bounced) = jax.lax.scan(body, st, jax.random.split(k1, 200))
    assert float(xs.min()) >= 0.0 and float(xs.max()) <= 10.0
    assert float(ys.min()) >= 0.0 and float(ys.max()) <= 10.0
    assert bool(bounced.any())


def test_edge_rule_turns_back(key):
    terrain = Terrain.from_array(np.zeros((11, 11)), 1.0)
    prm = motion.step_params(TABLE["radar"], 1, dt=0.1, t_total=1.0)
    st = state(x=9.5, y=5.0, heading=0, speed=25.0)  # a straight step goes to x = 12
    p = 0.7 * 0.8 * 0.8
    u_straight = (1 - p) / 2 + p / 2
    new, info = motion.step_with_uniform(jnp.float32(u_straight), st, prm, terrain, 0.0)
    assert bool(info.bounced)
    assert (float(new.x), float(new.y)) == (9.5, 5.0)
    assert int(new.heading) == 4


def _u_for(turn, p):
    """A uniform that selects ``turn`` given keep probability p on flat terrain."""
    q = 1 - p
    cum = np.cumsum([q / 6, q / 3, p, q / 3, q / 6])
    lo = np.concatenate([[0.0], cum[:-1]])
    i = motion.TURNS.index(turn)
    return jnp.float32(0.5 * (lo[i] + cum[i]))


@pytest.mark.parametrize("turn, factor", [(-2, 0.5), (-1, 0.75), (1, 0.75), (2, 0.5)])
def test_turn_reduces_speed_by_angle(turn, factor):
    terrain = plane()
    prm = motion.step_params(TABLE["radar"], 1, dt=0.1, t_total=1.0, speed_model="paper")
    p = 0.7 * 0.8 * 0.8
    new, info = motion.step_with_uniform(_u_for(turn, p), state(speed=30.0), prm, terrain,
                                         0.5)
    assert int(info.turn) == turn
    assert float(new.speed) == pytest.approx(30.0 * factor)
    assert int(new.heading) == turn % 8
    # eq. 16: the position moves with the previous speed along the new heading.
    ang = math.radians(45 * turn)
    assert float(new.x) == pytest.approx(20 + 30 * 0.1 * math.cos(ang), abs=1e-5)
    assert float(new.y) == pytest.approx(20 + 30 * 0.1 * math.sin(ang), abs=1e-5)


def test_straight_step_accelerates_below_mean_flat():
    terrain = plane()
    prm = motion.step_params(TABLE["radar"], 1, dt=0.1, t_total=1.0, speed_model="paper")
    p = 0.7 * 0.45 * 0.8  # v < mean -> tau2
    new, info = motion.step_with_uniform(_u_for(0, p), state(speed=10.0), prm, terrain, 0.5)
    assert int(info.turn) == 0
    # Xi_i = (0.5 + 0.1) / 1.0 * (1 - 0.7) = 0.18; Xi_t = 1 (flat); v = 10 + 0.18 * 15
    assert float(new.speed) == pytest.approx(12.7, abs=1e-5)
    assert float(new.x) == pytest.approx(21.0, abs=1e-5)


def test_straight_step_accelerates_below_mean_uphill():
    terrain = plane(ax=200.0)  # 200 m per km
    prm = motion.step_params(TABLE["radar"], 1, dt=0.1, t_total=1.0, speed_model="paper")
    st = state(speed=10.0)
    # p with the uphill straight-ahead slope; pick the straight candidate.
    _, info0 = motion.step_with_uniform(jnp.float32(0.0), st, prm, terrain, 0.5)
    p = float(info0.p)
    new, info = motion.step_with_uniform(_u_for(0, p), st, prm, terrain, 0.5)
    assert int(info.turn) == 0
    # one km east climbs 200 m: Xi_t = (pi - atan(0.2 / 1.0)) / pi
    xi_t = (math.pi - math.atan(0.2)) / math.pi
    assert float(new.speed) == pytest.approx(10 + 0.18 * xi_t * 15, abs=1e-4)


def test_straight_at_or_above_mean_keeps_speed_and_clamps():
    terrain = plane()
    prm = motion.step_params(TABLE["radar"], 1, dt=0.1, t_total=1.0)
    p = 0.7 * 0.8 * 0.8
    new, _ = motion.step_with_uniform(_u_for(0, p), state(speed=30.0), prm, terrain, 0.0)
    assert float(new.speed) == pytest.approx(30.0)
    new, _ = motion.step_with_uniform(_u_for(0, p), state(speed=80.0), prm, terrain, 0.0)
    assert float(new.speed) == pytest.approx(50.0)  # clipped to 2 v_mean


def test_immobile_threat_is_identity(key):
    prm = motion.step_params(TABLE["missile"], 2, dt=DT, t_total=1.0, mobile=False)
    st = state(speed=12.0, heading=5)
    new, info = motion.step(key, st, prm, plane(), 0.0)
    for a, b in zip(new, st):
        assert float(a) == float(b)
    assert int(info.turn) == 0


def test_same_key_same_step_other_key_differs(key):
    prm = motion.step_params(TABLE["gun"], 2, dt=DT, t_total=1.0)
    a, _ = draws(key, state(), prm, plane(), n=64)
    b, _ = draws(key, state(), prm, plane(), n=64)
    c, _ = draws(jax.random.key(1), state(), prm, plane(), n=64)
    assert np.array_equal(np.asarray(a.heading), np.asarray(b.heading))
    assert not np.array_equal(np.asarray(a.heading), np.asarray(c.heading))


@pytest.mark.parametrize("kw, match", [
    (dict(intention=3), "intention"),
    (dict(dt=0.0), "dt"),
    (dict(t_total=-1.0), "t_total"),
    (dict(flat_deg=45.0), "flat_deg"),
    (dict(lookahead_km=-1.0), "lookahead_km"),
])
def test_step_params_validation(kw, match):
    args = dict(intention=1, dt=DT, t_total=1.0)
    args.update(kw)
    intention = args.pop("intention")
    with pytest.raises(ValueError, match=match):
        motion.step_params(TABLE["radar"], intention, **args)


# -- speed_model="recover" (the default) ---------------------------------------------


@pytest.mark.parametrize("turn, factor", [(0, 1.0), (-1, 0.75), (2, 0.5)])
def test_recover_accelerates_after_every_step(turn, factor):
    terrain = plane()
    prm = motion.step_params(TABLE["radar"], 1, dt=0.1, t_total=1.0)
    v = 10.0 if turn == 0 else 30.0
    p = 0.7 * (0.45 if v < 25 else 0.8) * 0.8
    new, info = motion.step_with_uniform(_u_for(turn, p), state(speed=v), prm, terrain, 0.0)
    assert int(info.turn) == turn
    v1 = v * factor  # the turn slow-down first
    # eq. 14 with Gamma = (1 - Pi_i) Xi_t, Xi_t = 1 on flat ground, no t/T ramp
    want = v1 + 0.3 * (25.0 - v1) if v1 < 25.0 else v1
    assert float(new.speed) == pytest.approx(want, abs=1e-4)


def test_recover_uses_previous_speed_in_terrain_factor():
    terrain = plane(ax=200.0)
    prm = motion.step_params(TABLE["radar"], 1, dt=0.1, t_total=1.0)
    st = state(speed=10.0)
    _, info0 = motion.step_with_uniform(jnp.float32(0.0), st, prm, terrain, 0.5)
    new, info = motion.step_with_uniform(_u_for(0, float(info0.p)), st, prm, terrain, 0.5)
    xi_t = (math.pi - math.atan(0.2)) / math.pi  # 1 km east at v = 10 km/h climbs 200 m
    assert float(new.speed) == pytest.approx(10 + 0.3 * xi_t * 15, abs=1e-4)


def _mean_speed_fraction(speed_model, key, kind="gun", steps=90, n=256):
    terrain = Terrain.from_array(np.zeros((201, 201)), 1.0)  # flat 200 x 200 km
    prm = motion.step_params(TABLE[kind], 1, dt=DT, t_total=steps * DT,
                             speed_model=speed_model)
    v0 = TABLE[kind].mean_speed_kmh
    st = motion.ThreatState(jnp.full(n, 100.0), jnp.full(n, 100.0),
                            jnp.zeros(n, jnp.int32), jnp.full(n, v0, jnp.float32))
    one = jax.vmap(motion.step, in_axes=(0, 0, None, None, None))

    def body(s, xs):
        kk, i = xs
        new, _ = one(jax.random.split(kk, n), s, prm, terrain, i * DT)
        return new, new.speed

    _, v = jax.lax.scan(body, st, (jax.random.split(key, steps), jnp.arange(steps)))
    return float(jnp.mean(v)) / v0


@pytest.mark.parametrize("kind", ["radar", "missile", "gun"])
def test_recover_mean_speed_between_half_and_full_mean_on_flat_map(key, kind):
    frac = _mean_speed_fraction("recover", key, kind)
    assert 0.5 <= frac <= 1.0
    assert _mean_speed_fraction("paper", key, kind) < 0.4  # the collapse of the literal reading


def test_speed_model_validation():
    with pytest.raises(ValueError, match="speed_model"):
        motion.step_params(TABLE["radar"], 1, dt=DT, t_total=1.0, speed_model="fast")
