"""One whole iteration of ABC and of CTS-ABC against a NumPy reference.

The reference walks the paper's phases one after the other with plain loops over the
bees (employed, then onlookers on the colony the employed bees left, then scouts on the
colony the onlookers left; eqs. 38-49), reading the iteration's random words in the
documented order. It shares no code with the library's step: the words are expanded
from the key's two threefry words by its own MurmurHash3 finaliser, and every move,
roulette, greedy choice and scout is written out again. The library runs its phases
as trips of one inner ``lax.scan`` (one compiled copy of the objective per iteration),
so these tests are what pins that fold to the phases written out.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uah_jax.optim import abc, colony, cts_abc

SN, D = 9, 4
LOWER, UPPER = -np.full(D, 2.0, np.float32), np.full(D, 3.0, np.float32)


SHIFT = 1.3  # the optimum away from the origin, where the printed CTS-ABC moves pull


def _sphere(x):
    return jnp.sum((x - SHIFT) ** 2)


def _f(x):
    return float(np.sum((np.asarray(x, np.float64) - SHIFT) ** 2))


def _words(key, n):
    """The iteration's ``n`` words: fmix32(fmix32(i * golden + s0) ^ s1), in uint64."""
    s0, s1 = (int(v) for v in np.asarray(jax.random.bits(key, (2,), jnp.uint32)))
    mask = 0xFFFFFFFF

    def fmix(h):
        h ^= h >> 16
        h = (h * 0x85EBCA6B) & mask
        h ^= h >> 13
        h = (h * 0xC2B2AE35) & mask
        return h ^ (h >> 16)

    return [fmix(fmix((i * 0x9E3779B9 + s0) & mask) ^ s1) for i in range(n)]


class _Stream:
    """Reads words in order: uniforms from the top 24 bits, integers by ``% n``."""

    def __init__(self, words):
        self.w, self.pos = words, 0

    def word(self):
        self.pos += 1
        return self.w[self.pos - 1]

    def uniform(self, lo=0.0, hi=1.0):
        return lo + (self.word() >> 8) * 2.0**-24 * (hi - lo)

    def below(self, n):
        return self.word() % n

    def other(self, exclude, n):
        r = self.below(n - 1)
        return r + (r >= exclude)


def _fitness(f):
    return 1.0 / (1.0 + f) if f >= 0 else 1.0 + abs(f)


def _roulette(u, f):
    fit = np.array([_fitness(v) for v in f])
    cdf = np.cumsum(fit / fit.sum())
    return [min(int(np.sum(cdf <= ui * cdf[-1])), len(f) - 1) for ui in u]


def _onlookers(x, f, trials, src, cand):
    """Each source's best candidate (first on ties) replaces it if strictly better."""
    x, f, trials = x.copy(), list(f), list(trials)
    for i in range(len(f)):
        tried = [b for b, s in enumerate(src) if s == i]
        if not tried:
            continue
        b = min(tried, key=lambda b: (_f(cand[b]), b))
        if _f(cand[b]) < f[i]:
            x[i], f[i], trials[i] = cand[b], _f(cand[b]), 0
        else:
            trials[i] += len(tried)
    return x, f, trials


def _best(x, f, best_x, best_f):
    i = int(np.argmin(f))
    return (x[i].copy(), f[i]) if f[i] < best_f else (best_x, best_f)


def _state(seed, limit):
    rng = np.random.default_rng(seed)
    x = rng.uniform(LOWER, UPPER, (SN, D)).astype(np.float32)
    f = np.array([_f(v) for v in x], np.float32)
    trials = rng.integers(0, limit + 8, SN).astype(np.int32)
    i = int(np.argmin(f))
    return colony.ColonyState(jnp.asarray(x), jnp.asarray(f), jnp.asarray(trials),
                              jnp.asarray(x[i]), jnp.asarray(f[i] + 1.0), jnp.asarray(SN))


