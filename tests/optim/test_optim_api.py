"""Registry-wide properties of the optimisers (paper sec. 4; docs/model.md, optimisers).

Every test loops over ``uah_jax.optim.ALGORITHMS`` with one tiny shared config, so each
algorithm compiles once for ``solve`` and once for ``solve_many``.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uah_jax import optim, testfns

NAMES = sorted(optim.ALGORITHMS)
D = 5
SN = 10
ITERS = 12
STEPS = 8  # refinement steps for the "+refine" entries
LOWER = -5.0 * jnp.ones(D)
UPPER = 5.0 * jnp.ones(D)
SHIFT = jnp.asarray([1.5, -2.0, 0.7, 2.5, -1.0])

TRACES = {"n": 0}


def counted_sphere(x, shift):
    """Shifted sphere that counts how often it is traced (Python side effect)."""
    TRACES["n"] += 1
    return jnp.sum((x - shift) ** 2)


def config(name):
    cfg = dict(colony_size=SN, max_iter=ITERS)
    if name.endswith("+refine"):
        cfg["refine_steps"] = STEPS
    return cfg


def run(name, key, shift=SHIFT, **extra):
    return optim.solve(name, key, counted_sphere, LOWER, UPPER, data=shift,
                       **config(name), **extra)


def n_hist(name):
    return ITERS + (STEPS if name.endswith("+refine") else 0)


@pytest.mark.parametrize("name", NAMES)
def test_shapes_and_finite(name, key):
    r = run(name, key)
    assert r.best_x.shape == (D,)
    assert r.best_f.shape == ()
    assert r.history.shape == (n_hist(name),)
    assert r.info.best_f.shape == (ITERS,)
    assert r.n_evals.dtype == jnp.int32 and r.converged_at.dtype == jnp.int32
    assert np.all(np.isfinite(np.asarray(r.history)))
    assert np.all(np.asarray(r.best_x) >= -5.0) and np.all(np.asarray(r.best_x) <= 5.0)
    np.testing.assert_allclose(float(r.best_f), float(testfns.sphere(r.best_x, SHIFT)),
                               rtol=1e-6)
    assert float(r.best_f) == float(r.history[-1])
    assert 1 <= int(r.converged_at) <= n_hist(name)


@pytest.mark.parametrize("name", NAMES)
def test_deterministic_and_key_dependent(name, key):
    a, b = run(name, key), run(name, key)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    c = run(name, jax.random.key(1))
    assert not np.array_equal(np.asarray(a.best_x), np.asarray(c.best_x))


@pytest.mark.parametrize("name", NAMES)
def test_best_so_far_never_increases(name, key):
    h = np.asarray(run(name, key).history)
    assert np.all(np.diff(h) <= 0)


@pytest.mark.parametrize("name", NAMES)
def test_evaluation_count_is_analytic(name, key):
    """init SN + 2 SN per iteration + one per fired scout (+ refinement steps)."""
    r = run(name, key)
    scouts = np.asarray(r.info.n_scouts)
    assert np.all(scouts >= 0) and np.all(scouts <= SN)
    if optim.ALGORITHMS[name].run is optim.abc.run:
        assert np.all(scouts <= 1)  # canonical ABC: at most one scout per iteration
    expected = SN + ITERS * 2 * SN + int(scouts.sum())
    per_iter = np.diff(np.concatenate([[SN], np.asarray(r.info.n_evals)]))
    np.testing.assert_array_equal(per_iter, 2 * SN + scouts)
    refine = STEPS if name.endswith("+refine") else 0
    assert int(r.n_evals) == expected + refine
    assert int(r.n_grads) == refine


@pytest.mark.parametrize("name", NAMES)
def test_max_evals_respected_exactly(name, key):
    """The budget is a traced argument: no new compile, exact count, frozen colony."""
    budget = 173  # the config's 12 iterations would spend 250 + scouts
    r = run(name, key, max_evals=budget)
    assert int(r.n_evals) == budget
    assert np.all(np.asarray(r.info.n_evals) <= budget)
    spent = np.asarray(r.info.n_evals)
    first = int(np.argmax(spent == spent[-1]))
    assert first < ITERS - 1
    assert np.all(np.diff(np.asarray(r.info.best_f)[first:]) == 0)
    refine = STEPS if name.endswith("+refine") else 0
    assert int(r.info.n_evals[-1]) == budget - refine


@pytest.mark.parametrize("name", ["abc", "cts-abc+refine"])
def test_max_evals_sets_scan_length(name, key):
    budget = 211
    cfg = dict(colony_size=SN, max_evals=budget)
    refine = STEPS if name.endswith("+refine") else 0
    if refine:
        cfg["refine_steps"] = STEPS
    r = optim.solve(name, key, counted_sphere, LOWER, UPPER, data=SHIFT, **cfg)
    assert int(r.n_evals) == budget
    # ceil((budget - SN) / (2 SN)) iterations, the fewest that can spend the whole budget,
    # with or without refinement (so both share one colony program); with refinement the
    # colony stops at its share, budget - refine, and idles for the rest of the scan.
    assert r.info.n_evals.shape == (-(-(budget - SN) // (2 * SN)),)
    assert int(r.info.n_evals[-1]) == budget - refine
    assert r.history.shape == (r.info.n_evals.shape[0] + refine,)


@pytest.mark.parametrize("name", NAMES)
def test_solve_many_matches_loop(name, key):
    keys = jax.random.split(key, 3)
    many = optim.solve_many(name, keys, counted_sphere, LOWER, UPPER, data=SHIFT,
                            **config(name))
    assert many.best_x.shape == (3, D) and many.history.shape == (3, n_hist(name))
    assert many.info.n_scouts.shape == (3, ITERS)
    for i in range(3):
        one = run(name, keys[i])
        # XLA may vectorise a batch differently: compare early history, float32 tolerance.
        np.testing.assert_allclose(np.asarray(many.history[i, :3]), np.asarray(one.history[:3]),
                                   rtol=1e-4, atol=1e-6)
    again = optim.solve_many(name, keys, counted_sphere, LOWER, UPPER, data=SHIFT,
                             **config(name))
    np.testing.assert_array_equal(np.asarray(many.history), np.asarray(again.history))


@pytest.mark.parametrize("name", ["abc", "cts-abc-anchored+refine"])
def test_new_data_does_not_recompile(name, key):
    cfg = config(name)
    optim.solve(name, key, counted_sphere, LOWER, UPPER, data=SHIFT, **cfg)
    traced = TRACES["n"]
    assert traced > 0
    r = optim.solve(name, key, counted_sphere, LOWER, UPPER, data=SHIFT + 0.5, **cfg)
    optim.solve(name, jax.random.key(7), counted_sphere, LOWER, UPPER, data=-SHIFT, **cfg)
    assert TRACES["n"] == traced
    assert float(r.best_f) == pytest.approx(float(testfns.sphere(r.best_x, SHIFT + 0.5)),
                                            rel=1e-5)
    keys = jax.random.split(key, 3)
    optim.solve_many(name, keys, counted_sphere, LOWER, UPPER, data=SHIFT, **cfg)
    traced = TRACES["n"]
    optim.solve_many(name, keys, counted_sphere, LOWER, UPPER, data=2 * SHIFT, **cfg)
    assert TRACES["n"] == traced


def nan_objective(x):
    return jnp.where(x[0] > 0, jnp.nan, jnp.sum(x**2))


@pytest.mark.parametrize("name", ["cts-abc-anchored"])
def test_nan_cost_is_never_selected(name, key):
    r = optim.solve(name, key, nan_objective, LOWER, UPPER, colony_size=SN, max_iter=ITERS)
    assert np.isfinite(float(r.best_f)) and float(r.best_x[0]) <= 0


def test_converged_at():
    h = jnp.asarray([10.0, 5.0, 1.0005, 1.0002, 1.0])
    assert int(optim.converged_at(h, rtol=1e-3)) == 3
    assert int(optim.converged_at(h, rtol=0.0, atol=0.0)) == 5
    assert int(optim.converged_at(jnp.full((4,), jnp.inf))) == 1
    np.testing.assert_array_equal(np.asarray(optim.converged_at(jnp.stack([h, h]))), [3, 3])


def test_registry_names():
    assert set(optim.ALGORITHMS) == {
        "abc", "cts-abc", "cts-abc-anchored",
        "abc+refine", "cts-abc+refine", "cts-abc-anchored+refine",
    }
    assert optim.ALGORITHMS["cts-abc"].variant == "paper"
    assert optim.ALGORITHMS["cts-abc-anchored"].variant == "anchored"


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        (dict(name="pso"), ValueError, r"`name` \(='pso'\)"),
        (dict(colony_size=1), ValueError, r"`colony_size` \(=1\)"),
        (dict(max_iter=0), ValueError, r"`max_iter` \(=0\)"),
        (dict(max_evals=5), ValueError, r"`max_evals` \(=5\)"),
        (dict(tau1=0.5), TypeError, r"unknown option\(s\) \['tau1'\] for 'abc'; accepted: "
                                    r"\['colony_size', 'max_iter', 'limit'"),
        (dict(limit=-1), ValueError, r"`limit` \(=-1\) must be >= 0"),
        (dict(limit=2.5), ValueError, r"`limit` \(=2.5\) must be an integer"),
        (dict(name="cts-abc", tau1=float("nan")), ValueError, r"`tau1` \(=nan\) must be finite"),
        (dict(name="cts-abc", tau2="big"), TypeError, r"`tau2` \(='big'\) must be a real"),
        (dict(rtol=-1.0), ValueError, r"`rtol` \(=-1.0\) must be >= 0"),
        (dict(name="abc+refine", refine_lr=0.0), ValueError, r"`refine_lr` \(=0.0\) must be > 0"),
        (dict(name="cts-abc", variant="anchored"), TypeError, r"unknown option\(s\) \['variant'\]"),
        (dict(init=lambda k, lo, hi, n, d: jnp.zeros((n + 1, D))), ValueError,
         r"`init` must return shape \(10, 5\)"),
        (dict(init=lambda k, lo, hi: jnp.zeros((5, D))), TypeError,
         r"`init` must accept \(key, lower, upper, colony_size, data\)"),
        (dict(name="cts-abc", m=10), ValueError, r"`m` \(=10\)"),
        (dict(lower=UPPER), ValueError, r"`lower` must be < `upper`"),
        (dict(lower=-jnp.ones(D + 1)), ValueError, r"same length"),
        (dict(lower=jnp.full(D, -jnp.inf)), ValueError, r"finite"),
        (dict(key=jnp.zeros(3)), TypeError, r"`key` must be a typed key"),
    ],
)
def test_errors(kwargs, exc, match):
    args = dict(name="abc", key=jax.random.key(0), objective=testfns.sphere, lower=LOWER,
                upper=UPPER, colony_size=SN, max_iter=ITERS)
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        optim.solve(**args)


def test_objective_must_return_scalar(key):
    with pytest.raises(ValueError, match="must return a scalar"):
        optim.solve("abc", key, lambda x: x, LOWER, UPPER, colony_size=SN, max_iter=2)


def test_raw_uint32_keys_accepted():
    r = optim.solve("abc", jax.random.PRNGKey(0), counted_sphere, LOWER, UPPER, data=SHIFT,
                    **config("abc"))
    t = run("abc", jax.random.wrap_key_data(jax.random.PRNGKey(0)))
    np.testing.assert_array_equal(np.asarray(r.history), np.asarray(t.history))


def test_solve_many_chunked_matches_unchunked(key):
    keys = jax.random.split(key, 5)  # 5 seeds in chunks of 2: padded to 6, padding dropped
    a = optim.solve_many("abc", keys, counted_sphere, LOWER, UPPER, data=SHIFT, **config("abc"))
    b = optim.solve_many("abc", keys, counted_sphere, LOWER, UPPER, data=SHIFT,
                         chunk_size=2, **config("abc"))
    assert b.history.shape == (5, ITERS) and b.best_x.shape == (5, D)
    np.testing.assert_allclose(np.asarray(a.history[:, :3]), np.asarray(b.history[:, :3]),
                               rtol=1e-4, atol=1e-6)
    with pytest.raises(ValueError, match=r"`chunk_size` \(=0\)"):
        optim.solve_many("abc", keys, counted_sphere, LOWER, UPPER, data=SHIFT, chunk_size=0,
                         **config("abc"))


# ------------------------------------------------------------ registry and traced params


def test_registry_options_derive_from_config_and_params_fields():
    """The accepted options are the config and params classes' fields (no hand-kept list)."""
    import dataclasses

    for name, algo in optim.ALGORITHMS.items():
        fields = {f.name for f in dataclasses.fields(algo.config)} - {"variant"}
        fields |= set(algo.params._fields) - {"anchored"}
        assert fields <= set(algo.options), name
        assert "variant" not in algo.options and "anchored" not in algo.options, name
        assert ("refine_steps" in algo.options) == name.endswith("+refine")
    assert "tau1" in optim.ALGORITHMS["cts-abc"].options
    assert "tau1" not in optim.ALGORITHMS["abc"].options


