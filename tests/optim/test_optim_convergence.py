"""Convergence on the classic test functions, each both at its usual place and SHIFTED
so the optimum sits away from the origin and off the box centre (SPEC §6: the printed
CTS equations pull toward the origin, so no algorithm is judged at the origin alone).

Thresholds are set from measured medians/maxima (5 seeds) with a margin of about an
order of magnitude; they check the order reached, not exact outputs. ``limit`` for the
canonical ABC is ``SN * D / 2`` (Karaboga's usual setting); Table 4's ``limit = 5`` is
tested separately (it abandons sources after 5 one-dimensional failures and reaches only
~1e-4 of the initial value on Sphere-10).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uah_jax import optim, testfns

PLACES = ("origin", "shifted")


def best(name, fn, dim, place, sn, iters, seeds=3, **cfg):
    lo, hi = testfns.box(fn, dim)
    data = jnp.zeros(dim) if place == "origin" else testfns.default_shift(fn, dim)
    if name == "abc":
        cfg.setdefault("limit", sn * dim // 2)
    keys = jax.random.split(jax.random.key(42), seeds)
    r = optim.solve_many(name, keys, testfns.FUNCTIONS[fn], lo, hi, data=data,
                         colony_size=sn, max_iter=iters, **cfg)
    return np.asarray(r.best_f), np.asarray(r.history[:, 0])


# ----------------------------------------------------------------- default (fast) run


@pytest.mark.parametrize("place", PLACES)
def test_sphere10_converges(place):
    f, _ = best("abc", "sphere", 10, place, 30, 300)
    assert np.max(f) < 1e-6
    f, _ = best("cts-abc-anchored", "sphere", 10, place, 30, 300)
    assert np.median(f) < 1e-5 and np.max(f) < 1e-3


def test_sphere10_abc_table4_limit_still_improves():
    f, f0 = best("abc", "sphere", 10, "shifted", 30, 300, limit=5)
    assert np.all(f < 1e-3 * f0)


def test_sphere10_paper_variant_is_origin_biased():
    """As printed, CTS-ABC reaches 0 at the origin but stalls when the optimum is shifted
    (SPEC §6 measured 1e-240 vs 1.6); it still improves on its start there."""
    f_origin, _ = best("cts-abc", "sphere", 10, "origin", 30, 300)
    f_shift, f0 = best("cts-abc", "sphere", 10, "shifted", 30, 300)
    assert np.max(f_origin) < 1e-10
    assert np.all(f_shift < 0.5 * f0)
    assert np.min(f_shift) > 1e3 * max(np.max(f_origin), 1e-30)


# --------------------------------------------------------------------- slow statistics

# (fn, dim) -> max final value per algorithm (None: only "improves by `factor`").
EXPECT = {
    ("sphere", 10): dict(abc=1e-6, anchored=1e-3),
    ("rosenbrock", 10): dict(abc=50.0, anchored=1e3),
    ("rastrigin", 10): dict(abc=1e-2, anchored=20.0),
    ("griewank", 10): dict(abc=0.2, anchored=0.3),
    ("ackley", 10): dict(abc=1e-2, anchored=5.0),
    ("sphere", 30): dict(abc=1e-4, anchored=1e-2),
    ("rosenbrock", 30): dict(abc=500.0, anchored=1e3),
    ("rastrigin", 30): dict(abc=30.0, anchored=150.0),
    ("griewank", 30): dict(abc=0.1, anchored=0.2),
    ("ackley", 30): dict(abc=1.0, anchored=18.0),
}


@pytest.mark.slow
@pytest.mark.parametrize("place", PLACES)
@pytest.mark.parametrize(("fn", "dim"), list(EXPECT))
def test_improves_by_expected_order(fn, dim, place):
    sn, iters = (30, 300) if dim == 10 else (50, 500)
    exp = EXPECT[(fn, dim)]
    f, f0 = best("abc", fn, dim, place, sn, iters)
    assert np.max(f) < exp["abc"], f
    f, f0 = best("cts-abc-anchored", fn, dim, place, sn, iters)
    assert np.max(f) < exp["anchored"], f
    f, f0 = best("cts-abc", fn, dim, place, sn, iters)
    if place == "origin":
        assert np.max(f) < 1e-6, f  # the printed equations' home ground
    else:
        assert np.all(f < 0.9 * f0), (f, f0)  # Ackley starts on its ~20 plateau
