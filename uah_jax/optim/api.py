"""Front door of the optimisers: ``solve`` and ``solve_many`` over the registry.

``solve(name, key, objective, lower, upper, data=None, **options)`` runs one registered
algorithm (:data:`~uah_jax.optim.registry.ALGORITHMS`); ``solve_many`` runs a batch of
keys in one compiled program (``vmap``), optionally split over devices. Options split
in two, as evosax does with ``Params``:

* **static** (shape-setting; a new value compiles a new program): ``colony_size``,
  ``max_iter``, ``m``, ``refine_steps``, and the functions ``objective``, ``smooth``,
  ``init`` and ``optimizer`` (hashed by identity: pass module-level functions and
  reuse optimiser objects, not fresh lambdas);
* **numeric** (traced; a new value reuses the program and ``jax.vmap`` can sweep
  them): ``limit``, ``tau1``, ``tau2``, ``rtol``, ``atol``, ``refine_lr``,
  ``temperature`` and the ``max_evals`` budget (its scan length, when it sets one, is
  static).

``key``, ``lower``, ``upper`` and ``data`` are traced too, so a new forecast or start
point of the same shapes reuses the compiled program.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec

from uah_jax.optim import registry
from uah_jax.optim._checks import (
    as_keys,
    check_box,
    check_init,
    check_int,
    check_number,
    check_objective,
)
from uah_jax.optim._refine import default_optimizer, refine_core, temperatures
from uah_jax.optim.colony import Info, n_iter_for

Array = jax.Array


class Result(NamedTuple):
    """Outcome of :func:`solve` (``solve_many`` adds a leading batch axis everywhere).

    Attributes:
        best_x: ``[D]`` best position found.
        best_f: ``[]`` its objective value.
        history: ``[T]`` best-so-far after each colony iteration (then, for ``+refine``,
            after each refinement step: ``T = n_iter + refine_steps``).
        n_evals: ``[]`` int32 objective evaluations (init, moves, fired scouts, refinement).
        n_grads: ``[]`` int32 gradient evaluations of the surrogate (0 without refine).
        converged_at: ``[]`` int32 iterations to converge: the first (1-based) ``t`` with
            ``history[t-1] <= final + rtol |final| + atol`` (paper Tables 5-6).
        info: the colony's per-iteration :class:`~uah_jax.optim.colony.Info`, ``[n_iter]``.
        colony_x: ``[D]`` the colony's best position: where a ``+refine`` entry's
            refinement started (``best_x`` is where it ended); ``best_x`` itself for
            an entry without refinement.
        colony_f: ``[]`` its objective value (``history[n_iter - 1]``).
    """

    best_x: Array
    best_f: Array
    history: Array
    n_evals: Array
    n_grads: Array
    converged_at: Array
    info: Info
    colony_x: Array
    colony_f: Array


@dataclasses.dataclass(frozen=True)
class _Static:
    """Everything that shapes the compiled program (hashable)."""

    run: Callable
    config: Any
    refine_steps: int = 0
    optimizer: Any = None
    init: Callable | None = None


class _Numbers(NamedTuple):
    """Everything numeric that reaches the program as data (traced)."""

    params: Any
    rtol: Array
    atol: Array
    refine_lr: Array
    temps: Array | None
    budget: Array


def converged_at(history: Array, rtol: float = 1e-3, atol: float = 1e-12) -> Array:
    """Iterations to converge: first 1-based ``t`` with ``history[t-1]`` within tolerance
    of the final value, ``history[t-1] <= h_T + rtol |h_T| + atol`` (last axis)."""
    final = history[..., -1:]
    tol = rtol * jnp.abs(final) + atol
    ok = history <= jnp.where(jnp.isfinite(final), final + tol, jnp.inf)
    return (jnp.argmax(ok, axis=-1) + 1).astype(jnp.int32)


# ------------------------------------------------------------------------------- config

_NO_BUDGET = 2**31 - 1


def _split_options(name: str, options: dict, lower: Array, data: Any):
    """Validates the options of entry ``name``; returns (static, numbers, smooth)."""
    algo = registry.get(name)
    unknown = sorted(set(options) - set(algo.options))
    if unknown:
        raise TypeError(f"unknown option(s) {unknown} for {name!r}; accepted: "
                        f"{list(algo.options)}")
    opts = dict(options)
    cfg_kw = {k: opts.pop(k) for k in algo.config_options if k in opts}
    prm_kw = {k: opts.pop(k) for k in algo.param_options if k in opts}
    sn = check_int("colony_size", cfg_kw.get("colony_size", 50), 2)
    refine_steps = 0
    if algo.refine:
        refine_steps = check_int("refine_steps", opts.pop("refine_steps", 100), 1)
    max_iter = cfg_kw.get("max_iter")
    if max_iter is not None:
        check_int("max_iter", max_iter, 1)
    max_evals = opts.pop("max_evals", None)
    budget = None
    if max_evals is not None:
        max_evals = check_int("max_evals", max_evals, sn + refine_steps + 1)
        # Refinement's exact evaluations come out of the same budget. The budget itself
        # is traced; only the scan length it implies (without max_iter) is static. The
        # scan length is the one of the whole budget, as for the entry without
        # refinement, so that both run the same compiled colony program: the budget
        # mask freezes the colony once it has spent its share (ceil(refine_steps /
        # (2 SN)) idle iterations at most, one at the defaults; docs/model.md §6.4).
        budget = max_evals - refine_steps
    cfg_kw["max_iter"] = n_iter_for(sn, max_iter, max_evals)
    config, params = algo.shared(algo.config(**cfg_kw, **dict(algo.fixed)),
                                 algo.params(**prm_kw))
    params = params.checked(lower.dtype)
    rtol = check_number("rtol", opts.pop("rtol", 1e-3), 0.0)
    atol = check_number("atol", opts.pop("atol", 1e-12), 0.0)
    init = opts.pop("init", None)
    check_init(init, lower, sn, data)
    smooth = opts.pop("smooth", None)
    lr = check_number("refine_lr", opts.pop("refine_lr", 1e-2), 0.0, lo_open=True)
    temperature = opts.pop("temperature", None)
    optimizer = opts.pop("optimizer", None)
    assert not opts, opts  # every accepted option was consumed above
    temps = temperatures(temperature, refine_steps, lower.dtype) if algo.refine else None
    static = _Static(algo.run, config, refine_steps, optimizer, init)
    numbers = _Numbers(
        params, jnp.asarray(rtol, lower.dtype), jnp.asarray(atol, lower.dtype),
        jnp.asarray(lr, lower.dtype), temps,
        jnp.asarray(_NO_BUDGET if budget is None else budget, jnp.int32))
    return static, numbers, smooth


# --------------------------------------------------------------------------------- core


def _colony_core(key, lower, upper, data, nums: _Numbers, *, objective, smooth,
                 static: _Static) -> Result:
    """The colony alone (``static.refine_steps`` is 0 here; see :func:`_colony_part`)."""
    del smooth  # the colony's program does not depend on it
    state, info = static.run(key, objective, lower, upper, data, static.config, nums.params,
                             nums.budget, static.init)
    history = info.best_f
    return Result(state.best_x, state.best_f, history, state.n_evals,
                  jnp.zeros((), jnp.int32), converged_at(history, nums.rtol, nums.atol), info,
                  state.best_x, state.best_f)


def _refine_numbers(nums: _Numbers) -> _Numbers:
    """The numbers the refinement reads (the colony's params dropped, so every entry's
    refinement has the same argument structure and shares one program)."""
    return nums._replace(params=None, budget=None)


def _refine_core(r: Result, lower, upper, data, nums: _Numbers, *, objective, smooth,
                 optimizer, steps: int) -> Result:
    """Gradient refinement after a colony's result ``r`` (one seed); ``nums`` from
    :func:`_refine_numbers`."""
    opt = optimizer or default_optimizer(steps, nums.refine_lr)
    f = refine_core(objective, smooth, opt, steps, r.best_x, r.best_f, lower, upper, data,
                    nums.temps)
    history = jnp.concatenate([r.history, f.history])
    return Result(f.x, f.f, history, r.n_evals + f.n_evals, f.n_grads,
                  converged_at(history, nums.rtol, nums.atol), r.info, r.colony_x,
                  r.colony_f)


def _colony_part(kw: dict, nums: _Numbers) -> tuple[dict, _Numbers, dict | None]:
    """Splits a solve in two programs: ``(colony kw, colony nums, refine kw or None)``.

    The colony runs as the entry without ``+refine`` would (the same static config,
    ``smooth`` and temperatures left out), so ``abc`` and ``abc+refine`` (and both
    CTS-ABC readings with and without refinement) share one compiled colony program;
    the refinement is a second program, shared by every ``+refine`` entry on the same
    problem."""
    static = kw["static"]
    if not static.refine_steps:
        return kw, nums, None
    colony = dict(kw, smooth=None, static=dataclasses.replace(static, refine_steps=0,
                                                               optimizer=None))
    refine = dict(objective=kw["objective"], smooth=kw["smooth"],
                  optimizer=static.optimizer, steps=static.refine_steps)
    return colony, nums._replace(temps=None), refine


_STATIC = ("objective", "smooth", "static")
_REFINE_STATIC = ("objective", "smooth", "optimizer", "steps")


@functools.partial(jax.jit, static_argnames=_REFINE_STATIC)
def _refine_jit(r, lower, upper, data, nums, **kw):
    return _refine_core(r, lower, upper, data, nums, **kw)


@functools.partial(jax.jit, static_argnames=_REFINE_STATIC)
def _refine_many_jit(r, lower, upper, data, nums, **kw):
    return jax.vmap(functools.partial(_refine_core, **kw),
                    in_axes=(0, None, None, None, None))(r, lower, upper, data, nums)


@functools.partial(jax.jit, static_argnames=(*_REFINE_STATIC, "mesh"))
def _refine_sharded_jit(r, lower, upper, data, nums, *, mesh, **kw):
    rep = PartitionSpec()
    body = jax.vmap(functools.partial(_refine_core, **kw), in_axes=(0, None, None, None, None))
    fn = jax.shard_map(body, mesh=mesh, in_specs=(PartitionSpec("seeds"), rep, rep, rep, rep),
                       out_specs=PartitionSpec("seeds"), check_vma=False)
    return fn(r, lower, upper, data, nums)


@functools.partial(jax.jit, static_argnames=_STATIC)
def _solve_jit(key, lower, upper, data, nums, **kw):
    return _colony_core(key, lower, upper, data, nums, **kw)


def _batched(kw: dict, chunk: int | None) -> Callable:
    """``f(keys [B], lower, upper, data, nums)`` -> Result ``[B]``: one ``vmap``,
    or, with ``chunk``, a ``lax.map`` over padded chunks of ``chunk`` seeds (bounded
    memory: large batches stay in cache)."""
    core = functools.partial(_colony_core, **kw)
    vm = jax.vmap(core, in_axes=(0, None, None, None, None))
    if chunk is None:
        return vm

    def run(keys, *args):
        n = keys.shape[0]
        if n <= chunk:
            return vm(keys, *args)
        pad = (-n) % chunk
        if pad:
            keys = jnp.concatenate([keys, jnp.broadcast_to(keys[-1:], (pad,))])
        out = jax.lax.map(lambda k: vm(k, *args), keys.reshape(-1, chunk))
        return jax.tree_util.tree_map(lambda a: a.reshape((-1,) + a.shape[2:])[:n], out)

    return run


@functools.partial(jax.jit, static_argnames=(*_STATIC, "chunk"))
def _solve_many_jit(keys, lower, upper, data, nums, *, chunk, **kw):
    return _batched(kw, chunk)(keys, lower, upper, data, nums)


@functools.partial(jax.jit, static_argnames=(*_STATIC, "mesh", "chunk"))
def _solve_sharded_jit(keys, lower, upper, data, nums, *, mesh, chunk, **kw):
    rep = PartitionSpec()
    fn = jax.shard_map(
        _batched(kw, chunk),
        mesh=mesh,
        in_specs=(PartitionSpec("seeds"), rep, rep, rep, rep),
        out_specs=PartitionSpec("seeds"),
        check_vma=False,
    )
    return fn(keys, lower, upper, data, nums)


# ------------------------------------------------------------------------------ helpers


def _prepare(name, objective, lower, upper, data, options):
    lower, upper = check_box(lower, upper)
    check_objective(objective, lower, data)
    static, nums, smooth = _split_options(name, options, lower, data)
    return lower, upper, nums, dict(objective=objective, smooth=smooth, static=static)


# ----------------------------------------------------------------------------- public


def solve(
    name: str, key: Array, objective: Callable, lower: Any, upper: Any, *, data: Any = None,
    **options: Any,
) -> Result:
    """Minimise ``objective`` over the box with a registered algorithm.

    Args:
        name: a key of :data:`ALGORITHMS` (``"abc"``, ``"cts-abc"``, ``"cts-abc-anchored"``,
            and each with ``"+refine"``).
        key: typed PRNG key (``jax.random.key``).
        objective: ``[D] -> []``, or ``([D], data) -> []`` when ``data`` is given. Use a
            module-level function (it is a static jit argument, hashed by identity).
        lower, upper: ``[D]`` finite bounds, ``lower < upper``.
        data: optional pytree passed to the objective as a traced argument: new data of
            the same shapes reuses the compiled program.
        **options: the entry's accepted options (``ALGORITHMS[name].options``).
            Static: ``colony_size`` (50), ``max_iter`` (200, or derived from
            ``max_evals``), CTS-ABC ``m`` (5), ``init`` (None: eq. 38's uniform colony;
            else ``init(key, lower, upper, colony_size, data) -> [SN, D]``, clipped to
            the box; ``data`` is None without data), ``+refine``: ``refine_steps``
            (100), ``smooth`` (the objective), ``optimizer`` (Adam with cosine decay).
            Numeric (traced: may be a tracer, e.g. under ``jax.vmap``): ``limit`` (5),
            CTS-ABC ``tau1`` (0.7) and ``tau2`` (0.4), ``max_evals`` (None; the
            refinement's exact evaluations come out of it), ``rtol`` (1e-3) / ``atol``
            (1e-12) of ``converged_at``, ``+refine``: ``refine_lr`` (1e-2),
            ``temperature`` (None, scalar or ``(start, end)``).

    Returns:
        :class:`Result`.

    Raises:
        ValueError: a bad name, bounds or option value (the message names the argument
            and the accepted values). TypeError: an unknown option, or an objective or
            ``init`` with the wrong signature.

    Examples:
        >>> from uah_jax import optim, testfns
        >>> r = optim.solve("abc", jax.random.key(0), testfns.sphere, -5 * jnp.ones(10),
        ...                 5 * jnp.ones(10), max_iter=100)
        >>> sweep = jax.vmap(lambda t: optim.solve(
        ...     "cts-abc-anchored", key, testfns.sphere, lo, hi, tau1=t).best_f)
        >>> sweep(jnp.array([0.3, 0.5, 0.7]))      # one compiled program
    """
    key = as_keys(key, batched=False)
    lower, upper, nums, kw = _prepare(name, objective, lower, upper, data, options)
    ckw, cnums, rkw = _colony_part(kw, nums)
    r = _solve_jit(key, lower, upper, data, cnums, **ckw)
    return r if rkw is None else _refine_jit(r, lower, upper, data, _refine_numbers(nums),
                                             **rkw)


def solve_many(
    name: str, keys: Array, objective: Callable, lower: Any, upper: Any, *, data: Any = None,
    devices: int | str | Sequence[Any] | None = None, chunk_size: int | None = None,
    **options: Any,
) -> Result:
    """:func:`solve` for a batch of keys ``[B]`` in one compiled program (``vmap``).

    Args:
        name, objective, lower, upper, data, options: as in :func:`solve` (shared by
            all).
        keys: ``[B]`` typed keys, e.g. ``jax.random.split(key, B)``.
        devices: ``None`` (one device, plain ``vmap``), ``"all"`` (every local device),
            an int (the first n devices) or a sequence of devices: the batch is padded to
            a multiple of the device count, split with ``jax.shard_map`` and the padding
            dropped, so any B works on any number of devices.
        chunk_size: ``None`` vmaps the whole batch (per device) at once; an int runs it
            as a ``lax.map`` over chunks of that many seeds (memory stays bounded and
            large batches stay in cache; see the README for measured figures).

    Returns:
        :class:`Result` with a leading ``[B]`` axis on every field.
    """
    keys = as_keys(keys, batched=True)
    lower, upper, nums, kw = _prepare(name, objective, lower, upper, data, options)
    if chunk_size is not None and int(chunk_size) < 1:
        raise ValueError(f"`chunk_size` (={chunk_size}) must be >= 1")
    chunk = None if chunk_size is None else int(chunk_size)
    ckw, cnums, rkw = _colony_part(kw, nums)
    if devices is None:
        r = _solve_many_jit(keys, lower, upper, data, cnums, chunk=chunk, **ckw)
        return r if rkw is None else _refine_many_jit(r, lower, upper, data,
                                                      _refine_numbers(nums), **rkw)
    n = keys.shape[0]
    keys, mesh = _seed_mesh(keys, devices)
    r = _solve_sharded_jit(keys, lower, upper, data, cnums, mesh=mesh, chunk=chunk, **ckw)
    if rkw is not None:
        r = _refine_sharded_jit(r, lower, upper, data, _refine_numbers(nums), mesh=mesh,
                                **rkw)
    return jax.tree_util.tree_map(lambda a: a[:n], r)


def _seed_mesh(keys, devices):
    """``keys`` padded with copies of the last to a multiple of the device count, and
    the one-axis ``("seeds",)`` mesh over the devices."""
    devs = _resolve_devices(devices)
    pad = (-keys.shape[0]) % len(devs)
    if pad:
        keys = jnp.concatenate([keys, jnp.broadcast_to(keys[-1:], (pad,))])
    return keys, Mesh(np.asarray(devs), ("seeds",))


@functools.partial(jax.jit, static_argnames=("fn", "static", "mesh"))
def _map_seeds_jit(keys, args, *, fn, static, mesh):
    kw = dict(static)
    body = jax.shard_map(lambda k, a: fn(k, *a, **kw), mesh=mesh,
                         in_specs=(PartitionSpec("seeds"), PartitionSpec()),
                         out_specs=PartitionSpec("seeds"), check_vma=False)
    return body(keys, args)


def map_seeds(fn: Callable, keys: Array, *args: Any, devices: Any = None, **static: Any):
    """``fn(keys, *args, **static)`` with the batch of ``keys [B]`` split over devices.

    For any batched-over-seeds computation that is not a registry solve (the planner's
    :func:`~uah_jax.plan_paths`, a peer optimiser): ``fn`` maps ``[b]`` keys to outputs
    whose every leaf has a leading ``[b]`` axis; ``args`` (pytrees of arrays) are
    replicated on every device, ``static`` are hashable keyword arguments (static under
    ``jit``). As in :func:`solve_many`, the batch is padded to a multiple of the device
    count with copies of the last key, each device runs its slice (``jax.shard_map``),
    and the padding is dropped, so any ``B`` works on any number of devices; per-seed
    results equal the unsharded ones up to float32 rounding. (On forced CPU devices, a
    program with a linear-algebra call that uses the host thread pool, such as a batched
    ``eigh``, can hang: the study does not split evosax's CMA-ES for that reason.)

    Args:
        fn: a module-level function (hashed by identity, like a jit's static argument).
        keys: ``[B]`` typed keys.
        *args: replicated arguments.
        devices: ``None`` (no sharding: ``fn`` is called directly), ``"all"``, an int or
            a sequence of devices.
        **static: static keyword arguments of ``fn``.
    """
    if devices is None:
        return fn(keys, *args, **static)
    n = keys.shape[0]
    keys, mesh = _seed_mesh(keys, devices)
    out = _map_seeds_jit(keys, args, fn=fn, static=tuple(sorted(static.items())), mesh=mesh)
    return jax.tree_util.tree_map(lambda a: a[:n], out)


def _resolve_devices(devices: Any) -> list:
    avail = jax.devices()
    if isinstance(devices, str):
        if devices != "all":
            raise ValueError(f"`devices` (={devices!r}) must be 'all', an int or devices")
        return list(avail)
    if isinstance(devices, int):
        if not 1 <= devices <= len(avail):
            raise ValueError(f"`devices` (={devices}) must be in [1, {len(avail)}]")
        return list(avail[:devices])
    devs = list(devices)
    if not devs:
        raise ValueError("`devices` must not be empty")
    return devs