def test_both_cts_readings_run_one_compiled_program(key):
    """``cts-abc`` and ``cts-abc-anchored`` at the same sizes share one compiled program
    (the reading is traced data), and each equals a direct run of ``cts_abc.run`` with
    its reading fixed statically (a separately compiled program: equal up to rounding)."""
    import chex

    from uah_jax.optim import cts_abc

    chex.clear_trace_counter()
    counter = {"n": 0}
    sphere = _fresh_sphere(counter)
    out = {n: optim.solve(n, key, sphere, LOWER, UPPER, data=SHIFT, colony_size=SN,
                          max_iter=ITERS) for n in ("cts-abc", "cts-abc-anchored")}
    first = counter["n"]
    counter["n"] = 0
    again = optim.solve("cts-abc", key, sphere, LOWER, UPPER, data=SHIFT, colony_size=SN,
                        max_iter=ITERS)
    assert counter["n"] <= 1  # at most the eager shape check: no new trace
    np.testing.assert_array_equal(np.asarray(again.history), np.asarray(out["cts-abc"].history))
    assert first > 0
    for name, variant in (("cts-abc", "paper"), ("cts-abc-anchored", "anchored")):
        state, _ = jax.jit(lambda k, v=variant: cts_abc.run(
            k, testfns.sphere, LOWER, UPPER, SHIFT,
            cts_abc.CTSConfig(colony_size=SN, max_iter=ITERS, variant=v)))(key)
        np.testing.assert_allclose(float(out[name].best_f), float(state.best_f), rtol=1e-5,
                                   atol=1e-7)
    assert float(out["cts-abc"].best_f) != float(out["cts-abc-anchored"].best_f)


