"""Registry and front door of the optimisers: ``solve``, ``solve_many``, ``ALGORITHMS``.

``solve(name, key, objective, lower, upper, data=None, **config)`` runs one registered
algorithm; ``solve_many`` runs a batch of keys in one compiled program (``vmap``),
optionally split over devices. Both jit one pure function with the objective, the
surrogate and the config as static arguments (functions hash by identity: pass
module-level functions, not fresh lambdas) and ``key``, ``lower``, ``upper``, ``data`` as
traced arguments, so new data of the same shapes reuses the compiled program.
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

from uah_jax.optim import abc, cts_abc
from uah_jax.optim.colony import Info
from uah_jax.optim.refine import _check_box, default_optimizer, refine_core, temperatures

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
    """

    best_x: Array
    best_f: Array
    history: Array
    n_evals: Array
    n_grads: Array
    converged_at: Array
    info: Info


@dataclasses.dataclass(frozen=True)
class Algorithm:
    """A registry entry: colony family, variant, and whether refinement follows."""

    name: str
    family: str  # "abc" | "cts"
    variant: str | None = None
    refine: bool = False


ALGORITHMS: dict[str, Algorithm] = {
    a.name: a
    for a in (
        Algorithm("abc", "abc"),
        Algorithm("cts-abc", "cts", "paper"),
        Algorithm("cts-abc-anchored", "cts", "anchored"),
        Algorithm("abc+refine", "abc", None, True),
        Algorithm("cts-abc+refine", "cts", "paper", True),
        Algorithm("cts-abc-anchored+refine", "cts", "anchored", True),
    )
}

_COMMON = ("colony_size", "max_iter", "limit", "max_evals", "rtol", "atol")
_CTS = ("tau1", "tau2", "m")
_REFINE = ("smooth", "refine_steps", "refine_lr", "temperature", "optimizer")


@dataclasses.dataclass(frozen=True)
class _Static:
    """Everything that shapes the compiled program (hashable)."""

    colony: abc.ABCConfig | cts_abc.CTSConfig
    refine_steps: int = 0
    refine_lr: float = 1e-2
    optimizer: Any = None
    rtol: float = 1e-3
    atol: float = 1e-12


def converged_at(history: Array, rtol: float = 1e-3, atol: float = 1e-12) -> Array:
    """Iterations to converge: first 1-based ``t`` with ``history[t-1]`` within tolerance
    of the final value, ``history[t-1] <= h_T + rtol |h_T| + atol`` (last axis)."""
    final = history[..., -1:]
    tol = rtol * jnp.abs(final) + atol
    ok = history <= jnp.where(jnp.isfinite(final), final + tol, jnp.inf)
    return (jnp.argmax(ok, axis=-1) + 1).astype(jnp.int32)


# ------------------------------------------------------------------------------- config


def _make_static(name: str, config: dict) -> tuple[Algorithm, _Static, Callable | None, Any, Any]:
    if name not in ALGORITHMS:
        raise ValueError(f"`name` (={name!r}) must be one of {sorted(ALGORITHMS)}")
    algo = ALGORITHMS[name]
    allowed = _COMMON + (_CTS if algo.family == "cts" else ()) + (_REFINE if algo.refine else ())
    unknown = sorted(set(config) - set(allowed))
    if unknown:
        raise TypeError(f"unknown config for {name!r}: {unknown}; accepted: {list(allowed)}")
    cfg = dict(config)
    rtol = float(cfg.pop("rtol", 1e-3))
    atol = float(cfg.pop("atol", 1e-12))
    smooth = cfg.pop("smooth", None)
    refine_steps = int(cfg.pop("refine_steps", 100)) if algo.refine else 0
    refine_lr = float(cfg.pop("refine_lr", 1e-2))
    temperature = cfg.pop("temperature", None)
    optimizer = cfg.pop("optimizer", None)

    sn = int(cfg.get("colony_size", 50))
    max_iter = cfg.get("max_iter")
    max_evals = cfg.get("max_evals")
    limit = cfg.get("limit", 5)
    if sn < (3 if algo.family == "cts" else 2):
        raise ValueError(f"`colony_size` (={sn}) must be >= {3 if algo.family == 'cts' else 2}")
    if max_iter is not None and int(max_iter) < 1:
        raise ValueError(f"`max_iter` (={max_iter}) must be >= 1")
    if int(limit) < 0:
        raise ValueError(f"`limit` (={limit}) must be >= 0")
    if algo.refine and refine_steps < 1:
        raise ValueError(f"`refine_steps` (={refine_steps}) must be >= 1")
    if max_evals is not None:
        max_evals = int(max_evals)
        need = sn + refine_steps + 1
        if max_evals < need:
            raise ValueError(
                f"`max_evals` (={max_evals}) must be >= colony_size + refine_steps + 1 "
                f"(={need})"
            )
    # Refinement's exact evaluations come out of the same budget. The budget itself is
    # a traced argument; only the scan length it implies is static.
    budget = None if max_evals is None else max_evals - refine_steps
    cfg["max_iter"] = abc.n_iter_for(sn, None if max_iter is None else int(max_iter), budget)
    cfg["max_evals"] = None
    cfg["colony_size"] = sn
    if algo.family == "abc":
        colony_cfg = abc.ABCConfig(**cfg)
    else:
        m = int(cfg.get("m", 5))
        if not 1 <= m <= sn - 1:
            raise ValueError(f"`m` (={m}) must be in [1, colony_size - 1] (= [1, {sn - 1}])")
        colony_cfg = cts_abc.CTSConfig(**cfg, variant=algo.variant)
    static = _Static(colony_cfg, refine_steps, refine_lr, optimizer, rtol, atol)
    return algo, static, smooth, temperature, budget


