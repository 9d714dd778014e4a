"""The shared colony core of the bee-colony optimisers (paper sec. 4.1, 4.3).

A colony of ``SN`` food sources lives in one :class:`ColonyState` of arrays. Everything
here is a pure function of arrays, shared by :mod:`uah_jax.optim.abc` and
:mod:`uah_jax.optim.cts_abc`: initialisation (eq. 38), fitness (eq. 39), greedy selection
with trial counters, roulette (eq. 44), clipping to the box, best-so-far, evaluation
counting with an optional evaluation budget, the scan length a budget implies, and the
``lax.scan`` driver (with an optional ``init`` hook for the initial colony).

Conventions (documented in ``docs/model.md``):

* Greedy selection compares **objective values** (``f_new < f_old``), not eq. 39's
  fitness. Both orders agree in exact arithmetic (eq. 39 is strictly decreasing in the
  objective), but ``1 / (1 + f)`` rounds to 1 for ``f`` below float epsilon, which would
  freeze the search near a zero optimum. Eq. 39 is used where the paper uses it as a
  number: roulette (eq. 44) and the scout's learning weights (eq. 47).
* A NaN or infinite objective value becomes ``+inf`` (fitness 0): it is never selected.
* Phases are synchronous: every bee of a phase proposes a move from the colony as it
  stood at the start of the phase. When several onlookers pick one source, the best of
  their candidates competes with the source; the source's trial counter is reset if it
  improved and otherwise grows by the number of onlookers that tried it.
* Budget: with ``max_evals`` the candidates of a phase are numbered in bee order; those
  whose number would exceed the budget are neither counted nor accepted, so ``n_evals``
  never exceeds ``max_evals`` and the colony freezes once it is spent.

References:
    Karaboga, D. (2005), "An idea based on honey bee swarm for numerical optimization".
    Paper (this library): eqs. 38, 39, 44.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

Array = jax.Array


class ColonyState(NamedTuple):
    """State of one colony.

    Attributes:
        x: ``[SN, D]`` food source positions.
        f: ``[SN]`` objective values (``+inf`` for NaN/inf).
        trials: ``[SN]`` int32 failed-improvement counters (eq. 45's Num).
        best_x: ``[D]`` best position evaluated so far.
        best_f: ``[]`` its objective value.
        n_evals: ``[]`` int32 objective evaluations spent so far.
    """

    x: Array
    f: Array
    trials: Array
    best_x: Array
    best_f: Array
    n_evals: Array


class Info(NamedTuple):
    """Per-iteration diagnostics, stacked by ``lax.scan`` (leading axis = iteration).

    Attributes:
        best_f: best-so-far objective value at the end of the iteration.
        n_evals: cumulative evaluations at the end of the iteration (init included).
        n_scouts: scouts fired (and evaluated) in the iteration.
    """

    best_f: Array
    n_evals: Array
    n_scouts: Array


# ---------------------------------------------------------------------------- numerics


def sanitize(f: Array) -> Array:
    """Map NaN and +-inf objective values to ``+inf`` (never selected)."""
    return jnp.where(jnp.isfinite(f), f, jnp.inf)


def evaluate(objective: Callable, x: Array, data: Any) -> Array:
    """Objective over a batch of positions ``x`` ``[N, D]`` → ``[N]`` (sanitised).

    ``objective(x)`` when ``data`` is None, else ``objective(x, data)``.
    """
    if data is None:
        f = jax.vmap(objective)(x)
    else:
        f = jax.vmap(objective, in_axes=(0, None))(x, data)
    return sanitize(jnp.asarray(f, x.dtype))


def fitness(f: Array) -> Array:
    """Eq. 39: ``1 / (1 + f)`` for ``f >= 0`` else ``1 + |f|``; ``+inf`` → 0."""
    pos = 1.0 / (1.0 + jnp.where(f >= 0, f, 0.0))
    return jnp.where(f >= 0, pos, 1.0 + jnp.abs(f))


def clip(x: Array, lower: Array, upper: Array) -> Array:
    """Clip positions ``[..., D]`` into the box ``[D]`` (after every move; eq. 20)."""
    lead = (1,) * (x.ndim - 1)
    return jnp.clip(x, lower.reshape(lead + lower.shape), upper.reshape(lead + upper.shape))


def uniform_in_box(key: Array, shape: tuple[int, ...], lower: Array, upper: Array) -> Array:
    """Eq. 38: ``lower + rand(0, 1) * (upper - lower)``; ``shape`` ends with ``D``."""
    u = jax.random.uniform(key, shape, dtype=lower.dtype)
    lead = (1,) * (len(shape) - 1)
    lo, hi = lower.reshape(lead + lower.shape), upper.reshape(lead + upper.shape)
    return lo + u * (hi - lo)


def roulette(u: Array, fit: Array) -> Array:
    """Eq. 44 roulette: indices drawn with probability ``fit / sum(fit)``.

    Args:
        u: ``[N]`` uniform draws in ``[0, 1)`` (one per onlooker).
        fit: ``[SN]`` non-negative fitness values (eq. 39).

    Returns:
        ``[N]`` int32 source indices. If every fitness is 0 the choice is uniform.
    """
    sn = fit.shape[0]
    total = jnp.sum(fit)
    p = jnp.where(total > 0, fit / jnp.where(total > 0, total, 1.0), 1.0 / sn)
    cdf = jnp.cumsum(p)
    # first index with cdf > r; "compare_all" (a count of cdf <= r, the same index for a
    # sorted cdf) compiles to one fused kernel where the default binary search is a loop
    idx = jnp.searchsorted(cdf, u * cdf[-1], side="right", method="compare_all")
    return jnp.minimum(idx, sn - 1).astype(jnp.int32)


def skip(k: Array, exclude: Array) -> Array:
    """Map ``k`` in ``0..n-2`` to ``0..n-1`` without ``exclude`` (uniform stays uniform)."""
    return k + (k >= exclude).astype(jnp.int32)


def _fmix32(h: Array) -> Array:
    """MurmurHash3's 32-bit finaliser (a bijection with full avalanche)."""
    h = h ^ (h >> 16)
    h = h * jnp.uint32(0x85EBCA6B)
    h = h ^ (h >> 13)
    h = h * jnp.uint32(0xC2B2AE35)
    return h ^ (h >> 16)


class Bits:
    """All random numbers of one iteration from ONE key, sliced at trace time.

    The key yields two threefry words (one ``jax.random.bits`` call); a counter-based
    hash expands them into ``n`` words: ``fmix32(fmix32(i * 0x9E3779B9 + s0) ^ s1)``.
    On CPU every ``jax.random`` call lowers to a rolled threefry loop, which made
    CTS-ABC's ~10k draws per iteration (SN = 50, D = 40) its bottleneck; the hash is an
    order of magnitude cheaper per word, and the draws stay a deterministic function of
    the explicit key. Uniforms take the top 24 bits (float32)
    or all 32 (float64); integers in ``[0, n)`` use ``bits % n`` (bias < ``n / 2**32``).

    Args:
        key: typed PRNG key (used once).
        n: number of 32-bit words the iteration consumes (checked by :meth:`done`).
    """

    def __init__(self, key: Array, n: int):
        seed = jax.random.bits(key, (2,), jnp.uint32)
        count = jnp.arange(n, dtype=jnp.uint32)
        self._bits = _fmix32(_fmix32(count * jnp.uint32(0x9E3779B9) + seed[0]) ^ seed[1])
        self._n = n
        self._pos = 0

    @classmethod
    def _of(cls, words: Array) -> Bits:
        out = cls.__new__(cls)
        out._bits, out._n, out._pos = words, words.shape[0], 0
        return out

    def window(self, start: Any, size: int) -> Bits:
        """Words ``start .. start + size - 1`` as a :class:`Bits` of their own, drawn
        from in order like this one. ``start`` may be traced (a phase index in a
        ``lax.scan``); ``size`` is static. The caller lays the iteration's words out;
        a window does not count as drawn from this one."""
        if isinstance(start, int) and not 0 <= start <= self._n - size:
            raise RuntimeError(f"Bits: window [{start}, {start + size}) outside {self._n} words")
        return Bits._of(lax.dynamic_slice_in_dim(self._bits, start, size))

    def _take(self, shape: tuple[int, ...]) -> Array:
        size = 1
        for s in shape:
            size *= s
        if self._pos + size > self._n:
            raise RuntimeError(f"Bits: asked for {self._pos + size} words, drew {self._n}")
        out = self._bits[self._pos : self._pos + size].reshape(shape)
        self._pos += size
        return out

    def uniform(self, shape: tuple[int, ...], dtype: Any, minval: float = 0.0,
                maxval: float = 1.0) -> Array:
        b = self._take(shape)
        if jnp.dtype(dtype) == jnp.float64:
            u = b.astype(dtype) * (2.0**-32)
        else:
            u = (b >> 8).astype(dtype) * (2.0**-24)
        return minval + u * (maxval - minval)

    def randint(self, shape: tuple[int, ...], n: int) -> Array:
        return (self._take(shape) % jnp.uint32(n)).astype(jnp.int32)

    def other(self, exclude: Array, n: int) -> Array:
        """Uniform index in ``0..n-1`` different from ``exclude`` (its shape)."""
        return skip(self.randint(exclude.shape, n - 1), exclude)

    def done(self) -> None:
        if self._pos != self._n:
            raise RuntimeError(f"Bits: drew {self._n} words but used {self._pos}")


# ------------------------------------------------------------------------------- budget


def budget_mask(n_evals: Array, order: Array, budget: Any) -> Array:
    """True where candidate number ``order`` (0-based within the phase) is affordable.

    ``budget`` is None (no budget) or an int / int32 scalar (possibly traced).
    """
    if budget is None:
        return jnp.ones(order.shape, dtype=bool)
    return n_evals + order < budget


# ------------------------------------------------------------------------------ phases


def greedy_many(
    state: ColonyState, src: Array, v: Array, fv: Array, allowed: Array
) -> ColonyState:
    """Greedy selection of candidates for the sources ``src`` (``src = 0 .. SN-1``: the
    employed bees, one candidate per source; roulette picks: the onlookers).

    Args:
        state: colony.
        src: ``[N]`` int source index of each candidate.
        v: ``[N, D]`` candidates.
        fv: ``[N]`` their objective values.
        allowed: ``[N]`` bool, False for candidates beyond the budget (ignored).

    For each source, its best candidate (the first on ties) replaces it if strictly
    better (trials → 0); otherwise the trials grow by the number of candidates that
    tried it. Segment reductions, not an ``[N, SN]`` one-hot (cheaper batched).
    """
    sn = state.f.shape[0]
    n = src.shape[0]
    fv = jnp.where(allowed, fv, jnp.inf)
    f_win = jax.ops.segment_min(fv, src, num_segments=sn)  # +inf where nobody tried
    first = jnp.where(fv == f_win[src], jnp.arange(n, dtype=jnp.int32), n)
    win = jnp.minimum(jax.ops.segment_min(first, src, num_segments=sn), n - 1)
    tries = jax.ops.segment_sum(allowed.astype(jnp.int32), src, num_segments=sn)
    better = f_win < state.f
    return state._replace(
        x=jnp.where(better[:, None], v[win], state.x),
        f=jnp.where(better, f_win, state.f),
        trials=jnp.where(better, 0, state.trials + tries),
        n_evals=state.n_evals + jnp.sum(allowed, dtype=jnp.int32),
    )


def replace(state: ColonyState, new: Array, f_new: Array, fire: Array) -> ColonyState:
    """Scouts: unconditional replacement of the sources where ``fire`` (trials → 0)."""
    return state._replace(
        x=jnp.where(fire[:, None], new, state.x),
        f=jnp.where(fire, f_new, state.f),
        trials=jnp.where(fire, 0, state.trials),
        n_evals=state.n_evals + jnp.sum(fire, dtype=jnp.int32),
    )


def update_best(state: ColonyState) -> ColonyState:
    """Fold the colony's best source into the best-so-far."""
    i = jnp.argmin(state.f)
    better = state.f[i] < state.best_f
    return state._replace(
        best_x=jnp.where(better, state.x[i], state.best_x),
        best_f=jnp.where(better, state.f[i], state.best_f),
    )


# ------------------------------------------------------------------------------ driver


def n_iter_for(colony_size: int, max_iter: int | None, max_evals: int | None) -> int:
    """Scan length: ``max_iter``, else 200, else enough to spend ``max_evals``.

    Every iteration of either algorithm costs at least ``2 SN`` evaluations (employed
    and onlooker phases), so ``ceil((max_evals - SN) / (2 SN))`` iterations always
    exhaust the budget.
    """
    if max_iter is not None:
        return max_iter
    if max_evals is None:
        return 200
    return max(1, -(-(max_evals - colony_size) // (2 * colony_size)))


def uniform_init(key: Array, lower: Array, upper: Array, colony_size: int,
                 data: Any = None) -> Array:
    """Eq. 38: ``colony_size`` positions uniform in the box, ``[SN, D]`` (the default
    ``init`` of :func:`run_colony`; ``data`` is unused)."""
    del data
    return uniform_in_box(key, (colony_size, lower.shape[0]), lower, upper)


def init_state(
    key: Array, objective: Callable, lower: Array, upper: Array, data: Any, colony_size: int,
    init: Callable | None = None,
) -> ColonyState:
    """The initial colony, evaluated (``colony_size`` evaluations).

    Args:
        init: ``init(key, lower, upper, colony_size, data) -> [SN, D]``; ``None`` is
            eq. 38 (:func:`uniform_init`). Its positions are clipped into the box.
    """
    if init is None:
        x = uniform_init(key, lower, upper, colony_size)
    else:
        x = clip(jnp.asarray(init(key, lower, upper, colony_size, data), lower.dtype),
                 lower, upper)
    f = evaluate(objective, x, data)
    i = jnp.argmin(f)
    return ColonyState(
        x=x,
        f=f,
        trials=jnp.zeros((colony_size,), jnp.int32),
        best_x=x[i],
        best_f=f[i],
        n_evals=jnp.asarray(colony_size, jnp.int32),
    )


def run_colony(
    step: Callable[[ColonyState, Array, Array], tuple[ColonyState, Array]],
    key: Array,
    objective: Callable,
    lower: Array,
    upper: Array,
    data: Any,
    colony_size: int,
    n_iter: int,
    init: Callable | None = None,
) -> tuple[ColonyState, Info]:
    """Initialise a colony and run ``step`` ``n_iter`` times in one ``lax.scan``.

    Args:
        step: ``step(state, key, t) -> (state, n_scouts)`` for iteration ``t``
            (0-based int32); it must fold new sources into the best-so-far itself.
        key: typed PRNG key.
        objective, lower, upper, data: the problem (see :func:`evaluate`).
        colony_size: SN.
        n_iter: scan length (static).
        init: initial-colony hook (see :func:`init_state`); ``None`` is eq. 38.

    Returns:
        Final state and the stacked :class:`Info` ``[n_iter]``.
    """
    k_init, k_loop = jax.random.split(key)
    state = init_state(k_init, objective, lower, upper, data, colony_size, init)

    def body(state, xs):
        t, k = xs
        state, n_scouts = step(state, k, t)
        return state, Info(state.best_f, state.n_evals, n_scouts)

    keys = jax.random.split(k_loop, n_iter)
    ts = jnp.arange(n_iter, dtype=jnp.int32)
    return lax.scan(body, state, (ts, keys))
