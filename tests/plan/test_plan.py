"""The recommended planner and its encodings: clear paths, determinism, exact counts."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import uah_jax
from uah_jax import optim
from uah_jax.plan import Encoding, decode_theta, encode, encoded_objective, plan_path, plan_paths
from uah_jax.scenario import Scenario, TerrainSpec, Threat

N, M = 8, 2
SMALL = dict(colony_size=20, max_evals=3000)

# Almost all of this file's time is compilation (a planner runs in ~0.1 s once compiled),
# so the tests share compiled programs: one 10-seed batch (``batch10``) serves the
# every-seed and the batch-against-loop tests, and the batched lookups below are jitted
# (one program each, ~1 s) instead of running op by op (a small compilation per
# primitive, ~10 s for a vmapped assess). A jitted function computes the same values.
_decode_many = jax.jit(jax.vmap(decode_theta, in_axes=(0, None)))
_objective_many = jax.jit(jax.vmap(encoded_objective, in_axes=(0, None)))
_lift_many = jax.jit(jax.vmap(uah_jax.plan.lift_path, in_axes=(None, 0)))


@pytest.fixture(scope="module")
def corridor():
    """60 x 60 km, flat; a radar on the S-T line and the map's south edge below it leave
    one corridor, to the north."""
    s = Scenario(name="corridor", bounds=(0.0, 60.0, 0.0, 60.0, 0.0, 1000.0),
                 start=(2.0, 10.0, 50.0), target=(58.0, 10.0, 50.0), cell_km=1.0,
                 terrain=TerrainSpec(style="flat"),
                 threats=(Threat("radar", 30.0, 10.0, radius_km=15.0),))
    return uah_jax.make_problem(s, n_waypoints=N, segment_samples=M)


@pytest.fixture(scope="module")
def batch10(corridor):
    """``plan_paths`` of 10 seeds on the corridor: the keys and the result."""
    keys = jax.random.split(jax.random.key(0), 10)
    return keys, plan_paths(keys, corridor, **SMALL)


@pytest.fixture(scope="module")
def map1_problem(map1):
    return uah_jax.make_problem(map1, n_waypoints=N, segment_samples=M)


def test_clear_on_every_seed(corridor, batch10):
    straight = jax.jit(uah_jax.assess)(corridor, uah_jax.plan.straight_e(corridor))
    assert not bool(straight.clear)
    _, r = batch10
    assert r.E.shape == (10, 2 * N) and r.waypoints.shape == (10, N + 2, 3)
    assert bool(jnp.all(r.assessment.success)), r.assessment.closest
    assert bool(jnp.all(r.assessment.closest > 0))
    np.testing.assert_array_equal(np.asarray(r.n_evals), SMALL["max_evals"])
    assert int(jnp.max(r.n_grads)) == 0
    exact = jax.jit(jax.vmap(uah_jax.path_cost, in_axes=(None, 0)))(corridor, r.E)
    np.testing.assert_allclose(np.asarray(r.cost), np.asarray(exact), rtol=1e-6)


def test_deterministic_per_key_and_batch_equals_loop(corridor, batch10):
    """Bit-exact per key; a batch agrees with the loop to float rounding. XLA fuses the
    batched objective differently (a few of 200 random paths' J differ by ~1 ulp, with or
    without whole_path), and a colony's comparisons can then branch: the plans agree in
    J to 1e-3 and in position to well under a cell, not bit for bit.

    The batch is the shared 10-seed one; its first three seeds are planned one by one
    (one compiled ``plan_path``), and again in chunks of 2 (the last chunk padded).
    The seeds' plans end within these tolerances of one another (one corridor), so each
    run is also matched to its own seed by its first iteration's best J, which differs
    by thousands between seeds and by float rounding between batch and loop."""
    keys, batch = batch10
    for i in range(3):
        one = plan_path(keys[i], corridor, **SMALL)
        again = plan_path(keys[i], corridor, **SMALL)
        np.testing.assert_array_equal(np.asarray(one.E), np.asarray(again.E))
        np.testing.assert_allclose(float(one.cost), float(batch.cost[i]), rtol=1e-3)
        np.testing.assert_allclose(np.asarray(one.E), np.asarray(batch.E[i]), atol=0.5)
        assert bool(one.assessment.success) == bool(batch.assessment.success[i])
        np.testing.assert_allclose(float(one.history[0]), float(batch.history[i, 0]),
                                   rtol=1e-3)
    assert not np.array_equal(np.asarray(batch.E[0]), np.asarray(batch.E[1]))
    chunked = plan_paths(keys[:3], corridor, chunk_size=2, **SMALL)
    np.testing.assert_allclose(np.asarray(chunked.cost), np.asarray(batch.cost[:3]), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(chunked.history[:, 0]),
                               np.asarray(batch.history[:3, 0]), rtol=1e-3)


def test_counts_with_every_stage(corridor):
    far = corridor.replace(field=corridor.field._replace(radius=corridor.field.radius * 0.5))
    r = plan_path(jax.random.key(1), corridor, search_problem=far, restarts=2,
                  polish_evals=401, **SMALL)
    assert int(r.n_evals) <= SMALL["max_evals"]
    # global runs spend their share exactly; +1 re-evaluation; the polish its budget
    assert int(r.n_evals) == 2 * ((SMALL["max_evals"] - 401 - 1) // 2) + 1 + 401
    np.testing.assert_allclose(float(r.cost), float(uah_jax.path_cost(corridor, r.E)),
                               rtol=1e-6)
    assert r.history.ndim == 1 and bool(jnp.all(jnp.diff(r.history) <= 0))


def test_options_off_is_the_papers_search(map1_problem):
    """Identity encoding (eq. 1's E, whole box) + abc, limit 5, the paper's sampled
    reading (whole_path=False): the planner runs exactly optim.solve on path_objective,
    from the first of its split keys."""
    key = jax.random.key(7)
    r = plan_path(key, map1_problem, algorithm="abc", encoding=Encoding(0, "absolute"), limit=5,
                  whole_path=False, **SMALL)
    k_glob, _ = jax.random.split(key)
    ref = optim.solve("abc", jax.random.split(k_glob, 1)[0], uah_jax.path_objective,
                      map1_problem.lower, map1_problem.upper, data=map1_problem, limit=5, **SMALL)
    np.testing.assert_allclose(np.asarray(r.E), np.asarray(ref.best_x), rtol=1e-6)
    assert int(r.n_evals) == int(ref.n_evals)


def test_encodings(map1_problem):
    n = map1_problem.n_waypoints
    ident = encode(map1_problem, Encoding(0, "absolute"))
    E = 0.5 * (map1_problem.lower + map1_problem.upper) + 10.0
    np.testing.assert_allclose(np.asarray(decode_theta(E, ident)), np.asarray(E))
    sine = encode(map1_problem, Encoding(4, "absolute"))
    assert sine.dim == 8
    np.testing.assert_allclose(np.asarray(decode_theta(jnp.zeros(8), sine)),
                               np.asarray(uah_jax.plan.straight_e(map1_problem)), rtol=1e-6)
    ter = encode(map1_problem, Encoding(5, "terrain"))
    thetas = jax.random.uniform(jax.random.key(0), (64, 5), minval=ter.lower, maxval=ter.upper)
    Es = _decode_many(thetas, ter)
    a = uah_jax.assess_many(map1_problem, Es)  # jit(vmap(assess)): one program for 3 uses
    # The terrain rule never collides at the cost's points; between them only the end
    # segments are held to the whole path, and lift_path repairs the rest exactly.
    assert float(jnp.sum(a.terms.g3)) == 0.0
    assert bool(jnp.all(a.clearance[:, [0, -1]] >= -1e-2))
    lifted = _lift_many(map1_problem, Es)
    assert int(jnp.sum(uah_jax.assess_many(map1_problem, lifted).collisions)) == 0
    assert bool(jnp.all(Es[:, n:] <= map1_problem.upper[None, n:]))
    local = encode(map1_problem, Encoding(0, "terrain", 0.01), base=Es[0])
    np.testing.assert_allclose(np.asarray(jax.jit(decode_theta)(jnp.zeros(n), local)),
                               np.asarray(Es[0]), rtol=1e-6)
    # The objective is J plus w2 cv per segment inside a threat's R_max between samples
    # (assess counts those segments) and nothing for the end segments here (they clear).
    f = _objective_many(thetas, ter)
    cv = np.asarray(map1_problem.cv)[np.asarray(map1_problem.field.kind)]
    extra = float(map1_problem.weights[1]) * (np.asarray(a.intrusions) * cv[None, :]).sum(axis=1)
    assert extra.max() > 0  # some random paths do clip a zone
    np.testing.assert_allclose(np.asarray(f), np.asarray(a.cost) + extra, rtol=1e-6)
    plain = encode(map1_problem, Encoding(5, "terrain"), whole_path=False)
    f0 = _objective_many(thetas, plain)
    E0 = _decode_many(thetas, plain)
    np.testing.assert_allclose(np.asarray(f0),
                               np.asarray(uah_jax.assess_many(map1_problem, E0).cost), rtol=1e-6)


def test_bad_options(corridor):
    with pytest.raises(TypeError, match="unknown planner option"):
        plan_path(jax.random.key(0), corridor, colony=3)
    with pytest.raises(ValueError, match="`algorithm`"):
        plan_path(jax.random.key(0), corridor, algorithm="abc+refine")
    with pytest.raises(ValueError, match="`harmonics`"):
        Encoding(-1)
    with pytest.raises(ValueError, match="`local`"):
        Encoding(0, "terrain", 2.0)
    with pytest.raises(ValueError, match="`max_evals`"):
        plan_path(jax.random.key(0), corridor, max_evals=100)