# --------------------------------------------------------------------------------- core


def _solve_core(key, lower, upper, data, temps, budget, *, algo, objective, smooth,
                static) -> Result:
    module = abc if algo.family == "abc" else cts_abc
    state, info = module.run(key, objective, lower, upper, data, static.colony, budget)
    best_x, best_f, history = state.best_x, state.best_f, info.best_f
    n_evals, n_grads = state.n_evals, jnp.zeros((), jnp.int32)
    if algo.refine:
        opt = static.optimizer or default_optimizer(static.refine_steps, static.refine_lr)
        r = refine_core(objective, smooth, opt, static.refine_steps, best_x, best_f,
                        lower, upper, data, temps)
        best_x, best_f = r.x, r.f
        history = jnp.concatenate([history, r.history])
        n_evals, n_grads = n_evals + r.n_evals, r.n_grads
    return Result(best_x, best_f, history, n_evals, n_grads,
                  converged_at(history, static.rtol, static.atol), info)


_STATIC = ("algo", "objective", "smooth", "static")


@functools.partial(jax.jit, static_argnames=_STATIC)
def _solve_jit(key, lower, upper, data, temps, budget, **kw):
    return _solve_core(key, lower, upper, data, temps, budget, **kw)


def _batched(kw: dict, chunk: int | None) -> Callable:
    """``f(keys [B], lower, upper, data, temps, budget)`` -> Result ``[B]``: one ``vmap``,
    or, with ``chunk``, a ``lax.map`` over padded chunks of ``chunk`` seeds (bounded
    memory: large batches stay in cache)."""
    core = functools.partial(_solve_core, **kw)
    vm = jax.vmap(core, in_axes=(0, None, None, None, None, None))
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
def _solve_many_jit(keys, lower, upper, data, temps, budget, *, chunk, **kw):
    return _batched(kw, chunk)(keys, lower, upper, data, temps, budget)


@functools.partial(jax.jit, static_argnames=(*_STATIC, "mesh", "chunk"))
def _solve_sharded_jit(keys, lower, upper, data, temps, budget, *, mesh, chunk, **kw):
    rep = PartitionSpec()
    fn = jax.shard_map(
        _batched(kw, chunk),
        mesh=mesh,
        in_specs=(PartitionSpec("seeds"), rep, rep, rep, rep, rep),
        out_specs=PartitionSpec("seeds"),
        check_vma=False,
    )
    return fn(keys, lower, upper, data, temps, budget)


# ------------------------------------------------------------------------------ helpers


def _as_keys(key: Any, batched: bool) -> Array:
    key = jnp.asarray(key) if not isinstance(key, jax.Array) else key
    if not jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        if key.dtype == jnp.uint32 and key.shape[-1:] == (2,):
            key = jax.random.wrap_key_data(key)
        else:
            raise TypeError(
                f"`key` must be a typed key (jax.random.key) or raw uint32 [..., 2], got "
                f"dtype {key.dtype} shape {key.shape}"
            )
    want = 1 if batched else 0
    if key.ndim != want:
        arg = "keys" if batched else "key"
        raise ValueError(f"`{arg}` must have {want} key dimension(s), got shape {key.shape}")
    return key


def _check_bounds(lower: Array, upper: Array) -> None:
    if isinstance(lower, jax.core.Tracer) or isinstance(upper, jax.core.Tracer):
        return
    lo, hi = np.asarray(lower), np.asarray(upper)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError(f"`lower`/`upper` must be finite, got {lo} / {hi}")
    if not np.all(lo < hi):
        bad = np.flatnonzero(~(lo < hi))
        raise ValueError(f"`lower` must be < `upper` in every dimension; fails at {bad}")


