"""Each move of ABC / CTS-ABC against its equation, with hand-chosen random draws.

The moves are pure functions of the colony and of the draws (phi, k, j, r1, r2), so each
is compared with an independent NumPy computation of the printed equation (paper eqs.
38-49, SPEC §6 for the anchored reading).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uah_jax.optim import abc, colony, cts_abc

X = np.array(
    [[1.0, 2.0, 3.0], [-1.0, 0.5, 2.0], [4.0, -3.0, 0.0], [0.0, 1.0, -2.0], [2.5, 2.5, 2.5]],
    dtype=np.float32,
)
SN, D = X.shape


def test_fitness_eq39():
    f = jnp.asarray([0.0, 1.0, 3.0, -2.0, jnp.inf])
    np.testing.assert_allclose(np.asarray(colony.fitness(f)), [1.0, 0.5, 0.25, 3.0, 0.0])


def test_sanitize():
    f = jnp.asarray([1.0, jnp.nan, jnp.inf, -jnp.inf])
    np.testing.assert_array_equal(np.asarray(colony.sanitize(f)), [1.0, np.inf, np.inf, np.inf])


def test_abc_move_changes_exactly_one_coordinate():
    src = jnp.asarray([0, 1, 2, 3, 4])
    k = jnp.asarray([1, 3, 0, 4, 2])
    j = jnp.asarray([2, 0, 1, 1, 2])
    phi = jnp.asarray([0.5, -0.25, 0.75, -1.0, 0.1], jnp.float32)
    v = np.asarray(abc.abc_move(jnp.asarray(X), src, k, j, phi))
    expect = X.copy()
    for b in range(SN):
        i, kk, jj = int(src[b]), int(k[b]), int(j[b])
        expect[b, jj] = X[i, jj] + float(phi[b]) * (X[i, jj] - X[kk, jj])
    np.testing.assert_allclose(v, expect, rtol=1e-6)
    assert np.all(np.sum(v != X, axis=1) == 1)


def test_abc_random_moves_change_at_most_one_coordinate(key):
    x = jax.random.normal(key, (8, 6))
    src = jnp.arange(8)
    bits = colony.Bits(jax.random.key(3), 3 * 8)
    v = np.asarray(abc._move_batch(bits, x, src))
    assert np.all(np.sum(v != np.asarray(x), axis=1) <= 1)


# each reading static (a string) and traced (a boolean array, True = anchored)
READINGS = ["paper", "anchored", False, True]


def _is_paper(variant):
    return variant in ("paper", False)


def _as_variant(variant):
    return variant if isinstance(variant, str) else jnp.asarray(variant)


@pytest.mark.parametrize("variant", READINGS)
@pytest.mark.parametrize("omega", [0.0, 0.3, 1.0])
def test_leader_move_eq41(variant, omega):
    xb, xk = X[4], X[2]
    phi = np.array([0.2, -0.7, 0.9], np.float32)
    got = np.asarray(cts_abc.leader_move(jnp.asarray(xb), jnp.asarray(xk), jnp.asarray(phi),
                                         omega, _as_variant(variant)))
    anchor = omega * xb if _is_paper(variant) else xb
    np.testing.assert_allclose(got, anchor + phi * (1 - omega) * (xb - xk), rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("variant", READINGS)
@pytest.mark.parametrize("omega", [0.0, 0.4, 1.0])
def test_member_move_eq43(variant, omega):
    xi, xb, x1, x2 = X[0], X[4], X[1], X[3]
    p1 = np.array([0.5, -0.1, 0.3], np.float32)
    p2 = np.array([-0.6, 0.8, 0.2], np.float32)
    t1, t2 = 0.7, 0.4
    got = np.asarray(cts_abc.member_move(*map(jnp.asarray, (xi, xb, x1, x2, p1, p2)), omega,
                                         t1, t2, _as_variant(variant)))
    if _is_paper(variant):
        expect = (1 - omega) * xi + omega * (t1 * p1 * (xb - xi) + t2 * p2 * (x1 - x2))
    else:
        expect = xi + omega * t1 * p1 * (xb - xi) + (1 - omega) * t2 * p2 * (x1 - x2)
    np.testing.assert_allclose(got, expect, rtol=1e-6, atol=1e-7)


def test_paper_moves_pull_toward_origin():
    """As printed, eq. 43 at omega = 1 contains no current position (SPEC §6)."""
    xi = jnp.asarray([100.0, 100.0])
    v = cts_abc.member_move(xi, xi, xi, xi, jnp.ones(2), jnp.ones(2), 1.0, 0.7, 0.4, "paper")
    np.testing.assert_allclose(np.asarray(v), [0.0, 0.0])
    v = cts_abc.member_move(xi, xi, xi, xi, jnp.ones(2), jnp.ones(2), 1.0, 0.7, 0.4, "anchored")
    np.testing.assert_allclose(np.asarray(v), [100.0, 100.0])


def test_scout_weights_eq47_paper():
    fit = np.array([[0.1, 0.5, 0.2, 0.9], [0.3, 0.3, 0.3, 0.3]], np.float32)
    w = np.asarray(cts_abc.scout_weights(jnp.asarray(fit), "paper"))
    mu, sd = fit[0].mean(), fit[0].std()
    np.testing.assert_allclose(w[0], (fit[0] - mu) / sd, rtol=1e-5)
    np.testing.assert_allclose(w[0].sum(), 0.0, atol=1e-5)  # z-scores sum to zero
    assert np.all(np.isfinite(w)) and np.all(w[1] == 0.0)  # sigma = 0: no NaN


def test_scout_weights_anchored():
    fit = np.array([[0.1, 0.5, 0.2, 0.9], [0.3, 0.3, 0.3, 0.3], [0.0, 0.0, 0.0, 1.0]],
                   np.float32)
    w = np.asarray(cts_abc.scout_weights(jnp.asarray(fit), "anchored"))
    z = (fit[0] - fit[0].mean()) / fit[0].std()
    np.testing.assert_allclose(w[0], (z - z.min()) / (z - z.min()).sum(), rtol=1e-5)
    np.testing.assert_allclose(w[1], 0.25)  # sigma = 0: uniform centroid, no NaN
    np.testing.assert_allclose(w.sum(axis=1), 1.0, rtol=1e-6)
    assert np.all(w >= 0)
    np.testing.assert_allclose(w[2], [0, 0, 0, 1], atol=1e-6)


def test_scout_weights_with_a_traced_reading_equal_the_static_ones():
    """A boolean array (here vmapped over both values in one program) selects a reading."""
    fit = jnp.asarray([[0.1, 0.5, 0.2, 0.9], [0.3, 0.3, 0.3, 0.3]], jnp.float32)
    both = jax.vmap(lambda a: cts_abc.scout_weights(fit, a))(jnp.asarray([False, True]))
    np.testing.assert_allclose(np.asarray(both[0]),
                               np.asarray(cts_abc.scout_weights(fit, "paper")), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(both[1]),
                               np.asarray(cts_abc.scout_weights(fit, "anchored")), rtol=1e-6)


def test_transition_eq48_and_scout_move_eq49():
    cases = np.array([[0, 2, 3], [1, 4, 0]])
    w = np.array([[0.2, 0.5, 0.3], [-1.0, 0.5, 0.5]], np.float32)
    xv = np.asarray(cts_abc.transition(jnp.asarray(w), jnp.asarray(X[cases])))
    expect = np.stack([sum(w[r, c] * X[cases[r, c]] for c in range(3)) for r in range(2)])
    np.testing.assert_allclose(xv, expect, rtol=1e-6)
    xb = X[4]
    phi = np.array([[0.3, -0.2, 0.9], [0.0, 1.0, -0.5]], np.float32)
    new = np.asarray(cts_abc.scout_move(jnp.asarray(xv), jnp.asarray(xb)[None, :],
                                        jnp.asarray(phi)))
    np.testing.assert_allclose(new, xv + phi * (xb - xv), rtol=1e-6, atol=1e-6)


def test_best_other_excludes_itself():
    f = jnp.asarray([3.0, 1.0, 2.0, 5.0, 0.5])
    b, other = cts_abc.best_other(f)
    assert int(b) == 4
    np.testing.assert_array_equal(np.asarray(other), [4, 4, 4, 4, 1])


def test_learning_cases_distinct_others(key):
    sn, m = 7, 4
    bits = colony.Bits(key, m * sn)
    cases = np.asarray(cts_abc.learning_cases(bits, sn, m))
    assert cases.shape == (sn, m)
    for i in range(sn):
        assert len(set(cases[i])) == m and i not in cases[i]
        assert cases[i].min() >= 0 and cases[i].max() < sn
    # m = SN - 1 takes every other source.
    cases = np.asarray(cts_abc.learning_cases(colony.Bits(key, 6 * 7), 7, 6))
    for i in range(7):
        assert sorted(cases[i]) == [c for c in range(7) if c != i]


def test_roulette_eq44(key):
    fit = jnp.asarray([0.1, 0.0, 0.4, 0.5])
    u = jax.random.uniform(key, (200_000,))
    idx = np.asarray(colony.roulette(u, fit))
    freq = np.bincount(idx, minlength=4) / idx.size
    np.testing.assert_allclose(freq, [0.1, 0.0, 0.4, 0.5], atol=5e-3)
    assert freq[1] == 0.0
    uni = np.asarray(colony.roulette(u[:40_000], jnp.zeros(4)))
    np.testing.assert_allclose(np.bincount(uni, minlength=4) / 40_000, 0.25, atol=1e-2)


def _state(f):
    f = jnp.asarray(f, jnp.float32)
    n = f.shape[0]
    return colony.ColonyState(
        x=jnp.arange(n * 2, dtype=jnp.float32).reshape(n, 2), f=f,
        trials=jnp.asarray([2] * n, jnp.int32), best_x=jnp.zeros(2),
        best_f=jnp.min(f), n_evals=jnp.asarray(10, jnp.int32))


def test_greedy_and_trials():
    """One candidate per source (the employed bees: sources 0 .. SN-1)."""
    s = _state([5.0, 5.0, 5.0])
    v = -jnp.ones((3, 2))
    out = colony.greedy_many(s, jnp.arange(3), v, jnp.asarray([4.0, 6.0, 1.0]),
                             jnp.asarray([True, True, False]))
    np.testing.assert_array_equal(np.asarray(out.f), [4.0, 5.0, 5.0])
    np.testing.assert_array_equal(np.asarray(out.trials), [0, 3, 2])
    np.testing.assert_array_equal(np.asarray(out.x[0]), [-1.0, -1.0])
    assert int(out.n_evals) == 12


def test_greedy_many_best_candidate_per_source():
    s = _state([5.0, 5.0, 5.0])
    src = jnp.asarray([0, 0, 2, 2, 2])
    v = jnp.arange(10, dtype=jnp.float32).reshape(5, 2) + 100
    fv = jnp.asarray([7.0, 3.0, 9.0, 8.0, 6.0])
    out = colony.greedy_many(s, src, v, fv, jnp.ones(5, bool))
    np.testing.assert_array_equal(np.asarray(out.f), [3.0, 5.0, 5.0])
    np.testing.assert_array_equal(np.asarray(out.x[0]), np.asarray(v[1]))
    np.testing.assert_array_equal(np.asarray(out.trials), [0, 2, 5])  # 2 + 3 failed tries
    assert int(out.n_evals) == 15


def test_budget_mask():
    m = colony.budget_mask(jnp.asarray(8), jnp.arange(4), 10)
    np.testing.assert_array_equal(np.asarray(m), [True, True, False, False])
    assert bool(jnp.all(colony.budget_mask(jnp.asarray(8), jnp.arange(4), None)))


def test_uniform_init_eq38(key):
    lo, hi = jnp.asarray([-1.0, 10.0]), jnp.asarray([1.0, 20.0])
    x = np.asarray(colony.uniform_in_box(key, (2000, 2), lo, hi))
    assert np.all(x >= [-1, 10]) and np.all(x < [1, 20])
    np.testing.assert_allclose(x.mean(0), [0.0, 15.0], atol=0.3)


def test_bits_uniform_and_ints(key):
    b = colony.Bits(key, 30_000)
    u = np.asarray(b.uniform((10_000,), jnp.float32, -1.0, 1.0))
    r = np.asarray(b.randint((10_000,), 7))
    o = np.asarray(b.other(jnp.full((10_000,), 3), 7))
    b.done()
    assert u.min() >= -1 and u.max() < 1 and abs(u.mean()) < 0.03
    assert set(np.unique(r)) == set(range(7))
    assert 3 not in set(o) and set(np.unique(o)) == {0, 1, 2, 4, 5, 6}
    with pytest.raises(RuntimeError):
        colony.Bits(key, 3).uniform((4,), jnp.float32)


# -- behaviours pinned by mutation testing ---------------------------------------------


def test_abc_moves_with_two_sources_change_exactly_one_coordinate():
    """Catches eq. 40's neighbour k drawn with k = i allowed (a no-op move)."""
    # SN = 2: the only neighbour of each source is the other one. Every coordinate of
    # the two sources differs, so every move changes exactly one coordinate (phi != 0).
    x = jnp.asarray([[1.0, 2.0, 3.0, 4.0], [-1.0, 5.0, 0.5, 7.0]], jnp.float32)
    src = jnp.arange(2, dtype=jnp.int32)
    for seed in range(64):
        bits = colony.Bits(jax.random.key(seed), 3 * 2)
        v = np.asarray(abc._move_batch(bits, x, src))
        assert np.all(np.sum(v != np.asarray(x), axis=1) == 1), seed


