"""The algorithms a study compares, behind one batched interface at an equal budget.

Every algorithm runs a batch of seeds at a budget of ``evals`` exact objective
evaluations and returns a :class:`Batch`: per seed the final (best) value, the best
point, the best-so-far curve against evaluations, the evaluations and gradient calls
spent, and the iterations to converge (the paper's Tables 5-6).

* every registry entry of :data:`uah_jax.optim.ALGORITHMS` with its defaults (the
  paper's SN = 50 and Table 4's ``limit`` = 5), ``max_evals=evals`` (exact);
* ``planner``: :func:`uah_jax.plan_paths` (path problems only), when it exists;
* peers a user would pick instead, from the optional ``bench`` extra, skipped with a
  note when absent, each with its library's documented default parameters and nothing
  tuned on the study's problems (docs/model.md §9.3):

  - ``evosax-cmaes``, ``evosax-de``, ``evosax-pso``: population SN, searching the unit
    cube mapped onto the box. evosax minimises. DE and PSO start from SN uniform points
    (``evals - SN`` left, ``(evals - SN) // SN`` generations); CMA-ES from a uniform
    mean with ``std_init`` = 0.3 of the cube's side (Hansen's tutorial), ``evals // SN``
    generations. DE: DE/best/1/bin, F = 0.8, CR = 0.9. PSO: w = 0.75, c1 = 1.5,
    c2 = 2.0, zero initial velocities, r1 and r2 drawn once per particle (evosax's
    design, not the per-coordinate draw of most PSOs). Bounds: every candidate is
    clipped into the cube, and that clipped point is evaluated and told; PSO's
    velocity is zeroed on a clipped coordinate (absorbing walls, SPSO 2007);
  - ``pygmo-abc``: pygmo's C++ ``bee_colony`` with its default ``limit`` = 20 and SN
    food sources (test functions only; each seed's run is bound by pygmo's Python
    callback, so the seeds are spread over one process per core), read at exactly
    ``evals`` evaluations although a generation costs 2 SN.
"""

from __future__ import annotations

import functools
import os
import time
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from uah_jax.study import _pygmo

__all__ = ["Batch", "run_algorithm", "available", "PEERS", "DEFAULT_ALGORITHMS", "SN"]

#: Colony / population size of every algorithm (Table 4).
SN = 50
#: Peers from the ``bench`` extra.
PEERS = ("evosax-cmaes", "evosax-de", "evosax-pso", "pygmo-abc")
#: Annealed surrogate temperature of the ``+refine`` entries on path problems.
TEMPERATURE = (1.0, 0.01)


def _registry() -> tuple[str, ...]:
    from uah_jax import optim

    return tuple(optim.ALGORITHMS)


DEFAULT_ALGORITHMS = _registry() + ("planner",) + PEERS


class Batch(NamedTuple):
    """The seeds of one (problem, algorithm) cell, NumPy arrays with a leading ``[N]``.

    Attributes:
        final: ``[N]`` best exact objective value found.
        best_x: ``[N, D]`` where.
        curve: ``[N, G]`` best-so-far at each evaluation count of ``grid``.
        grid: ``[G]`` evaluation counts of the curve.
        n_evals: ``[N]`` exact evaluations spent.
        n_grads: ``[N]`` gradient calls of the surrogate.
        converged_at: ``[N]`` iterations to converge (first iteration whose
            best-so-far is within ``rtol = 1e-3`` of the final value).
        seconds: wall time of the whole batch after compilation, s.
        compile_seconds: wall time of the first (compiling) call minus ``seconds``.
    """

    final: np.ndarray
    best_x: np.ndarray
    curve: np.ndarray
    grid: np.ndarray
    n_evals: np.ndarray
    n_grads: np.ndarray
    converged_at: np.ndarray
    seconds: float
    compile_seconds: float


def available(name: str, problem) -> str | None:
    """``None`` if algorithm ``name`` can run on ``problem``, else the reason it is skipped."""
    if name in _registry():
        return None
    if name == "planner":
        if not problem.is_path:
            return "the planner plans paths only"
        try:
            from uah_jax.plan.planner import plan_paths  # noqa: F401
        except ImportError:
            return "uah_jax.plan_paths is not available in this version"
        return None
    if name.startswith("evosax-"):
        try:
            import evosax  # noqa: F401
        except ImportError:
            return "evosax is not installed (pip install -e '.[bench]')"
        return None
    if name == "pygmo-abc":
        if problem.is_path or problem.name not in _pygmo.np_functions():
            return "pygmo runs on the test functions only (its Python callback is per point)"
        try:
            import pygmo  # noqa: F401
        except ImportError:
            return "pygmo is not installed (pip install -e '.[bench]')"
        return None
    raise ValueError(f"unknown algorithm {name!r}; known: {list(DEFAULT_ALGORITHMS)}")