def test_the_traced_reading_is_a_boolean_and_not_an_entry_option(key):
    import dataclasses

    from uah_jax.optim import cts_abc

    with pytest.raises(TypeError, match="`anchored` must be None or a boolean scalar"):
        cts_abc.CTSParams(anchored=1.0).checked()
    with pytest.raises(TypeError, match=r"unknown option\(s\) \['anchored'\]"):
        optim.solve("cts-abc", key, testfns.sphere, LOWER, UPPER, data=SHIFT, anchored=True)
    # the params' own switch wins over the config's reading
    cfg = cts_abc.CTSConfig(colony_size=SN, max_iter=ITERS, variant="paper")
    a, _ = cts_abc.run(key, testfns.sphere, LOWER, UPPER, SHIFT, cfg,
                       cts_abc.CTSParams(anchored=True))
    b, _ = cts_abc.run(key, testfns.sphere, LOWER, UPPER, SHIFT,
                       dataclasses.replace(cfg, variant="anchored"))
    np.testing.assert_allclose(float(a.best_f), float(b.best_f), rtol=1e-5, atol=1e-7)


def test_configs_validate_themselves():
    """A misspelt variant no longer runs "anchored" silently: the config names it."""
    with pytest.raises(ValueError, match=r"`variant` \(='anchord'\) must be one of "
                                         r"\['paper', 'anchored'\]"):
        optim.CTSConfig(variant="anchord")
    with pytest.raises(ValueError, match=r"`m` \(=3\) must be in \[1, 2\]"):
        optim.CTSConfig(colony_size=3, m=3)
    with pytest.raises(TypeError, match=r"`colony_size` \(=2.5\) must be an integer"):
        optim.ABCConfig(colony_size=2.5)


