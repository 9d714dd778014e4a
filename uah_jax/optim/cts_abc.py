"""CTS-ABC: ABC with a collaborative thinking strategy (paper sec. 4, Algorithm 2).

All D dimensions move. Employed phase (Algorithm 1): the colony's best source (the
leader) searches by "innovative thinking" (eq. 41), every other source (a member) by
"guided thinking" (eq. 43), with ``omega = t / T`` (eq. 42). Onlookers choose sources by
roulette (eq. 44) and make the leader or member move of the chosen source. Scouts
(eqs. 45-49): every source with ``trials >= limit`` draws ``m`` learning cases (other
sources, without replacement), weights them by the z-scores of their fitness (eq. 47),
forms the transition individual ``x_vir = sum_k zeta_k x_k`` (eq. 48) and restarts at
``x_vir + phi (x_best' - x_vir)`` (eq. 49), ``x_best'`` being the best source other
than itself. New sources are clipped to the box.

Two readings (docs/model.md, optimisers), switch ``variant`` (static), or
``CTSParams.anchored`` (traced: both readings then share one compiled program, which is
how :func:`uah_jax.optim.solve` runs the ``cts-abc`` and ``cts-abc-anchored`` entries):

* ``"paper"`` — eqs. 41, 43, 47, 48 exactly as printed::

      leader  v = omega x_b + phi (1 - omega) (x_b - x_k)
      member  v = (1 - omega) x_i + omega [tau1 phi1 (x_b - x_i) + tau2 phi2 (x_r1 - x_r2)]
      scout   zeta = (fit - mean) / std          (sums to 0)

  As printed these mix positions with differences and pull toward the origin.
* ``"anchored"`` — every move anchored at a position::

      leader  v = x_b + phi (1 - omega) (x_b - x_k)
      member  v = x_i + omega tau1 phi1 (x_b - x_i) + (1 - omega) tau2 phi2 (x_r1 - x_r2)
      scout   w = (zeta - min zeta) / sum(zeta - min zeta)   (a weighted centroid)

Choices where the paper is silent: ``phi`` is drawn per (bee, dimension), independently
for the two terms of eq. 43; ``k != leader``; ``r1 != r2`` (either may equal ``i``); the
leader is the current colony's best (re-determined before the onlooker phase);
``omega = t / T`` with ``t = 0 .. T-1``; eq. 47's ``sigma = 0`` gives ``zeta = 0``
(paper) or uniform weights ``1/m`` (anchored); scouts are synchronous (all read the
pre-scout colony). Evaluations: ``SN + 2 SN T + sum(Info.n_scouts)``; the scout
candidates are computed for all sources every iteration (fixed shapes) and counted
only where they fire.

References:
    Paper (this library): sec. 4.2-4.4, eqs. 41-49, Algorithms 1-2, Table 4.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from uah_jax.optim import colony
from uah_jax.optim._checks import check_choice, check_int, check_number
from uah_jax.optim.colony import ColonyState, Info

Array = jax.Array

VARIANTS = ("paper", "anchored")


@dataclasses.dataclass(frozen=True)
class CTSConfig:
    """Static (shape-setting) configuration of CTS-ABC; validated on creation.

    Attributes:
        colony_size: SN (Table 4: 50). >= 3.
        max_iter: iterations T (Table 4: 40/200), the scan length; also omega's
            denominator (eq. 42).
        m: learning cases per scout (eq. 46; the paper gives no value; default 5), in
            ``[1, SN - 1]``.
        variant: ``"paper"`` (eqs. 41, 43, 47-48 as printed) or ``"anchored"`` (every
            move anchored at a position; docs/model.md, optimisers).
    """

    colony_size: int = 50
    max_iter: int = 200
    m: int = 5
    variant: str = "paper"

    def __post_init__(self):
        check_int("colony_size", self.colony_size, 3)
        check_int("max_iter", self.max_iter, 1)
        check_int("m", self.m, 1, self.colony_size - 1)
        check_choice("variant", self.variant, VARIANTS)

    @property
    def n_iter(self) -> int:
        return self.max_iter


class CTSParams(NamedTuple):
    """Numeric parameters of CTS-ABC: traced, so sweeps ``vmap`` over them and a new value
    reuses the compiled program (evosax's ``Params`` idea).

    Attributes:
        limit: abandonment threshold (eq. 45; Table 4: 5), an integer >= 0.
        tau1, tau2: learning factors of eq. 43 (Table 4: 0.7 / 0.4).
        anchored: ``None`` (the default: ``CTSConfig.variant`` chooses the reading at
            trace time) or a boolean (may be traced) choosing the anchored reading
            (``True``) or the printed one (``False``); it overrides ``variant``. Traced,
            one compiled program runs both readings (each move is computed both ways
            and selected: elementwise work, small next to the objective's).
    """

    limit: Any = 5
    tau1: Any = 0.7
    tau2: Any = 0.4
    anchored: Any = None

    def checked(self, dtype: Any = jnp.float32) -> CTSParams:
        """Validated (concrete values only) and cast to arrays (``tau`` in ``dtype``)."""
        check_number("limit", self.limit, 0, integer=True)
        check_number("tau1", self.tau1)
        check_number("tau2", self.tau2)
        anchored = self.anchored
        if anchored is not None:
            anchored = jnp.asarray(anchored)
            if anchored.dtype != jnp.bool_ or anchored.ndim:
                raise TypeError(f"`anchored` must be None or a boolean scalar, got "
                                f"{anchored.dtype} of shape {anchored.shape}")
        return CTSParams(jnp.asarray(self.limit).astype(jnp.int32),
                         jnp.asarray(self.tau1).astype(dtype),
                         jnp.asarray(self.tau2).astype(dtype), anchored)


def _reading(variant: Any, paper: Callable, anchored: Callable) -> Array:
    """``variant``: ``"paper"`` / ``"anchored"`` (static: that branch only) or a boolean
    array (traced: both branches, selected elementwise; ``True`` is anchored)."""
    if isinstance(variant, str):
        return paper() if variant == "paper" else anchored()
    return jnp.where(variant, anchored(), paper())


# ------------------------------------------------------------------- the moves (pure)


def leader_move(x_best: Array, x_k: Array, phi: Array, omega: Array, variant: Any) -> Array:
    """Eq. 41 (``"paper"``) or its anchored reading. Shapes broadcast (``[D]`` or ``[N, D]``).

    ``variant``: ``"paper"``, ``"anchored"`` or a (traced) boolean, ``True`` = anchored.
    """
    step = phi * (1.0 - omega) * (x_best - x_k)
    return _reading(variant, lambda: omega * x_best + step, lambda: x_best + step)


def member_move(
    x_i: Array,
    x_best: Array,
    x_r1: Array,
    x_r2: Array,
    phi1: Array,
    phi2: Array,
    omega: Array,
    tau1: Array | float,
    tau2: Array | float,
    variant: Any,
) -> Array:
    """Eq. 43 (``"paper"``) or its anchored reading; ``phi1``/``phi2`` per dimension
    (``variant`` as in :func:`leader_move`)."""
    guide = tau1 * phi1 * (x_best - x_i)
    diff = tau2 * phi2 * (x_r1 - x_r2)
    return _reading(variant, lambda: (1.0 - omega) * x_i + omega * (guide + diff),
                    lambda: x_i + omega * guide + (1.0 - omega) * diff)


def scout_weights(fit_cases: Array, variant: Any) -> Array:
    """Eq. 47 learning weights over the last axis (``[..., m]``), guarded for sigma = 0.

    ``"paper"``: z-scores ``(fit - mu) / sigma`` (population std), 0 where sigma = 0.
    ``"anchored"``: z-scores shifted to be non-negative and normalised to sum 1; uniform
    ``1/m`` where they are all equal. ``variant`` as in :func:`leader_move`.
    """
    mu = jnp.mean(fit_cases, axis=-1, keepdims=True)
    sigma = jnp.std(fit_cases, axis=-1, keepdims=True)
    ok = sigma > 0
    z = jnp.where(ok, (fit_cases - mu) / jnp.where(ok, sigma, 1.0), 0.0)

    def anchored():
        w = z - jnp.min(z, axis=-1, keepdims=True)
        s = jnp.sum(w, axis=-1, keepdims=True)
        m = fit_cases.shape[-1]
        return jnp.where(s > 0, w / jnp.where(s > 0, s, 1.0), 1.0 / m)

    return _reading(variant, lambda: z, anchored)


def transition(weights: Array, x_cases: Array) -> Array:
    """Eq. 48: ``x_vir = sum_k w_k x_k``; ``weights [..., m]``, ``x_cases [..., m, D]``."""
    return jnp.sum(weights[..., :, None] * x_cases, axis=-2)


def scout_move(x_vir: Array, x_best_other: Array, phi: Array) -> Array:
    """Eq. 49: ``x_vir + phi (x_best' - x_vir)``."""
    return x_vir + phi * (x_best_other - x_vir)


def best_other(f: Array) -> tuple[Array, Array]:
    """Index of the best source and, for each source, of the best source other than it."""
    sn = f.shape[0]
    rows = jnp.arange(sn)
    b = jnp.argmin(f)
    second = jnp.argmin(jnp.where(rows == b, jnp.inf, f))
    return b, jnp.where(rows == b, second, b)


# ------------------------------------------------------------------------------ phases


def learning_cases(bits: colony.Bits, sn: int, m: int) -> Array:
    """``[SN, m]`` distinct indices of other sources for each source (eq. 46).

    Floyd's algorithm draws a uniform m-subset of ``0..SN-2`` in m steps; ``skip`` then
    maps it onto the sources other than the row's own.
    """
    n = sn - 1
    chosen: list[Array] = []
    for top in range(n - m, n):
        t = bits.randint((sn,), top + 1)
        if chosen:
            seen = jnp.any(jnp.stack(chosen, axis=1) == t[:, None], axis=1)
            t = jnp.where(seen, top, t)
        chosen.append(t)
    cases = jnp.stack(chosen, axis=1)
    return colony.skip(cases, jnp.arange(sn, dtype=jnp.int32)[:, None])


def _propose(bits: colony.Bits, x: Array, src: Array, leader: Array, omega: Array,
             config: CTSConfig, params: CTSParams) -> Array:
    """Leader/member candidates for the bees working sources ``src`` ``[N]``."""
    sn, d = x.shape
    n = src.shape[0]
    phi1 = bits.uniform((n, d), x.dtype, -1.0, 1.0)
    phi2 = bits.uniform((n, d), x.dtype, -1.0, 1.0)
    k = bits.other(jnp.broadcast_to(leader, (n,)), sn)
    r1 = bits.randint((n,), sn)
    r2 = bits.other(r1, sn)
    x_best = x[leader]
    variant = _variant(config, params)
    lead = leader_move(x_best[None, :], x[k], phi1, omega, variant)
    memb = member_move(x[src], x_best[None, :], x[r1], x[r2], phi1, phi2, omega,
                       params.tau1, params.tau2, variant)
    return jnp.where((src == leader)[:, None], lead, memb)


def _variant(config: CTSConfig, params: CTSParams) -> Any:
    """The reading: ``params.anchored`` (a boolean array) when set, else ``config.variant``."""
    return config.variant if params.anchored is None else params.anchored


def share_readings(config: CTSConfig, params: CTSParams) -> tuple[CTSConfig, CTSParams]:
    """The same run with the reading moved from the static config into the traced params
    (``anchored``), so both readings map to one compiled program; a set ``anchored`` is
    kept. The result equals the static reading's up to float rounding (the compiled
    programs differ, so XLA may fuse the arithmetic differently)."""
    if params.anchored is not None:
        return config, params
    return (dataclasses.replace(config, variant="paper"),
            params._replace(anchored=config.variant == "anchored"))


def n_bits(sn: int, d: int, m: int) -> int:
    """32-bit words one iteration draws."""
    propose = 2 * sn * d + 3 * sn
    return 2 * propose + sn + m * sn + sn * d


def step(
    state: ColonyState,
    key: Array,
    t: Array,
    *,
    objective: Callable,
    lower: Array,
    upper: Array,
    data: Any,
    config: CTSConfig,
    params: CTSParams,
    budget: Any = None,
) -> tuple[ColonyState, Array]:
    """One CTS-ABC iteration (Algorithm 2, lines 5-45); returns (state, n_scouts).

    The three phases (employed, onlooker, scout) run as three trips of one inner
    ``lax.scan`` whose body proposes the phase's ``SN`` candidates (a ``lax.cond``
    between the leader/member moves and the scouts' restarts), evaluates them, and
    folds them in (greedy selection, or the scouts' replacement). The compiled program
    so holds one copy of the objective per iteration instead of three: on a path cost
    that is most of its kernels, and compilation time follows the kernel count. The
    draws and the arithmetic are those of the phases written out in order (to float
    rounding on a path cost, whose arithmetic XLA may fuse differently in the two
    layouts).
    """
    sn, d = state.x.shape
    dtype = state.x.dtype
    m = config.m
    omega = t.astype(dtype) / config.n_iter
    bits = colony.Bits(key, n_bits(sn, d, m))
    order = jnp.arange(sn, dtype=jnp.int32)
    # The iteration's words, in the order drawn: employed moves, roulette, onlooker
    # moves, learning cases, scout phi.
    n_propose = 2 * sn * d + 3 * sn
    u_roulette = bits.window(n_propose, sn).uniform((sn,), dtype)
    at_cases = 2 * n_propose + sn
    variant = _variant(config, params)

    def moves(state, p):
        # p = 0: employed bees on their own sources (Algorithm 1); p = 1: onlookers on
        # sources chosen by roulette (eq. 44). The leader is the current best.
        leader = jnp.argmin(state.f)
        src = jnp.where(p == 0, order, colony.roulette(u_roulette, colony.fitness(state.f)))
        words = bits.window((n_propose + sn) * p, n_propose)
        v = _propose(words, state.x, src, leader, omega, config, params)
        return colony.clip(v, lower, upper), src

    def scouts(state, p):
        # Eqs. 45-49: m distinct learning cases other than itself, for every source.
        del p
        words = bits.window(at_cases, m * sn + sn * d)
        cases = learning_cases(words, sn, m)  # [SN, m]
        w = scout_weights(colony.fitness(state.f)[cases], variant)
        x_vir = transition(w, state.x[cases])
        _, other = best_other(state.f)
        phi = words.uniform((sn, d), dtype, -1.0, 1.0)
        words.done()
        return colony.clip(scout_move(x_vir, state.x[other], phi), lower, upper), order

    def phase(state, p):
        v, src = lax.cond(p == 2, scouts, moves, state, p)
        fv = colony.evaluate(objective, v, data)
        kept = colony.greedy_many(state, src, v, fv,
                                  colony.budget_mask(state.n_evals, order, budget))
        fired = state.trials >= params.limit
        rank = jnp.cumsum(fired, dtype=jnp.int32) - 1
        fire = fired & colony.budget_mask(state.n_evals, rank, budget)
        restarted = colony.replace(state, v, fv, fire)
        state = jax.tree_util.tree_map(lambda a, b: jnp.where(p == 2, a, b), restarted, kept)
        best = colony.update_best(state)  # after the onlookers and after the scouts
        state = state._replace(best_x=jnp.where(p > 0, best.best_x, state.best_x),
                               best_f=jnp.where(p > 0, best.best_f, state.best_f))
        return state, jnp.where(p == 2, jnp.sum(fire, dtype=jnp.int32), 0)

    state, n_scouts = lax.scan(phase, state, jnp.arange(3, dtype=jnp.int32))
    return state, n_scouts[2]


def run(
    key: Array,
    objective: Callable,
    lower: Array,
    upper: Array,
    data: Any = None,
    config: CTSConfig = CTSConfig(),
    params: CTSParams | None = None,
    budget: Any = None,
    init: Callable | None = None,
) -> tuple[ColonyState, Info]:
    """Run CTS-ABC: one ``lax.scan`` over ``config.n_iter`` iterations.

    Args:
        key: typed PRNG key.
        objective: ``[D] -> []`` (or ``([D], data) -> []``).
        lower, upper: ``[D]`` box.
        data: optional pytree passed to the objective.
        config: static :class:`CTSConfig`.
        params: numeric :class:`CTSParams` (may be traced); ``None``: the defaults.
        budget: optional evaluation budget (init included; may be traced).
        init: initial-colony hook ``init(key, lower, upper, SN, data) -> [SN, D]``;
            ``None`` is eq. 38.

    Returns:
        Final :class:`ColonyState` and stacked :class:`Info` (``[n_iter]``).
    """
    params = (CTSParams() if params is None else params).checked(lower.dtype)

    def _step(state, k, t):
        return step(state, k, t, objective=objective, lower=lower, upper=upper, data=data,
                    config=config, params=params, budget=budget)

    return colony.run_colony(_step, key, objective, lower, upper, data, config.colony_size,
                             config.n_iter, init)