def test_abc_batch_move_is_eq40_with_a_neighbour_other_than_itself(key):
    """Catches the batch move drawing k without excluding i, or using other draws."""
    sn, d = 6, 5
    x = jax.random.normal(key, (sn, d))
    src = jnp.asarray([0, 1, 2, 3, 4, 5, 0, 0, 5, 5], jnp.int32)
    for seed in range(16):
        kb = jax.random.key(100 + seed)
        v = np.asarray(abc._move_batch(colony.Bits(kb, 3 * src.size), x, src))
        b = colony.Bits(kb, 3 * src.size)  # the same draws, in the documented order
        k = b.other(src, sn)
        j = b.randint(src.shape, d)
        phi = b.uniform(src.shape, x.dtype, -1.0, 1.0)
        assert np.all(np.asarray(k) != np.asarray(src))
        xn = np.asarray(x)
        expect = xn[np.asarray(src)].copy()
        for n_, (i, kk, jj) in enumerate(zip(np.asarray(src), np.asarray(k), np.asarray(j))):
            expect[n_, jj] = xn[i, jj] + float(phi[n_]) * (xn[i, jj] - xn[kk, jj])
        np.testing.assert_allclose(v, expect, rtol=1e-6, atol=1e-6)


def _flat_objective(x):
    return jnp.sum(x) * 0.0  # no move ever improves: every trial counter grows