def _fresh_sphere(counter):
    """A new shifted-sphere function object that counts its traces in ``counter``."""

    def sphere(x, shift):
        counter["n"] += 1
        return jnp.sum((x - shift) ** 2)

    return sphere


@pytest.mark.parametrize(("name", "param", "values"), [
    ("cts-abc-anchored", "tau1", (0.3, 0.5, 0.7)),
    ("cts-abc", "tau2", (0.1, 0.4, 0.9)),
    ("abc", "limit", (1, 5, 50)),
    ("abc+refine", "refine_lr", (1e-3, 1e-2, 3e-2)),
])
def test_numeric_params_reuse_the_compiled_program(name, param, values, key):
    """A Python loop over a numeric parameter compiles once, and the values matter."""
    import chex

    def go(fn, v):
        return optim.solve(name, key, fn, LOWER, UPPER, data=SHIFT, **config(name),
                           **{param: v})

    counter = {"n": 0}
    first = go(_fresh_sphere(counter), values[0])
    per_compile = counter["n"]  # the shape check and the one compilation
    assert per_compile > 0
    # A new function object, then new values for it: no trace beyond the first
    # compilation (chex counts the traces and raises past ``n``).
    chex.clear_trace_counter()
    checked = chex.assert_max_traces(_fresh_sphere({"n": 0}), n=per_compile)
    outs = [go(checked, v) for v in values]
    np.testing.assert_array_equal(np.asarray(outs[0].history), np.asarray(first.history))
    assert len({float(o.history[-1]) for o in outs} | {float(o.best_x[0]) for o in outs}) > 1