def _check_objective(objective: Callable, lower: Array, data: Any) -> None:
    probe = jax.ShapeDtypeStruct(lower.shape, lower.dtype)
    try:
        out = jax.eval_shape(objective, probe) if data is None else jax.eval_shape(
            objective, probe, data)
    except TypeError as e:
        raise TypeError(
            f"`objective` must accept ({'x' if data is None else 'x, data'}); calling it "
            f"failed with: {e}"
        ) from e
    if getattr(out, "shape", None) != ():
        raise ValueError(f"`objective` must return a scalar, got shape {out.shape}")


_NO_BUDGET = 2**31 - 1


def _prepare(name, objective, lower, upper, data, config):
    algo, static, smooth, temperature, budget = _make_static(name, config)
    lower, upper = _check_box(lower, upper)
    _check_bounds(lower, upper)
    _check_objective(objective, lower, data)
    temps = temperatures(temperature, static.refine_steps, lower.dtype) if algo.refine else None
    kw = dict(algo=algo, objective=objective, smooth=smooth, static=static)
    budget = jnp.asarray(_NO_BUDGET if budget is None else budget, jnp.int32)
    return lower, upper, temps, budget, kw


# ----------------------------------------------------------------------------- public


def solve(
    name: str, key: Array, objective: Callable, lower: Any, upper: Any, *, data: Any = None,
    **config: Any,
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
        **config: ``colony_size`` (50), ``max_iter`` (200, or derived from ``max_evals``),
            ``limit`` (5), ``max_evals`` (None), ``rtol`` (1e-3) / ``atol`` (1e-12) of
            ``converged_at``; CTS-ABC: ``tau1`` (0.7), ``tau2`` (0.4), ``m`` (5);
            ``+refine``: ``smooth`` (the objective), ``refine_steps`` (100), ``refine_lr``
            (1e-2), ``temperature`` (None, scalar or ``(start, end)``), ``optimizer``.
            With ``max_evals`` the refinement's exact evaluations come out of the budget.

    Returns:
        :class:`Result`.

    Raises:
        ValueError: bad name, bounds or config values. TypeError: unknown config keys.

    Examples:
        >>> from uah_jax.optim import solve, testfns
        >>> r = solve("abc", jax.random.key(0), testfns.sphere, -5 * jnp.ones(10),
        ...           5 * jnp.ones(10), max_iter=100)
    """
    key = _as_keys(key, batched=False)
    lower, upper, temps, budget, kw = _prepare(name, objective, lower, upper, data, config)
    return _solve_jit(key, lower, upper, data, temps, budget, **kw)


def solve_many(
    name: str, keys: Array, objective: Callable, lower: Any, upper: Any, *, data: Any = None,
    devices: int | str | Sequence[Any] | None = None, chunk_size: int | None = None,
    **config: Any,
) -> Result:
    """:func:`solve` for a batch of keys ``[B]`` in one compiled program (``vmap``).

    Args:
        name, objective, lower, upper, data, config: as in :func:`solve` (shared by all).
        keys: ``[B]`` typed keys, e.g. ``jax.random.split(key, B)``.
        devices: ``None`` (one device, plain ``vmap``), ``"all"`` (every local device),
            an int (the first n devices) or a sequence of devices: the batch is padded to
            a multiple of the device count, split with ``jax.shard_map`` and the padding
            dropped, so any B works on any number of devices.
        chunk_size: ``None`` vmaps the whole batch (per device) at once; an int runs it
            as a ``lax.map`` over chunks of that many seeds (memory stays bounded; on the
            2-core CPU, Map 1 at 1000 seeds runs ~2x faster per seed with chunks of 100).

    Returns:
        :class:`Result` with a leading ``[B]`` axis on every field.
    """
    keys = _as_keys(keys, batched=True)
    lower, upper, temps, budget, kw = _prepare(name, objective, lower, upper, data, config)
    if chunk_size is not None and int(chunk_size) < 1:
        raise ValueError(f"`chunk_size` (={chunk_size}) must be >= 1")
    chunk = None if chunk_size is None else int(chunk_size)
    if devices is None:
        return _solve_many_jit(keys, lower, upper, data, temps, budget, chunk=chunk, **kw)
    devs = _resolve_devices(devices)
    n = keys.shape[0]
    pad = (-n) % len(devs)
    if pad:
        keys = jnp.concatenate([keys, jnp.broadcast_to(keys[-1:], (pad,))])
    mesh = Mesh(np.asarray(devs), ("seeds",))
    out = _solve_sharded_jit(keys, lower, upper, data, temps, budget, mesh=mesh,
                             chunk=chunk, **kw)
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