def _colony(sn, d, trials, seed=0):
    x = jax.random.uniform(jax.random.key(seed), (sn, d), minval=-1.0, maxval=1.0)
    return colony.ColonyState(x=x, f=jnp.zeros((sn,)), trials=jnp.asarray(trials, jnp.int32),
                              best_x=x[0], best_f=jnp.zeros(()),
                              n_evals=jnp.asarray(sn, jnp.int32))


_LO, _HI = -jnp.ones(3), jnp.ones(3)


def _abc_step(state, key, limit):
    return abc.step(state, key, jnp.int32(0), objective=_flat_objective, lower=_LO, upper=_HI,
                    data=None, config=abc.ABCConfig(colony_size=state.x.shape[0], max_iter=5),
                    params=abc.ABCParams(jnp.int32(limit)))


def _cts_step(state, key, limit, t=0):
    cfg = cts_abc.CTSConfig(colony_size=state.x.shape[0], max_iter=5, m=2)
    return cts_abc.step(state, key, jnp.int32(t), objective=_flat_objective, lower=_LO,
                        upper=_HI, data=None, config=cfg,
                        params=cts_abc.CTSParams(jnp.int32(limit), 0.7, 0.4).checked())


def test_abc_scout_fires_at_trials_equal_to_limit_and_not_below(key):
    """Catches eq. 45's scout test written trials > limit (or >= limit - 1)."""
    s0 = _colony(6, 3, [7, 3, 7, 0, 5, 1])
    # The trial counts the scout sees: the same step with a limit nothing reaches.
    seen, n = _abc_step(s0, key, 10_000)
    seen = np.asarray(seen.trials)
    assert int(n) == 0
    top = int(seen.max())
    out, n = _abc_step(s0, key, top)  # the most-tried source sits exactly at the limit
    assert int(n) == 1
    s = int(np.argmax(seen))
    trials = np.asarray(out.trials)
    assert trials[s] == 0 and np.all(np.delete(trials, s) == np.delete(seen, s))
    assert not np.array_equal(np.asarray(out.x[s]), np.asarray(s0.x[s]))
    assert int(out.n_evals) == int(s0.n_evals) + 2 * 6 + 1
    out, n = _abc_step(s0, key, top + 1)  # one below the limit: no scout
    assert int(n) == 0 and np.array_equal(np.asarray(out.trials), seen)


