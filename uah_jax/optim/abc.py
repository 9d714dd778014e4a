"""Canonical artificial bee colony (Karaboga), the paper's baseline (eq. 40).

Each iteration: every employed bee moves its source along ONE random dimension j,
``v_ij = x_ij + phi (x_ij - x_kj)`` with a random neighbour ``k != i`` and
``phi ~ U(-1, 1)`` (eq. 40), clipped to the box, kept if better (greedy); ``SN``
onlookers pick sources by roulette on eq. 39's fitness (eq. 44) and make the same move;
then ONE scout: the source with the most failed trials, if ``trials >= limit``, is
re-initialised uniformly in the box (eq. 38) and evaluated.

Evaluations: ``SN`` (initial colony) + ``2 SN`` per iteration + one per scout that fired
(``Info.n_scouts``, 0 or 1 per iteration). The scout's candidate is computed every
iteration (fixed shapes) but only counted, and only used, when it fires.

References:
    Karaboga, D. (2005), "An idea based on honey bee swarm for numerical optimization",
    Tech. Rep. TR06, Erciyes University. Karaboga & Basturk (2007), J. Global Optim. 39.
    Paper (this library): eqs. 38-40, 44.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from uah_jax.optim import colony
from uah_jax.optim._checks import check_int, check_number
from uah_jax.optim.colony import ColonyState, Info

Array = jax.Array


@dataclasses.dataclass(frozen=True)
class ABCConfig:
    """Static (shape-setting) configuration of the canonical ABC; validated on creation.

    Attributes:
        colony_size: SN, number of food sources (= employed = onlooker bees). >= 2.
        max_iter: iterations (the scan length). >= 1.
    """

    colony_size: int = 50
    max_iter: int = 200

    def __post_init__(self):
        check_int("colony_size", self.colony_size, 2)
        check_int("max_iter", self.max_iter, 1)

    @property
    def n_iter(self) -> int:
        return self.max_iter


class ABCParams(NamedTuple):
    """Numeric parameters of the canonical ABC: traced, so sweeps ``vmap`` over them and a
    new value reuses the compiled program (evosax's ``Params`` idea).

    Attributes:
        limit: abandonment threshold on the trial counter (eq. 45; Table 4: 5). An
            integer >= 0.
    """

    limit: Any = 5

    def checked(self, dtype: Any = None) -> ABCParams:
        """Validated (concrete values only) and cast to arrays (``dtype`` unused: the
        only field is an integer)."""
        del dtype
        check_number("limit", self.limit, 0, integer=True)
        return ABCParams(jnp.asarray(self.limit).astype(jnp.int32))


def abc_move(x: Array, src: Array, k: Array, j: Array, phi: Array) -> Array:
    """Eq. 40 on one dimension, for a batch of bees.

    Args:
        x: ``[SN, D]`` colony.
        src: ``[N]`` source index of each bee.
        k: ``[N]`` neighbour index (``k != src``).
        j: ``[N]`` the dimension that moves.
        phi: ``[N]`` draws in ``[-1, 1)``.

    Returns:
        ``[N, D]``: ``x[src]`` with coordinate ``j`` replaced by
        ``x[src, j] + phi (x[src, j] - x[k, j])`` (not clipped).
    """
    xi = x[src]
    hit = jnp.arange(x.shape[1])[None, :] == j[:, None]
    return jnp.where(hit, xi + phi[:, None] * (xi - x[k]), xi)


def _move_batch(bits: colony.Bits, x: Array, src: Array) -> Array:
    sn, d = x.shape
    k = bits.other(src, sn)
    j = bits.randint(src.shape, d)
    phi = bits.uniform(src.shape, x.dtype, -1.0, 1.0)
    return abc_move(x, src, k, j, phi)


def n_bits(sn: int, d: int) -> int:
    """32-bit words one iteration draws: (k, j, phi) x 2 phases + roulette + scout."""
    return 7 * sn + d


def step(
    state: ColonyState,
    key: Array,
    t: Array,
    *,
    objective: Callable,
    lower: Array,
    upper: Array,
    data: Any,
    config: ABCConfig,
    params: ABCParams,
    budget: Any = None,
) -> tuple[ColonyState, Array]:
    """One ABC iteration (employed, onlooker, scout); returns (state, n_scouts).

    The employed and onlooker phases run as two trips of one inner ``lax.scan`` (the
    employed bees are onlookers whose sources are ``0 .. SN-1``), and the scout's
    candidate, which does not depend on the colony, is evaluated with each phase's
    batch (``SN + 1`` points). So the compiled program holds one copy of the objective
    for the whole iteration instead of three: on a path cost that is most of its
    kernels, and compilation time follows the kernel count. The draws and the
    arithmetic are those of the phases written out one after the other (XLA may fuse a
    cost's arithmetic differently in the two layouts, so on a path cost the results
    agree to float rounding, not bit for bit). The scout's point is evaluated twice
    per iteration and counted once, when it fires.
    """
    del t
    sn, d = state.x.shape
    bits = colony.Bits(key, n_bits(sn, d))
    order = jnp.arange(sn, dtype=jnp.int32)
    # The iteration's words, in the order drawn: employed move (k, j, phi), roulette,
    # onlooker move, scout.
    u_roulette = bits.window(3 * sn, sn).uniform((sn,), state.x.dtype)
    u_scout = bits.window(7 * sn, d).uniform((1, d), state.x.dtype)
    new = lower[None, :] + u_scout * (upper - lower)[None, :]

    def phase(state, p):
        # p = 0: employed bees, bee i works source i; p = 1: onlookers, roulette on
        # eq. 39 fitness (eq. 44). Then the same move (eq. 40) and greedy selection.
        src = jnp.where(p == 0, order, colony.roulette(u_roulette, colony.fitness(state.f)))
        v = colony.clip(_move_batch(bits.window(4 * sn * p, 3 * sn), state.x, src),
                        lower, upper)
        fv = colony.evaluate(objective, jnp.concatenate([v, new]), data)
        allowed = colony.budget_mask(state.n_evals, order, budget)
        state = colony.greedy_many(state, src, v, fv[:sn], allowed)
        best = colony.update_best(state)  # after the onlookers only
        state = state._replace(best_x=jnp.where(p == 1, best.best_x, state.best_x),
                               best_f=jnp.where(p == 1, best.best_f, state.best_f))
        return state, fv[sn]

    state, f_new = lax.scan(phase, state, jnp.arange(2, dtype=jnp.int32))

    # One scout: the most-tried source, if it reached the limit (eq. 38).
    s = jnp.argmax(state.trials)
    fire = (
        (order == s)
        & (state.trials[s] >= params.limit)
        & colony.budget_mask(state.n_evals, jnp.zeros((), jnp.int32), budget)
    )
    state = colony.replace(state, jnp.broadcast_to(new, state.x.shape),
                           jnp.broadcast_to(f_new[0], state.f.shape), fire)
    state = colony.update_best(state)
    return state, jnp.sum(fire, dtype=jnp.int32)


def run(
    key: Array,
    objective: Callable,
    lower: Array,
    upper: Array,
    data: Any = None,
    config: ABCConfig = ABCConfig(),
    params: ABCParams | None = None,
    budget: Any = None,
    init: Callable | None = None,
) -> tuple[ColonyState, Info]:
    """Run the canonical ABC: one ``lax.scan`` over ``config.n_iter`` iterations.

    Args:
        key: typed PRNG key.
        objective: ``[D] -> []`` (or ``([D], data) -> []``).
        lower, upper: ``[D]`` box.
        data: optional pytree passed to the objective.
        config: static :class:`ABCConfig`.
        params: numeric :class:`ABCParams` (may be traced); ``None``: the defaults.
        budget: optional evaluation budget (init included); may be a traced int32
            scalar (so sweeping budgets at a fixed ``max_iter`` does not recompile).
        init: initial-colony hook ``init(key, lower, upper, SN, data) -> [SN, D]``;
            ``None`` is eq. 38.

    Returns:
        Final :class:`ColonyState` and stacked :class:`Info` (``[n_iter]``).
    """
    params = (ABCParams() if params is None else params).checked()

    def _step(state, k, t):
        return step(state, k, t, objective=objective, lower=lower, upper=upper, data=data,
                    config=config, params=params, budget=budget)

    return colony.run_colony(_step, key, objective, lower, upper, data, config.colony_size,
                             config.n_iter, init)
