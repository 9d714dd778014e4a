"""The study's peers run as their authors intend: evosax's CMA-ES, DE and PSO minimise
from their documented defaults inside the box (checked against a NumPy random search),
PSO's clipped coordinates stop (absorbing walls), and every peer spends exactly the
budget (pygmo's bee_colony too, though a generation of it costs 2 SN evaluations)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uah_jax.study import algorithms, problems

DIM, EVALS, SEEDS = 10, 6000, 1  # one seed: compiling each peer dominates
EVOSAX = ("evosax-cmaes", "evosax-de", "evosax-pso")


@pytest.fixture(scope="module")
def sphere():
    return problems.get_problem("sphere", dim=DIM)


def _np_sphere(problem, x):
    return ((np.asarray(x, np.float64) - np.asarray(problem.data.shift, np.float64)) ** 2).sum(-1)


def _random_search(problem, n, reps=200):
    """Median over ``reps`` runs of the best of ``n`` uniform points of the box (NumPy)."""
    rng = np.random.default_rng(12345)
    lo, hi = np.asarray(problem.lower, np.float64), np.asarray(problem.upper, np.float64)
    return float(np.median([_np_sphere(problem, lo + rng.random((n, lo.size)) * (hi - lo)).min()
                            for _ in range(reps)]))


@pytest.mark.parametrize("name", EVOSAX)
def test_evosax_peer_minimises_far_below_random_search(sphere, name):
    """A 10-D shifted sphere at 6000 evaluations: every final below 0.1 % of a random
    search's median at the same budget (5.6e3 here, itself below the best of SN random
    points, 1.6e4). Correct runs end at 1e-9 (CMA-ES) to about 1.5 (DE, PSO); maximising
    (a sign error) ends near random search, 4e3 or more, and CMA-ES told its unclipped
    samples mostly ends at 2e3 or more."""
    pytest.importorskip("evosax")
    b = algorithms.run_algorithm(name, sphere, jax.random.split(jax.random.key(0), SEEDS),
                                 EVALS)
    assert (b.n_evals == EVALS).all()
    lo, hi = np.asarray(sphere.lower), np.asarray(sphere.upper)
    assert ((b.best_x >= lo) & (b.best_x <= hi)).all()
    np.testing.assert_allclose(b.final, _np_sphere(sphere, b.best_x), rtol=1e-4, atol=1e-6)
    np.testing.assert_array_equal(b.curve[:, -1], b.final)
    assert (np.diff(b.curve, axis=1) <= 0).all()
    initial, random = _random_search(sphere, algorithms.SN), _random_search(sphere, EVALS)
    assert random < initial
    assert (b.final < 1e-3 * random).all(), (b.final, random)


def test_into_cube_clips_and_stops_psos_clipped_coordinates():
    """What each strategy is told lies in the unit cube; PSO's velocity is zeroed on the
    clipped coordinates only (SPSO 2007), and the other strategies' state is untouched."""
    pytest.importorskip("evosax")
    es = algorithms._evosax_strategy("evosax-pso", 3)
    pop = jnp.full((algorithms.SN, 3), 0.5)
    state = es.init(jax.random.key(0), pop, jnp.zeros(algorithms.SN),
                    algorithms._evosax_params("evosax-pso", es))
    v = jnp.arange(1.0, 3 * algorithms.SN + 1).reshape(algorithms.SN, 3)
    state = state.replace(velocity=v)
    u = jnp.full((algorithms.SN, 3), 0.25).at[0, 1].set(1.5).at[1, 2].set(-0.2)
    uc, st = algorithms._into_cube("evosax-pso", u, state)
    want = np.asarray(u).clip(0.0, 1.0)
    np.testing.assert_array_equal(uc, want)
    vel = np.asarray(v).copy()
    vel[0, 1] = vel[1, 2] = 0.0
    np.testing.assert_array_equal(st.velocity, vel)
    for name in ("evosax-cmaes", "evosax-de"):
        uc, st = algorithms._into_cube(name, u, state)
        np.testing.assert_array_equal(uc, want)
        assert st is state


def test_documented_defaults_are_used():
    """evosax's defaults as documented in docs/model.md §9.3 (a changed default in a new
    evosax release shows here), CMA-ES's std_init = 0.3 of the cube."""
    pytest.importorskip("evosax")
    de = algorithms._evosax_params("evosax-de", algorithms._evosax_strategy("evosax-de", 4))
    assert (bool(de.elitism), float(de.crossover_rate), float(de.differential_weight)) == (
        True, 0.9, 0.8)
    pso = algorithms._evosax_params("evosax-pso", algorithms._evosax_strategy("evosax-pso", 4))
    assert (pso.inertia_coeff, pso.cognitive_coeff, pso.social_coeff) == (0.75, 1.5, 2.0)
    cma = algorithms._evosax_params("evosax-cmaes",
                                    algorithms._evosax_strategy("evosax-cmaes", 4))
    assert float(cma.std_init) == algorithms.CMAES_STD_INIT == 0.3


def test_pygmo_abc_spends_exactly_the_budget_and_is_pure_in_the_keys(sphere):
    """1000 evaluations is SN + 9.5 generations of 2 SN: the run is read at exactly 1000;
    the final is the NumPy sphere at the returned point; the same key gives the same run."""
    pytest.importorskip("pygmo")
    keys = jax.random.split(jax.random.key(1), 3)
    b = algorithms.run_algorithm("pygmo-abc", sphere, keys, 1000)
    assert (b.n_evals == 1000).all()
    np.testing.assert_allclose(b.final, _np_sphere(sphere, b.best_x), rtol=1e-12)
    np.testing.assert_array_equal(b.curve[:, -1], b.final)
    assert np.median(b.final) < _random_search(sphere, 1000)
    again = algorithms.run_algorithm("pygmo-abc", sphere, keys[1:], 1000)
    np.testing.assert_array_equal(again.final, b.final[1:])


def test_pygmo_abc_in_worker_processes_equals_one_process(sphere):
    """The seeds spread over 2 (or 5: more than the seeds) worker processes give the very
    runs of one process, in seed order; a worker's failure is an error, not lost seeds."""
    pytest.importorskip("pygmo")
    from uah_jax.study import _pygmo

    keys = jax.random.split(jax.random.key(2), 3)
    one = algorithms._run_pygmo(sphere, keys, 400, workers=1)
    for workers in (2, 5):
        many = algorithms._run_pygmo(sphere, keys, 400, workers=workers)
        np.testing.assert_array_equal(many.final, one.final)
        np.testing.assert_array_equal(many.best_x, one.best_x)
        np.testing.assert_array_equal(many.curve, one.curve)
        np.testing.assert_array_equal(many.converged_at, one.converged_at)
    with pytest.raises(RuntimeError, match="pygmo worker failed"):
        _pygmo.run_seeds("no-such-function", sphere.data.shift, sphere.lower, sphere.upper,
                         400, 4, algorithms.SN, [1, 2], workers=2)