def test_cts_every_source_at_the_limit_scouts(key):
    """Catches the CTS-ABC scout test written trials > limit, or firing only one scout."""
    s0 = _colony(6, 3, [7, 3, 7, 0, 5, 1])
    seen, n = _cts_step(s0, key, 10_000)
    seen = np.asarray(seen.trials)
    assert int(n) == 0
    limit = int(np.sort(seen)[-3])  # at least three sources at or above it, one exactly
    out, n = _cts_step(s0, key, limit)
    fired = seen >= limit
    assert int(n) == int(fired.sum()) >= 3
    np.testing.assert_array_equal(np.asarray(out.trials), np.where(fired, 0, seen))
    assert int(out.n_evals) == int(s0.n_evals) + 2 * 6 + int(fired.sum())


@pytest.mark.parametrize("t,omega", [(0, 0.0), (3, 0.3), (9, 0.9)])
def test_cts_omega_is_t_over_T(t, omega):
    """Catches eq. 42's omega off the t/T schedule (e.g. (t + 1)/T, or t frozen)."""
    # All sources at one point xc: the paper's moves (eqs. 41, 43) are then exact,
    # draw-free: member (1 - omega) xc, leader (source 0, the first best) omega xc.
    # The sphere accepts both; a budget of SN stops after the employed phase.
    sn = 5
    xc = jnp.asarray([1.0, 2.0, 3.0])
    x = jnp.broadcast_to(xc, (sn, 3))
    f = jnp.full((sn,), 14.0)
    s0 = colony.ColonyState(x=x, f=f, trials=jnp.zeros(sn, jnp.int32), best_x=xc,
                            best_f=f[0], n_evals=jnp.asarray(sn, jnp.int32))
    cfg = cts_abc.CTSConfig(colony_size=sn, max_iter=10, m=2, variant="paper")
    out, _ = cts_abc.step(s0, jax.random.key(0), jnp.int32(t),
                          objective=lambda v: jnp.sum(v * v), lower=-10 * jnp.ones(3),
                          upper=10 * jnp.ones(3), data=None, config=cfg,
                          params=cts_abc.CTSParams(100, 0.7, 0.4).checked(),
                          budget=jnp.int32(2 * sn))
    got = np.asarray(out.x)
    np.testing.assert_allclose(got[0], omega * np.asarray(xc), rtol=1e-6, atol=1e-7)
    member = (1 - omega) * np.asarray(xc) if omega > 0 else np.asarray(xc)
    np.testing.assert_allclose(got[1:], np.broadcast_to(member, (sn - 1, 3)), rtol=1e-6)


