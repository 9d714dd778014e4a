"""The test functions against hand-written NumPy, and the indexed form a study compiles once."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uah_jax import optim, testfns


def _numpy(name, x, s):
    """Textbook formulas, written out here (shifted: z = x - s; Rosenbrock's optimum at s)."""
    z = x - s
    d = len(z)
    if name == "sphere":
        return sum(v * v for v in z)
    if name == "rosenbrock":
        y = z + 1.0
        return sum(100.0 * (y[i + 1] - y[i] ** 2) ** 2 + (1.0 - y[i]) ** 2 for i in range(d - 1))
    if name == "rastrigin":
        return 10.0 * d + sum(v * v - 10.0 * math.cos(2 * math.pi * v) for v in z)
    if name == "griewank":
        return 1.0 + sum(v * v for v in z) / 4000.0 - math.prod(
            math.cos(v / math.sqrt(i + 1)) for i, v in enumerate(z))
    assert name == "ackley"
    return (-20.0 * math.exp(-0.2 * math.sqrt(sum(v * v for v in z) / d))
            - math.exp(sum(math.cos(2 * math.pi * v) for v in z) / d) + 20.0 + math.e)


@pytest.mark.parametrize("name", list(testfns.FUNCTIONS))
def test_each_function_and_its_indexed_form_equal_numpy(name):
    rng = np.random.default_rng(0)
    b = testfns.BOXES[name]
    x = rng.uniform(-b, b, (4, 7)).astype(np.float32)
    s = np.asarray(testfns.default_shift(name, 7))
    want = [_numpy(name, xi.astype(np.float64), s.astype(np.float64)) for xi in x]
    direct = jax.vmap(testfns.FUNCTIONS[name], in_axes=(0, None))(jnp.asarray(x), s)
    data = testfns.as_indexed(name, s)
    via = jax.jit(jax.vmap(testfns.indexed, in_axes=(0, None)))(jnp.asarray(x), data)
    np.testing.assert_allclose(np.asarray(direct), want, rtol=2e-5, atol=1e-4)
    np.testing.assert_allclose(np.asarray(via), np.asarray(direct), rtol=1e-6, atol=1e-6)
    # the optimum: value 0 at x = shift
    assert abs(float(testfns.indexed(jnp.asarray(s), data))) < 1e-5


def test_one_compiled_solve_serves_every_function():
    """Two functions with different boxes and shifts through the indexed objective: the
    second solve adds no compiled program, and each equals the direct function's solve."""
    from uah_jax.optim import api

    keys = jax.random.split(jax.random.key(1), 3)
    opts = dict(colony_size=8, max_iter=5)
    sizes = []
    for name in ("rastrigin", "griewank"):
        lo, hi = testfns.box(name, 6)
        shift = testfns.default_shift(name, 6)
        r = optim.solve_many("abc", keys, testfns.indexed, lo, hi,
                             data=testfns.as_indexed(name, shift), **opts)
        sizes.append(api._solve_many_jit._cache_size())
        d = optim.solve_many("abc", keys, testfns.FUNCTIONS[name], lo, hi, data=shift, **opts)
        np.testing.assert_allclose(np.asarray(r.best_f), np.asarray(d.best_f), rtol=1e-5,
                                   atol=1e-6)
    # the direct solves add one program each; the indexed one compiled once
    assert sizes[1] - sizes[0] == 1


def test_unknown_function_name_raises():
    with pytest.raises(ValueError, match="unknown test function 'himmelblau'; known: "):
        testfns.as_indexed("himmelblau", jnp.zeros(3))