def test_vmap_over_tau1_is_one_program_and_equals_the_loop(key):
    """``jax.vmap`` over ``tau1`` (the issue's example) runs and matches a loop of solves."""
    taus = jnp.asarray([0.3, 0.5, 0.7])

    def best(t):
        return optim.solve("cts-abc-anchored", key, testfns.sphere, LOWER, UPPER, data=SHIFT,
                           colony_size=SN, max_iter=ITERS, tau1=t).best_f

    swept = jax.jit(jax.vmap(best))(taus)
    loop = [float(best(float(t))) for t in taus]
    np.testing.assert_allclose(np.asarray(swept), loop, rtol=1e-5, atol=1e-6)
    assert len(set(loop)) == 3


def test_vmap_over_limit(key):
    """``limit`` vmapped: 0 fires the one ABC scout every iteration, a limit no trial
    counter can reach in ITERS iterations (at most 1 + SN tries per iteration) never fires,
    and each row equals a plain solve at that limit."""
    limits = jnp.asarray([0, 5, 1000])

    def one(lim):
        return optim.solve("abc", key, testfns.sphere, LOWER, UPPER, data=SHIFT,
                           colony_size=SN, max_iter=ITERS, limit=lim)

    r = jax.vmap(one)(limits)
    scouts = np.asarray(r.info.n_scouts).sum(axis=1)
    assert scouts[0] == ITERS and scouts[2] == 0
    for i, lim in enumerate((0, 5, 1000)):
        np.testing.assert_array_equal(np.asarray(r.info.n_scouts[i]),
                                      np.asarray(one(lim).info.n_scouts))


# ------------------------------------------------------------------------ the init hook


def _shifted_init(key, lower, upper, colony_size, data):
    """A colony around the (traced) shift, for the hook tests."""
    return data[None, :] + 0.1 * jax.random.normal(key, (colony_size, lower.shape[0]))


def test_default_init_is_eq38_bit_for_bit(key):
    """``init=uniform_init`` (eq. 38 spelled out) gives exactly the default colony."""
    for name in ("abc", "cts-abc"):
        a = optim.solve(name, key, testfns.sphere, LOWER, UPPER, data=SHIFT, **config(name))
        b = optim.solve(name, key, testfns.sphere, LOWER, UPPER, data=SHIFT, **config(name),
                        init=optim.uniform_init)
        np.testing.assert_array_equal(np.asarray(a.history), np.asarray(b.history))
        np.testing.assert_array_equal(np.asarray(a.best_x), np.asarray(b.best_x))