def _compare(out, n_scouts, ref):
    ref_x, ref_f, ref_trials, best_x, best_f, n_evals, scouts = ref
    np.testing.assert_allclose(np.asarray(out.x), np.asarray(ref_x), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(np.asarray(out.f), ref_f, rtol=1e-5)
    np.testing.assert_array_equal(np.asarray(out.trials), ref_trials)
    np.testing.assert_allclose(np.asarray(out.best_x), best_x, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(float(out.best_f), best_f, rtol=1e-5)
    assert int(out.n_evals) == n_evals
    assert int(n_scouts) == scouts


def _abc_reference(state, key, limit):
    x = np.asarray(state.x).astype(np.float64)
    f = [float(v) for v in np.asarray(state.f)]
    trials = [int(v) for v in np.asarray(state.trials)]
    best_x, best_f = np.asarray(state.best_x, np.float64), float(state.best_f)
    w = _Stream(_words(key, abc.n_bits(SN, D)))

    def move(x, src):
        ks = [w.other(s, SN) for s in src]
        js = [w.below(D) for _ in src]
        phis = [w.uniform(-1.0, 1.0) for _ in src]
        out = np.array([x[s] for s in src])
        for b, (s, k, j, phi) in enumerate(zip(src, ks, js, phis)):
            out[b, j] = x[s, j] + phi * (x[s, j] - x[k, j])  # eq. 40
        return np.clip(out, LOWER, UPPER)

    x, f, trials = _onlookers(x, f, trials, list(range(SN)), move(x, range(SN)))
    src = _roulette([w.uniform() for _ in range(SN)], f)  # eq. 44 on the employed colony
    x, f, trials = _onlookers(x, f, trials, src, move(x, src))
    best_x, best_f = _best(x, f, best_x, best_f)
    new = LOWER + np.array([w.uniform() for _ in range(D)]) * (UPPER - LOWER)  # eq. 38
    s = int(np.argmax(trials))
    fired = trials[s] >= limit
    if fired:
        x[s], f[s], trials[s] = new, _f(new), 0
    best_x, best_f = _best(x, f, best_x, best_f)
    return x, f, trials, best_x, best_f, int(state.n_evals) + 2 * SN + fired, int(fired)


@pytest.mark.parametrize("seed,limit,fires", [(0, 3, 1), (1, 3, 1), (2, 100, 0)])
def test_abc_iteration_equals_the_phases_written_out(seed, limit, fires):
    state = _state(seed, limit)
    key = jax.random.key(100 + seed)
    step = jax.jit(lambda s, k: abc.step(
        s, k, jnp.int32(0), objective=_sphere, lower=jnp.asarray(LOWER),
        upper=jnp.asarray(UPPER), data=None, config=abc.ABCConfig(SN, 10),
        params=abc.ABCParams(limit).checked()))
    out, n_scouts = step(state, key)
    ref = _abc_reference(state, key, limit)
    assert ref[-1] == fires  # the scout fires, or is held back by the limit
    _compare(out, n_scouts, ref)


def _cts_reference(state, key, limit, t, n_iter, m, variant, tau1=0.7, tau2=0.4):
    x = np.asarray(state.x).astype(np.float64)
    f = [float(v) for v in np.asarray(state.f)]
    trials = [int(v) for v in np.asarray(state.trials)]
    best_x, best_f = np.asarray(state.best_x, np.float64), float(state.best_f)
    w = _Stream(_words(key, cts_abc.n_bits(SN, D, m)))
    omega = t / n_iter  # eq. 42
    anchored = variant == "anchored"

    def propose(x, f, src):
        n = len(src)
        phi1 = np.array([[w.uniform(-1.0, 1.0) for _ in range(D)] for _ in range(n)])
        phi2 = np.array([[w.uniform(-1.0, 1.0) for _ in range(D)] for _ in range(n)])
        lead = int(np.argmin(f))
        ks = [w.other(lead, SN) for _ in range(n)]
        r1 = [w.below(SN) for _ in range(n)]
        r2 = [w.other(r, SN) for r in r1]
        xb = x[lead]
        out = np.empty((n, D))
        for b, s in enumerate(src):
            if s == lead:  # eq. 41: the leader's innovative thinking
                step = phi1[b] * (1 - omega) * (xb - x[ks[b]])
                out[b] = (xb if anchored else omega * xb) + step
            else:  # eq. 43: a member's guided thinking
                guide = tau1 * phi1[b] * (xb - x[s])
                diff = tau2 * phi2[b] * (x[r1[b]] - x[r2[b]])
                out[b] = (x[s] + omega * guide + (1 - omega) * diff if anchored
                          else (1 - omega) * x[s] + omega * (guide + diff))
        return np.clip(out, LOWER, UPPER)

    x, f, trials = _onlookers(x, f, trials, list(range(SN)), propose(x, f, range(SN)))
    src = _roulette([w.uniform() for _ in range(SN)], f)
    x, f, trials = _onlookers(x, f, trials, src, propose(x, f, src))
    best_x, best_f = _best(x, f, best_x, best_f)

    # Scouts (eqs. 45-49): Floyd's m-subset of the other sources, for every source.
    cases = [[] for _ in range(SN)]
    for top in range(SN - 1 - m, SN - 1):
        for i in range(SN):
            c = w.below(top + 1)
            cases[i].append(top if c in cases[i] else c)
    cases = [[c + (c >= i) for c in cs] for i, cs in enumerate(cases)]
    phi = np.array([[w.uniform(-1.0, 1.0) for _ in range(D)] for _ in range(SN)])
    order = np.argsort(f, kind="stable")
    new = np.empty((SN, D))
    for i in range(SN):
        fit = np.array([_fitness(f[c]) for c in cases[i]])
        sigma = fit.std()
        z = (fit - fit.mean()) / sigma if sigma > 0 else np.zeros(m)  # eq. 47
        if anchored:
            z = z - z.min()
            z = z / z.sum() if z.sum() > 0 else np.full(m, 1.0 / m)
        x_vir = sum(zk * x[c] for zk, c in zip(z, cases[i]))  # eq. 48
        other = order[1] if i == order[0] else order[0]
        new[i] = np.clip(x_vir + phi[i] * (x[other] - x_vir), LOWER, UPPER)  # eq. 49
    fired = [i for i in range(SN) if trials[i] >= limit]
    for i in fired:
        x[i], f[i], trials[i] = new[i], _f(new[i]), 0
    best_x, best_f = _best(x, f, best_x, best_f)
    return x, f, trials, best_x, best_f, int(state.n_evals) + 2 * SN + len(fired), len(fired)


@pytest.mark.parametrize("variant", ["paper", "anchored"])
@pytest.mark.parametrize("seed,t", [(0, 1), (3, 4), (2, 8)])
def test_cts_iteration_equals_the_phases_written_out(variant, seed, t):
    limit, n_iter, m = 3, 10, 3
    state = _state(seed, limit)
    key = jax.random.key(200 + seed)
    cfg = cts_abc.CTSConfig(SN, n_iter, m, variant)
    step = jax.jit(lambda s, k, t: cts_abc.step(
        s, k, t, objective=_sphere, lower=jnp.asarray(LOWER), upper=jnp.asarray(UPPER),
        data=None, config=cfg, params=cts_abc.CTSParams(limit).checked()))
    out, n_scouts = step(state, key, jnp.int32(t))
    ref = _cts_reference(state, key, limit, t, n_iter, m, variant)
    assert ref[-1] > 0  # the case scouts fire in
    _compare(out, n_scouts, ref)
