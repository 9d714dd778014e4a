"""Gradient refinement (SPEC §6): projected optax steps, exact-cost safeguard."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from uah_jax import optim, testfns

D = 6
LOWER, UPPER = testfns.box("rosenbrock", D)
SHIFT = testfns.default_shift("rosenbrock", D)


def soft_abs_sum(x, shift, temperature):
    """A surrogate of sum |x - shift| that becomes exact as temperature -> 0."""
    z = x - shift
    return jnp.sum(temperature * jnp.logaddexp(z / temperature, -z / temperature))


def abs_sum(x, shift):
    return jnp.sum(jnp.abs(x - shift))


def test_improves_perturbed_optimum(key):
    x0 = SHIFT + 0.05 * jax.random.normal(key, (D,))
    r = optim.refine(testfns.rosenbrock, x0, LOWER, UPPER, steps=300, data=SHIFT, lr=1e-3)
    assert r.history.shape == (300,) and r.loss.shape == (300,)
    assert float(r.f) < 0.1 * float(r.f0)
    assert int(r.n_grads) == 300 and int(r.n_evals) == 301
    assert np.all(np.diff(np.asarray(r.history)) <= 0)


def test_never_worse_than_start(key):
    """On a rugged function from a near-optimal start, gradients may lead uphill; the
    exact cost of the result is never above the start's."""
    lo, hi = testfns.box("rastrigin", D)
    shift = testfns.default_shift("rastrigin", D)
    x0s = shift[None, :] + 0.02 * jax.random.normal(key, (16, D))
    res = jax.vmap(lambda x0: optim.refine(testfns.rastrigin, x0, lo, hi, steps=20,
                                           data=shift, lr=5e-2))(x0s)
    f0 = jax.vmap(testfns.rastrigin, in_axes=(0, None))(x0s, shift)
    np.testing.assert_allclose(np.asarray(res.f0), np.asarray(f0), rtol=1e-6)
    assert np.all(np.asarray(res.f) <= np.asarray(res.f0))
    # where nothing better was found, the start itself is returned
    same = np.asarray(res.f) == np.asarray(res.f0)
    np.testing.assert_array_equal(np.asarray(res.x)[same], np.asarray(x0s)[same])


def test_projection_onto_box():
    # the optimum of the shifted sphere lies outside the box: the result sits on the face
    lo, hi = -jnp.ones(3), jnp.ones(3)
    r = optim.refine(testfns.sphere, jnp.zeros(3), lo, hi, steps=200,
                     data=jnp.asarray([3.0, 0.5, -3.0]), lr=5e-2)
    np.testing.assert_allclose(np.asarray(r.x), [1.0, 0.5, -1.0], atol=1e-2)
    assert np.all(np.abs(np.asarray(r.x)) <= 1.0)


def test_annealed_temperature_surrogate(key):
    x0 = SHIFT + 1.0
    r = optim.refine(abs_sum, x0, LOWER, UPPER, smooth=soft_abs_sum, steps=200,
                     data=SHIFT, temperature=(1.0, 1e-3), lr=1e-2)
    assert float(r.f) < 0.05 * float(r.f0)


def test_custom_optimizer():
    opt = optax.sgd(1e-4)  # acts on box-normalised coordinates
    x0 = SHIFT + 0.05
    r = optim.refine(testfns.sphere, x0, LOWER, UPPER, steps=50, optimizer=opt, data=SHIFT)
    assert float(r.f) < float(r.f0)


def test_refine_errors():
    with pytest.raises(ValueError, match=r"`steps` \(=0\)"):
        optim.refine(testfns.sphere, jnp.zeros(D), LOWER, UPPER, steps=0)
    with pytest.raises(ValueError, match="`x0` must have"):
        optim.refine(testfns.sphere, jnp.zeros(D + 1), LOWER, UPPER)


@pytest.mark.parametrize("name", ["abc+refine", "cts-abc-anchored+refine"])
def test_refine_composition_improves_colony(name, key):
    lo, hi = testfns.box("rosenbrock", D)
    cfg = dict(colony_size=10, max_iter=30, refine_steps=50, refine_lr=1e-3)
    r = optim.solve(name, key, testfns.rosenbrock, lo, hi, data=SHIFT, **cfg)
    colony_best = float(r.info.best_f[-1])
    assert float(r.best_f) <= colony_best
    assert r.history.shape == (80,)
    assert int(r.n_grads) == 50
    np.testing.assert_allclose(float(r.best_f), float(testfns.rosenbrock(r.best_x, SHIFT)),
                               rtol=1e-5)


def test_colony_x_is_where_the_refinement_started(key):
    """``colony_x`` / ``colony_f``: the plain entry's result for the same colony (the
    refinement's budget taken out of ``max_evals``, the scan length of the whole
    budget), then refined by ``optim.refine`` from it; without refinement, the best."""
    lo, hi = testfns.box("rosenbrock", D)
    cfg = dict(colony_size=10, refine_lr=1e-3)
    keys = jax.random.split(key, 3)
    r = optim.solve_many("cts-abc-anchored+refine", keys, testfns.rosenbrock, lo, hi,
                         data=SHIFT, max_evals=600, refine_steps=40, **cfg)
    n_iter = r.info.best_f.shape[1]
    plain = optim.solve_many("cts-abc-anchored", keys, testfns.rosenbrock, lo, hi, data=SHIFT,
                             max_evals=560, max_iter=n_iter, colony_size=10)
    np.testing.assert_array_equal(np.asarray(r.colony_x), np.asarray(plain.best_x))
    np.testing.assert_array_equal(np.asarray(r.colony_f), np.asarray(plain.best_f))
    np.testing.assert_array_equal(np.asarray(r.colony_f), np.asarray(r.history[:, n_iter - 1]))
    for i in range(3):
        np.testing.assert_allclose(float(r.colony_f[i]),
                                   float(testfns.rosenbrock(r.colony_x[i], SHIFT)), rtol=1e-5)
        assert float(r.best_f[i]) <= float(r.colony_f[i])
    one = optim.refine(testfns.rosenbrock, r.colony_x[0], lo, hi, steps=40, data=SHIFT,
                       lr=1e-3)
    np.testing.assert_allclose(np.asarray(one.x), np.asarray(r.best_x[0]), rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(plain.colony_x), np.asarray(plain.best_x))