@pytest.mark.parametrize("name", ["abc", "cts-abc-anchored+refine"])
def test_init_hook_is_deterministic_and_counted(name, key):
    cfg = config(name)
    a = optim.solve(name, key, testfns.sphere, LOWER, UPPER, data=SHIFT, init=_shifted_init,
                    **cfg)
    b = optim.solve(name, key, testfns.sphere, LOWER, UPPER, data=SHIFT, init=_shifted_init,
                    **cfg)
    np.testing.assert_array_equal(np.asarray(a.history), np.asarray(b.history))
    scouts = int(np.asarray(a.info.n_scouts).sum())
    steps = STEPS if name.endswith("+refine") else 0
    assert int(a.n_evals) == SN + 2 * SN * ITERS + scouts + steps
    # The initial colony sits at the shift: the first best is far below a uniform colony's.
    u = optim.solve(name, key, testfns.sphere, LOWER, UPPER, data=SHIFT, **cfg)
    assert float(a.history[0]) < 0.1 * float(u.history[0])


def test_init_hook_output_is_clipped_to_the_box(key):
    def outside(key, lower, upper, n, data):
        return jnp.full((n, lower.shape[0]), 100.0)

    r = optim.solve("abc", key, testfns.sphere, LOWER, UPPER, data=SHIFT, init=outside,
                    colony_size=SN, max_iter=1)
    assert float(jnp.max(r.best_x)) <= 5.0


def test_refine_entries_reuse_the_colony_program_and_share_one_refinement(key):
    """``abc+refine`` runs ``abc``'s compiled colony program (same scan length, the
    budget as data) and then one refinement program, which ``cts-abc+refine`` and
    ``cts-abc-anchored+refine`` reuse; the result equals the two steps done by hand
    (``abc`` frozen at its share of the budget, then :func:`optim.refine` from its best)."""
    from uah_jax.optim import api
    from uah_jax.optim.colony import n_iter_for

    keys = jax.random.split(key, 3)
    budget, steps = 400, 30
    base = dict(colony_size=SN, max_evals=budget)
    extra = dict(refine_steps=steps, refine_lr=0.05)
    optim.solve_many("abc", keys, testfns.sphere, LOWER, UPPER, data=SHIFT, **base)
    colonies = api._solve_many_jit._cache_size()
    r = optim.solve_many("abc+refine", keys, testfns.sphere, LOWER, UPPER, data=SHIFT,
                         **base, **extra)
    assert api._solve_many_jit._cache_size() == colonies  # abc's colony program
    optim.solve_many("cts-abc", keys, testfns.sphere, LOWER, UPPER, data=SHIFT, **base)
    colonies = api._solve_many_jit._cache_size()
    refines = api._refine_many_jit._cache_size()
    for name in ("cts-abc+refine", "cts-abc-anchored+refine"):
        optim.solve_many(name, keys, testfns.sphere, LOWER, UPPER, data=SHIFT, **base,
                         **extra)
    assert api._solve_many_jit._cache_size() == colonies
    assert api._refine_many_jit._cache_size() == refines  # abc+refine's refinement
    # by hand: the colony at its share of the budget over the whole budget's scan
    c = optim.solve_many("abc", keys, testfns.sphere, LOWER, UPPER, data=SHIFT,
                         colony_size=SN, max_evals=budget - steps,
                         max_iter=n_iter_for(SN, None, budget))
    np.testing.assert_array_equal(np.asarray(r.history[:, :-steps]), np.asarray(c.history))
    for i in range(len(keys)):
        f = optim.refine(testfns.sphere, c.best_x[i], LOWER, UPPER, steps=steps, data=SHIFT,
                         lr=0.05)
        np.testing.assert_allclose(float(r.best_f[i]), float(f.f), rtol=1e-4)  # rounding
    assert np.all(np.asarray(r.n_evals) == budget)
