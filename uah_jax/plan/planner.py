"""The recommended planner: a registry optimiser on a path encoding, assessed exactly.

:func:`plan_path` runs one of the paper's optimisers (unchanged, by name from
:data:`uah_jax.optim.ALGORITHMS`) on a search vector that decodes to the path E (see
:mod:`uah_jax.plan.encodings`): by default CTS-ABC (anchored) with ``limit = 50`` over 5
sine coefficients of the horizontal track, the altitude following the terrain at the top
of eq. 29's cheapest band, within the paper's budget (SN 50, ~20,000 exact evaluations,
Table 4 / sec. 5). Optional, all off by default:

* ``restarts``: the budget split over independent colonies (best kept);
* ``polish_evals``: a second, local colony around the best path (per-waypoint offsets,
  the ``polish`` encoding), out of the same budget;
* ``search_problem``: search a cheaper problem of the same shapes (e.g. a forecast's
  :meth:`~uah_jax.Forecast.disc_field`) and re-evaluate the result, and polish it, on
  ``problem`` (e.g. the exact :meth:`~uah_jax.Forecast.field`).

Every reported cost is the exact J (eq. 19) on ``problem``, and every exact evaluation
counts in ``n_evals``, whichever problem it was made on. The planner works in either
frame of the planes (:func:`~uah_jax.make_problem`'s ``planes``, docs/model.md §2.2): the
encodings, the repair and the verdict read the decoded map points. ``docs/model.md`` ("Planner
extensions") gives the measurements behind each default.

References:
    Paper sec. 4 (eqs. 38–49, Algorithm 2) for the optimisers; eqs. 19–37 for the cost.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from uah_jax import optim
from uah_jax._checks import check_int, check_optional_int
from uah_jax.cost.problem import Problem, decode
from uah_jax.cost.terms import path_cost
from uah_jax.plan._assess import Assessment, assess
from uah_jax.plan.encodings import Encoding, decode_theta, encode, encoded_objective
from uah_jax.plan.lift import lift_path

__all__ = ["PlanConfig", "PlanResult", "plan_path", "plan_paths"]


@dataclasses.dataclass(frozen=True)
class PlanConfig:
    """Static options of :func:`plan_path` (hashable; each field is a keyword there).

    Attributes:
        algorithm: a key of :data:`uah_jax.optim.ALGORITHMS` (without ``+refine``).
        encoding: the search space (:class:`~uah_jax.plan.encodings.Encoding`).
        colony_size: SN of the global search.
        max_evals: total exact evaluations (global search, polish, re-evaluation).
        limit: abandonment threshold of the global search.
        restarts: independent global colonies sharing the global budget.
        polish_evals: evaluations of the local polish (0: none).
        polish: the polish's encoding (offsets around the best path).
        polish_colony_size: SN of the polish.
        whole_path: make the search see the whole flown path, not only the cost's
            sample points: the encodings' end-segment altitudes and penalty
            (``encode(..., whole_path=True)``) and, before the assessment, the exact
            repair of every segment that dips below terrain + H_safe
            (:func:`~uah_jax.plan.lift.lift_path`). ``False``: the paper's sampled
            reading (the assessment still judges the whole path).
    """

    algorithm: str = "cts-abc-anchored"
    encoding: Encoding = Encoding(5, "terrain")
    colony_size: int = 50
    max_evals: int = 20_000
    limit: int = 50
    restarts: int = 1
    polish_evals: int = 0
    polish: Encoding = Encoding(0, "terrain", 0.02)
    polish_colony_size: int = 10
    whole_path: bool = True

    def __post_init__(self):
        if self.algorithm not in optim.ALGORITHMS or self.algorithm.endswith("+refine"):
            names = sorted(a for a in optim.ALGORITHMS if not a.endswith("+refine"))
            raise ValueError(f"`algorithm` (={self.algorithm!r}) must be one of {names}")
        for name in ("encoding", "polish"):
            if not isinstance(getattr(self, name), Encoding):
                raise TypeError(f"`{name}` must be an Encoding, got "
                                f"{type(getattr(self, name)).__name__}")
        for name, low in (("colony_size", 3), ("restarts", 1), ("limit", 0),
                          ("polish_evals", 0), ("polish_colony_size", 3)):
            check_int(name, getattr(self, name), low)
        if self.polish_evals and self.polish_evals < 2 * self.polish_colony_size + 1:
            raise ValueError(f"`polish_evals` (={self.polish_evals}) must be 0 or >= "
                             f"2 * polish_colony_size + 1 (={2 * self.polish_colony_size + 1})")
        if self.global_evals(True) // self.restarts < 3 * self.colony_size:
            raise ValueError(
                f"`max_evals` (={self.max_evals}) leaves {self.global_evals(True)} evaluations "
                f"for {self.restarts} global run(s) of colony_size={self.colony_size}: each "
                f"needs >= 3 * colony_size")

    def global_evals(self, reevaluate: bool) -> int:
        """Evaluations left to the global search."""
        return self.max_evals - self.polish_evals - int(reevaluate)


class PlanResult(NamedTuple):
    """Outcome of :func:`plan_path` (:func:`plan_paths` adds a leading batch axis).

    Attributes:
        E: ``[2n]`` the best path (eq. 1).
        waypoints: ``[n+2, 3]`` S, p_1..p_n, T (km, km, m).
        assessment: :class:`~uah_jax.Assessment` of ``E`` on ``problem``.
        cost: ``[]`` exact J on ``problem`` (= ``assessment.cost``).
        n_evals: ``[]`` int32 exact evaluations spent (all stages).
        n_grads: ``[]`` int32 gradient evaluations (0: the planner uses none).
        history: ``[T]`` best-so-far J per colony iteration (global, then polish; with
            ``search_problem``, the global part is on the search problem).
    """

    E: jax.Array
    waypoints: jax.Array
    assessment: Assessment
    cost: jax.Array
    n_evals: jax.Array
    n_grads: jax.Array
    history: jax.Array


def _plan_core(key, problem: Problem, search_problem: Problem | None,
               cfg: PlanConfig) -> PlanResult:
    k_glob, k_pol = jax.random.split(key)
    reeval = search_problem is not None
    data = encode(problem if search_problem is None else search_problem, cfg.encoding,
                  whole_path=cfg.whole_path)
    per_run = cfg.global_evals(reeval) // cfg.restarts

    def run(k):
        return optim.solve(cfg.algorithm, k, encoded_objective, data.lower, data.upper,
                           data=data, colony_size=cfg.colony_size, limit=cfg.limit,
                           max_evals=per_run)

    k_runs = jax.random.split(k_glob, cfg.restarts)
    if cfg.restarts == 1:
        # One colony called directly: a vmap over one restart batches the colony's
        # program once more (slower tracing) and leaves layout copies in its loops,
        # which slow every iteration
        runs = jax.tree_util.tree_map(lambda a: a[None], run(k_runs[0]))
    else:
        runs = jax.vmap(run)(k_runs)
    best = jnp.argmin(runs.best_f)
    E = decode_theta(runs.best_x[best], data)
    f = runs.best_f[best]
    history = jnp.min(runs.history, axis=0)
    n_evals = jnp.sum(runs.n_evals)
    if reeval:
        f = path_cost(problem, E)
        n_evals = n_evals + 1
    if cfg.polish_evals:
        local = encode(problem, cfg.polish, base=E, whole_path=cfg.whole_path)
        r = optim.solve(cfg.algorithm, k_pol, encoded_objective, local.lower, local.upper,
                        data=local, colony_size=cfg.polish_colony_size, limit=cfg.limit,
                        max_evals=cfg.polish_evals)
        better = r.best_f < f
        E = jnp.where(better, decode_theta(r.best_x, local), E)
        history = jnp.concatenate([history, jnp.minimum(r.history, f)])
        f = jnp.minimum(f, r.best_f)
        n_evals = n_evals + r.n_evals
    if cfg.whole_path:
        E = lift_path(problem, E)
    a = assess(problem, E)
    return PlanResult(E, decode(problem, E), a, a.cost, n_evals.astype(jnp.int32),
                      jnp.zeros((), jnp.int32), history)


@functools.partial(jax.jit, static_argnames=("cfg",))
def _plan_jit(key, problem, search_problem, cfg):
    return _plan_core(key, problem, search_problem, cfg)


@functools.partial(jax.jit, static_argnames=("cfg", "chunk"))
def _plan_many_jit(keys, problem, search_problem, cfg, chunk):
    vm = jax.vmap(lambda k: _plan_core(k, problem, search_problem, cfg))
    n = keys.shape[0]
    if chunk is None or n <= chunk:
        return vm(keys)
    pad = (-n) % chunk
    if pad:
        keys = jnp.concatenate([keys, jnp.broadcast_to(keys[-1:], (pad,))])
    out = jax.lax.map(vm, keys.reshape(-1, chunk))
    return jax.tree_util.tree_map(lambda a: a.reshape((-1,) + a.shape[2:])[:n], out)


def _config(options: dict[str, Any]) -> PlanConfig:
    names = {f.name for f in dataclasses.fields(PlanConfig)}
    unknown = sorted(set(options) - names)
    if unknown:
        raise TypeError(f"unknown planner option(s) {unknown}; accepted: {sorted(names)}")
    return PlanConfig(**options)


def _check_problems(problem, search_problem):
    if not isinstance(problem, Problem):
        raise TypeError(f"`problem` must be a Problem, got {type(problem).__name__}")
    if search_problem is None:
        return
    if not isinstance(search_problem, Problem):
        raise TypeError(f"`search_problem` must be a Problem, got "
                        f"{type(search_problem).__name__}")
    if search_problem.n_waypoints != problem.n_waypoints:
        raise ValueError(f"`search_problem` has n_waypoints={search_problem.n_waypoints}, "
                         f"`problem` {problem.n_waypoints}: they must match")


def plan_path(key, problem: Problem, *, search_problem: Problem | None = None,
              **options: Any) -> PlanResult:
    """Plan one path: the recommended search, the whole-path repair, then the exact
    assessment.

    Args:
        key: typed PRNG key (``jax.random.key``).
        problem: the :class:`~uah_jax.Problem` the plan is for (costs and verdicts).
        search_problem: optional cheaper problem of the same ``n_waypoints`` to search
            on (e.g. built on ``forecast.disc_field()`` when ``problem`` holds the exact
            ``forecast.field()``); the result is re-evaluated (and polished) on
            ``problem``.
        **options: fields of :class:`PlanConfig` (``algorithm``, ``encoding``,
            ``colony_size``, ``max_evals``, ``limit``, ``restarts``, ``polish_evals``,
            ``polish``, ``polish_colony_size``, ``whole_path``).

    Returns:
        :class:`PlanResult`.

    Raises:
        TypeError: unknown options or wrong argument types. ValueError: bad option values.

    Examples:
        >>> p = uah_jax.make_problem(uah_jax.scenarios.map1())
        >>> r = uah_jax.plan_path(jax.random.key(0), p)
        >>> bool(r.assessment.success), float(r.cost), int(r.n_evals)

    References:
        Eqs. 19–49; ``docs/model.md`` ("Planner extensions").
    """
    _check_problems(problem, search_problem)
    return _plan_jit(key, problem, search_problem, _config(options))


def plan_paths(keys, problem: Problem, *, search_problem: Problem | None = None,
               chunk_size: int | None = None, devices: Any = None,
               **options: Any) -> PlanResult:
    """:func:`plan_path` for a batch of keys ``[B]`` in one compiled program (``vmap``).

    Args:
        keys: ``[B]`` typed keys, e.g. ``jax.random.split(key, B)``.
        problem, search_problem, options: as in :func:`plan_path`.
        chunk_size: ``None`` vmaps all keys at once; an int runs chunks of that many
            keys in a ``lax.map`` (bounded memory; gather-bound fields such as the exact
            forecast field run faster per seed in small chunks).
        devices: ``None`` (one device), ``"all"``, an int or a sequence of devices:
            the keys are split over them (:func:`uah_jax.optim.map_seeds`; on a CPU,
            ``jax.config.update("jax_num_cpu_devices", n)`` before first use gives n
            devices, each running on its own core).

    Returns:
        :class:`PlanResult` with a leading ``[B]`` axis.
    """
    _check_problems(problem, search_problem)
    if getattr(keys, "ndim", 0) != 1:
        raise ValueError(f"`keys` must be a 1-D array of keys, got shape "
                         f"{getattr(keys, 'shape', None)}")
    chunk = check_optional_int("chunk_size", chunk_size, 1)
    return optim.map_seeds(_plan_many_jit, keys, problem, search_problem, devices=devices,
                           cfg=_config(options), chunk=chunk)