def test_roulette_skips_a_zero_fitness_source_at_u_zero():
    """Catches eq. 44's roulette searching the cdf from the wrong side (picks fit = 0)."""
    idx = np.asarray(colony.roulette(jnp.asarray([0.0, 0.5, 0.999]),
                                     jnp.asarray([0.0, 1.0, 0.0, 1.0])))
    np.testing.assert_array_equal(idx, [1, 3, 3])


def test_greedy_keeps_the_source_on_a_tie():
    """Catches greedy selection written <= (a tie would reset the trial counter)."""
    s = _state([5.0, 5.0])
    out = colony.greedy_many(s, jnp.arange(2), -jnp.ones((2, 2)), jnp.asarray([5.0, 4.0]),
                             jnp.ones(2, bool))
    np.testing.assert_array_equal(np.asarray(out.trials), [3, 0])
    np.testing.assert_array_equal(np.asarray(out.x[0]), np.asarray(s.x[0]))
    out = colony.greedy_many(s, jnp.asarray([0, 0]), -jnp.ones((2, 2)), jnp.asarray([5.0, 5.0]),
                             jnp.ones(2, bool))
    np.testing.assert_array_equal(np.asarray(out.trials), [4, 2])


@pytest.mark.parametrize("variant", ["paper", "anchored"])
def test_cts_scouts_land_inside_the_box(variant):
    """Catches the scouts' new sources (eq. 49) left unclipped to the eq. 20 box."""
    # The paper's eq. 48 weights sum to 0, so x_vir and eq. 49's source can lie far
    # outside; limit 0 makes every source scout.
    sn = 8
    lo, hi = jnp.asarray([0.0, 10.0, -5.0]), jnp.asarray([1.0, 11.0, -4.0])
    x = colony.uniform_in_box(jax.random.key(1), (sn, 3), lo, hi)
    f = jnp.sum(x * x, axis=1)
    s0 = colony.ColonyState(x=x, f=f, trials=jnp.zeros(sn, jnp.int32), best_x=x[0],
                            best_f=jnp.min(f), n_evals=jnp.asarray(sn, jnp.int32))
    cfg = cts_abc.CTSConfig(colony_size=sn, max_iter=4, m=3, variant=variant)
    step = jax.jit(lambda s, k: cts_abc.step(
        s, k, jnp.int32(1), objective=lambda v: jnp.sum(v * v), lower=lo, upper=hi,
        data=None, config=cfg, params=cts_abc.CTSParams(0, 0.7, 0.4).checked()))
    for seed in range(4):
        out, n = step(s0, jax.random.key(seed))
        assert int(n) == sn
        got = np.asarray(out.x)
        assert np.all(got >= np.asarray(lo)) and np.all(got <= np.asarray(hi)), seed