def eval_grid(evals: int, points: int = 60) -> np.ndarray:
    """``points`` evaluation counts from SN to ``evals`` (the curves' common x axis)."""
    return np.unique(np.linspace(SN, evals, points).round().astype(np.int64))


def on_grid(counts: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Best-so-far ``values [N, T]`` at cumulative evaluation ``counts [N, T]`` read at
    each ``grid`` count (the last value at or before it; the first value before any)."""
    counts = np.asarray(counts)
    values = np.minimum.accumulate(np.asarray(values, np.float64), axis=-1)
    out = np.empty((values.shape[0], grid.shape[0]))
    for i in range(values.shape[0]):
        idx = np.searchsorted(counts[i], grid, side="right") - 1
        out[i] = values[i, np.clip(idx, 0, None)]
    return out


def _timed(fn: Callable) -> tuple[Any, float, float]:
    """Runs ``fn`` once: ``(result, seconds, compile_seconds)``, where ``compile_seconds``
    is the time JAX reports spending on tracing, lowering and compiling during the call
    (:class:`uah_jax._clock.CompileClock`) and ``seconds`` the rest of the wall time.

    One run instead of a compiling run plus a timed one halves a study's time; a cell
    whose program is already compiled reports ``compile_seconds`` ~0.
    """
    from uah_jax._clock import CompileClock

    with CompileClock() as clock, clock.section() as t:
        out = jax.block_until_ready(fn())
    return out, t.run_s, t.compile_s


def run_algorithm(name: str, problem, keys, evals: int, *, devices=None,
                  chunk_size: int | None = None) -> Batch:
    """Runs algorithm ``name`` on ``problem`` for every key at a budget of ``evals``.

    Args:
        name: a registry entry, ``"planner"`` or a peer (:data:`PEERS`).
        problem: a :class:`~uah_jax.study.problems.StudyProblem`.
        keys: ``[N]`` typed PRNG keys (one per seed; the same keys for every algorithm,
            so seeds pair across algorithms).
        evals: the evaluation budget per seed.
        devices: shard the seeds over devices (:func:`uah_jax.optim.solve_many`, and
            :func:`uah_jax.optim.map_seeds` for the planner and evosax; pygmo runs on
            the host, its seeds spread over one process per core).
        chunk_size: passed to :func:`uah_jax.optim.solve_many`.

    Raises:
        ValueError: an unknown name, or one that cannot run on ``problem``
            (:func:`available` says why).
    """
    why = available(name, problem)
    if why is not None:
        raise ValueError(f"{name} cannot run on {problem.name}: {why}")
    if name in _registry():
        return _run_registry(name, problem, keys, evals, devices, chunk_size)
    if name == "planner":
        return _run_planner(problem, keys, evals, devices)
    if name.startswith("evosax-"):
        return _run_evosax(name, problem, keys, evals, devices)
    return _run_pygmo(problem, keys, evals)  # host processes: no devices


def _run_registry(name, problem, keys, evals, devices, chunk_size) -> Batch:
    from uah_jax import optim

    cfg = dict(colony_size=SN, max_evals=int(evals))
    if name.endswith("+refine") and problem.smooth is not None:
        cfg.update(smooth=problem.smooth, temperature=TEMPERATURE)
    fn = functools.partial(optim.solve_many, name, keys, problem.objective, problem.lower,
                           problem.upper, data=problem.data, devices=devices,
                           chunk_size=chunk_size, **cfg)
    r, sec, comp = _timed(fn)
    counts = np.asarray(r.info.n_evals)
    steps = r.history.shape[1] - counts.shape[1]
    if steps:  # refinement: one exact evaluation per step after the colony
        counts = np.concatenate([counts, counts[:, -1:] + np.arange(1, steps + 1)], axis=1)
    grid = eval_grid(evals)
    return Batch(np.asarray(r.best_f, np.float64), np.asarray(r.best_x),
                 on_grid(counts, np.asarray(r.history), grid), grid,
                 np.asarray(r.n_evals), np.asarray(r.n_grads),
                 np.asarray(r.converged_at), sec, comp)


def _run_planner(problem, keys, evals, devices=None) -> Batch:
    """:func:`uah_jax.plan_paths` at ``max_evals=evals``. Its history is per colony
    iteration; the curve spreads it evenly over the evaluations spent (an approximation
    of the x axis: every iteration of a colony costs about the same)."""
    from uah_jax.optim import converged_at
    from uah_jax.plan.planner import plan_paths

    fn = functools.partial(plan_paths, keys, problem.problem, max_evals=int(evals),
                           devices=devices)
    r, sec, comp = _timed(fn)
    hist = np.asarray(r.history, np.float64)
    n_evals = np.asarray(r.n_evals)
    counts = np.linspace(1.0 / hist.shape[1], 1.0, hist.shape[1])[None, :] * n_evals[:, None]
    grid = eval_grid(evals)
    return Batch(np.asarray(r.cost, np.float64), np.asarray(r.E),
                 on_grid(counts, hist, grid), grid, n_evals, np.asarray(r.n_grads),
                 np.asarray(converged_at(hist)), sec, comp)


# ------------------------------------------------------------------------------ evosax
#
# evosax's conventions (read from its source, 0.3.x): ``tell`` minimises the raw fitness
# (these strategies' fitness shaping is the identity); DE and PSO take the evaluated initial
# population in ``init(key, population, fitness, params)`` (PSO seeds its personal bests
# from it, with zero velocities); CMA-ES takes a mean. None of them handles bounds.

#: CMA-ES initial step size in the unit cube: sigma0 = 0.3 (b - a) with x0 uniform in the
#: box (Hansen, "The CMA Evolution Strategy: A Tutorial", 2016, appendix A).
CMAES_STD_INIT = 0.3


def _evosax_strategy(name: str, dim: int):
    from evosax.algorithms import CMA_ES, PSO, DifferentialEvolution

    cls = {"evosax-cmaes": CMA_ES, "evosax-de": DifferentialEvolution, "evosax-pso": PSO}[name]
    return cls(population_size=SN, solution=jnp.zeros(dim))


def _evosax_params(name: str, es):
    """evosax's documented defaults (``es.default_params``); CMA-ES's ``std_init`` is
    :data:`CMAES_STD_INIT` (its default 1.0 is the width of the whole unit cube)."""
    params = es.default_params
    if name == "evosax-cmaes":
        params = params.replace(std_init=CMAES_STD_INIT)
    return params


def _into_cube(name: str, u, state):
    """Bound handling after ``ask``: ``u [SN, D]`` clipped into the unit cube, and the
    clipped points are the ones evaluated and told (so a strategy's population is the
    points it was scored on). For PSO, whose state also holds velocities, a clipped
    coordinate's velocity is set to 0 (SPSO 2007's absorbing walls); kept, it would go on
    pushing the particle into the wall for several generations."""
    uc = jnp.clip(u, 0.0, 1.0)
    if name == "evosax-pso":
        state = state.replace(velocity=jnp.where(uc == u, state.velocity, 0.0))
    return uc, state


@functools.partial(jax.jit, static_argnames=("name", "objective", "gens"))
def _evosax_batch(keys, lower, upper, data, *, name, objective, gens):
    dim = lower.shape[0]
    es = _evosax_strategy(name, dim)
    params = _evosax_params(name, es)
    width = upper - lower

    def f_of(u):
        x = lower + jnp.clip(u, 0.0, 1.0) * width
        f = jax.vmap(objective, in_axes=(0, None))(x, data)
        return jnp.where(jnp.isfinite(f), f, jnp.inf)

    def one(key):
        k_init, k_run = jax.random.split(key)  # (these strategies' init draws nothing)
        if name == "evosax-cmaes":
            state = es.init(k_init, jax.random.uniform(k_init, (dim,)), params)
            best0 = jnp.inf
            n0 = 0
        else:
            pop = jax.random.uniform(k_init, (SN, dim))
            fit = f_of(pop)
            state = es.init(k_init, pop, fit, params)
            best0 = jnp.min(fit)
            n0 = SN

        def body(carry, k):
            state, best = carry
            k_ask, k_tell = jax.random.split(k)
            u, state = es.ask(k_ask, state, params)
            u, state = _into_cube(name, u, state)
            fit = f_of(u)
            state, _ = es.tell(k_tell, u, fit, state, params)
            i = jnp.argmin(fit)
            better = fit[i] < best[0]
            best = (jnp.where(better, fit[i], best[0]),
                    jnp.where(better, lower + u[i] * width, best[1]))
            return (state, best), best[0]

        init_best = (jnp.asarray(best0, lower.dtype), lower + 0.5 * width)
        (_, best), hist = jax.lax.scan(body, (state, init_best), jax.random.split(k_run, gens))
        return best[0], best[1], hist, n0

    f, x, hist, n0 = jax.vmap(one)(keys)
    return f, x, hist, n0


def _run_evosax(name, problem, keys, evals, devices=None) -> Batch:
    from uah_jax.optim import map_seeds

    if name == "evosax-cmaes":
        # Not split: on forced CPU devices its batched eigh (a LAPACK call that uses the
        # host thread pool) hangs once each device holds more than a few seeds (seen
        # with 2 devices on 2 cores at >= 16 seeds; 4 seeds ran).
        devices = None
    gens_budget = int(evals) - (0 if name == "evosax-cmaes" else SN)
    gens = max(1, gens_budget // SN)
    fn = functools.partial(map_seeds, _evosax_batch, keys, problem.lower, problem.upper,
                           problem.data, devices=devices, name=name,
                           objective=problem.objective, gens=gens)
    with jax.numpy_rank_promotion("allow"):  # evosax broadcasts [D] against [SN, D]
        (f, x, hist, n0), sec, comp = _timed(fn)
    n0 = np.asarray(n0)
    counts = n0[:, None] + SN * np.arange(1, gens + 1)[None, :]
    grid = eval_grid(evals)
    hist = np.asarray(hist, np.float64)
    from uah_jax.optim import converged_at

    return Batch(np.asarray(f, np.float64), np.asarray(x), on_grid(counts, hist, grid), grid,
                 counts[:, -1], np.zeros(len(n0), np.int64),
                 np.asarray(converged_at(np.asarray(hist))), sec, comp)


# ------------------------------------------------------------------------------- pygmo


def _run_pygmo(problem, keys: Sequence, evals, workers: int | None = None) -> Batch:
    """pygmo's ``bee_colony`` with its defaults (``limit`` = 20 trials) and ``SN`` food
    sources; it spends ``2 SN`` evaluations a generation, so it runs enough generations to
    pass the budget and is read at exactly ``evals`` (:class:`~uah_jax.study._pygmo.
    PygmoUDP`). The seeds run in ``workers`` processes (default: one per core this
    process may use), since pygmo's Python fitness holds the GIL."""
    from uah_jax.optim import converged_at, n_iter_for

    fn = _pygmo.np_functions()[problem.name]
    shift = np.asarray(problem.data.shift, np.float64)
    lo, hi = np.asarray(problem.lower, np.float64), np.asarray(problem.upper, np.float64)
    mid = 0.5 * (lo + hi)
    want = float(problem.objective(jnp.asarray(mid, jnp.float32), problem.data))
    if not np.isclose(fn(mid, shift), want, rtol=1e-4, atol=1e-4):  # the twins agree
        raise RuntimeError(f"NumPy {problem.name} disagrees with uah_jax.testfns")
    evals = int(evals)
    gens = n_iter_for(SN, None, evals)
    seeds = np.asarray(jax.random.key_data(keys))[:, -1].astype(np.int64) % (2**31)
    if workers is None:
        workers = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
            os.cpu_count() or 1)
    t0 = time.perf_counter()
    runs = _pygmo.run_seeds(problem.name, shift, lo, hi, evals, gens, SN, seeds, workers)
    finals = [r[0] for r in runs]
    xs = [r[1] for r in runs]
    traces = [r[2] for r in runs]
    gen_best = [r[3] for r in runs]
    sec = time.perf_counter() - t0
    n_evals = np.array([len(t) for t in traces])
    width = n_evals.max()
    vals = np.array([np.pad(t, (0, width - len(t)), mode="edge") for t in traces])
    counts = np.broadcast_to(np.arange(1, width + 1), vals.shape)
    per_gen = np.array([np.pad(g, (0, max(map(len, gen_best)) - len(g)), mode="edge")
                        for g in gen_best])
    grid = eval_grid(evals)
    return Batch(np.asarray(finals), np.stack(xs), on_grid(counts, vals, grid), grid,
                 n_evals, np.zeros(len(seeds), np.int64),
                 np.asarray(converged_at(per_gen)), sec, 0.0)
