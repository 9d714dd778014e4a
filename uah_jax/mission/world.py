"""The true world of a mission: one realisation of the threat motion model, and noisy
observations of it.

The true threats follow the same stochastic model as the forecast's particles
(:mod:`uah_jax.threats.motion`, eqs. 2–16), driven by a separate *world key*: motion step
``m`` draws its uniforms from ``fold_in(world_key, m)`` and the observation after it its
noise from ``fold_in(fold_in(world_key, m), 1)``. So a world is a pure function of its
key, whichever strategy flies in it and however long: :func:`~uah_jax.mission.fly` steps
it one control step at a time and :func:`world_tracks` realises many worlds at once
(``vmap``) for :func:`~uah_jax.mission.evaluate_plans`, and both see the same threats.

**Worlds the forecast gets wrong.** With the same model on both sides the forecast is
right by construction, so a plan's score says nothing about a forecast that is wrong. A
:class:`Truth` bends the true threats away from the model the forecast assumes, in three
ways (``docs/model.md`` §7):

* ``speed_factor``: initial and mean speeds (v_mean of eqs. 6–8 and 14) × the factor, a
  faster (or slower) threat; it acts through :func:`world_params` and
  :func:`true_initial_states`, not through :func:`world_step`;
* ``turn_factor``: the turn probability ``1 - p`` of eq. 3 × the factor, clipped to
  [0, 1], before eq. 2 splits it: ``< 1`` holds headings longer, ``> 1`` turns more;
* ``pursue``: the probability per step that a mobile threat, instead of eq. 12's
  roulette, takes the candidate heading (±90° at most, slope-blocked ones excluded) closest
  to its bearing to the helicopter, then moves as the model moves (eq. 16, the map-edge
  rule, the speed update). That draw has its own stream,
  ``fold_in(fold_in(world_key, m), 2)``, so the roulette's uniforms stay those of the
  model's world: worlds with and without pursuit share their key's draws.

``truth=None`` (and the model's ``Truth()``) gives the model's worlds bit for bit. A
Truth's fields are numbers, traced under ``jit``/``vmap``, so a sweep over them compiles
once; named presets are in :data:`TRUTHS`.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from uah_jax._checks import ArgumentTypeError, check_number, is_tracer
from uah_jax.scenario import Scenario
from uah_jax.terrain import Terrain
from uah_jax.threats.motion import (
    StepParams,
    ThreatState,
    initial_states,
    step_params,
    step_with_uniform,
)
from uah_jax.threats.slots import threat_slots

__all__ = ["Truth", "TRUTHS", "truth_of", "world_params", "true_initial_states",
           "world_step", "observe", "world_tracks"]


class Truth(NamedTuple):
    """How the true threats depart from the motion model the forecast assumes.

    A pytree of numbers (Python floats or scalars, traced under ``jit``), so a sweep
    over its values reuses one compiled program. ``Truth()`` is the model itself.

    Attributes:
        speed_factor: initial and mean speeds × this (> 0); acts through
            :func:`world_params` (v_mean of eqs. 6–8, 14) and :func:`true_initial_states`.
        turn_factor: the turn probability ``1 - p`` of eq. 3 × this, clipped to [0, 1],
            before eq. 2 splits it among ±45° and ±90° (>= 0; 0: never turns on open
            ground; large: turns on every step).
        pursue: probability per step, in [0, 1], that a mobile threat takes the candidate
            heading closest to its bearing to the helicopter instead of eq. 12's roulette.
    """

    speed_factor: float = 1.0
    turn_factor: float = 1.0
    pursue: float = 0.0


#: Named truths: the model itself and one departure of each kind.
TRUTHS = {
    "model": Truth(),
    "faster": Truth(speed_factor=1.5),
    "persistent": Truth(turn_factor=0.25),
    "pursuit": Truth(pursue=0.5),
}


def truth_of(spec: Any) -> Truth:
    """A validated :class:`Truth` from a name of :data:`TRUTHS`, a dict of its fields, a
    Truth or ``None`` (the model).

    Traced fields are checked for shape only (their values are unknown).

    Raises:
        ValueError: for an unknown name or field, or a field out of range
            (``speed_factor > 0``, ``turn_factor >= 0``, ``pursue`` in [0, 1]).
        TypeError: for a spec of another type (an ``ArgumentTypeError``, also a
            ``ValueError``).
    """
    if spec is None:
        return Truth()
    if isinstance(spec, str):
        if spec not in TRUTHS:
            raise ValueError(f"`truth` (={spec!r}) must be one of {list(TRUTHS)} (or a "
                             f"dict of Truth fields, a Truth or None)")
        return TRUTHS[spec]
    if isinstance(spec, dict):
        bad = sorted(set(spec) - set(Truth._fields))
        if bad:
            raise ValueError(f"unknown Truth field(s) {bad}; the fields are "
                             f"{list(Truth._fields)}")
        spec = Truth(**spec)
    if not isinstance(spec, Truth):
        raise ArgumentTypeError(f"`truth` (={spec!r}) must be a name of {list(TRUTHS)}, a "
                                f"dict of Truth fields, a Truth or None")
    check_number("truth.speed_factor", spec.speed_factor, 0.0, lo_open=True)
    check_number("truth.turn_factor", spec.turn_factor, 0.0)
    check_number("truth.pursue", spec.pursue, 0.0, 1.0)
    return spec


def _chases(truth: Truth) -> bool:
    """Whether pursuit may happen (``pursue`` traced or > 0), so the UAH is needed."""
    return is_tracer(truth.pursue) or float(np.asarray(truth.pursue)) > 0.0


def _resolve(truth, uah_xy, shape: tuple):
    """``(truth, uah_xy)`` for the jitted programs: ``(None, None)`` for the model's
    worlds as they have always been; otherwise a float32 Truth and the UAH's positions
    (``None`` when nothing pursues)."""
    if truth is None:
        return None, None
    truth = truth_of(truth)
    if not _chases(truth):
        uah_xy = None
    elif uah_xy is None:
        raise ValueError(f"`uah_xy` is required when `truth.pursue` (={truth.pursue!r}) "
                         f"may be > 0: the threats pursue the helicopter there")
    elif jnp.shape(uah_xy) != shape:
        raise ValueError(f"`uah_xy` must have shape {shape}, got {jnp.shape(uah_xy)}")
    truth = Truth(*(jnp.asarray(v, jnp.float32) for v in truth))
    return truth, None if uah_xy is None else jnp.asarray(uah_xy, jnp.float32)


def world_params(scenario: Scenario, *, dt_h: float, t_total: float,
                 speed_model: str = "recover", flat_deg: float = 0.5,
                 lookahead_cells: float = 1.0, truth: Any = None) -> StepParams:
    """:class:`~uah_jax.threats.motion.StepParams` ``[K]`` of the scenario's true threats
    (a threat with initial speed 0 stays put).

    Args:
        truth: a :class:`Truth` or what :func:`truth_of` takes; its ``speed_factor``
            scales the mean speed v_mean (eqs. 6–8, 14, and the speed cap 2 v_mean).
            ``None``: the model's parameters.
    """
    if truth is not None:
        truth = truth_of(truth)
    slots = threat_slots(scenario)
    plist = [step_params(slots.motion[i], int(slots.intention[i]), dt=dt_h, t_total=t_total,
                         flat_deg=flat_deg, lookahead_km=lookahead_cells * scenario.cell_km,
                         speed_model=speed_model, mobile=bool(slots.speed[i] > 0))
             for i in range(slots.size)]
    params = jax.tree.map(lambda *a: jnp.stack(a), *plist)
    if truth is None:
        return params
    return params._replace(
        mean_speed=params.mean_speed * jnp.asarray(truth.speed_factor, jnp.float32))


def true_initial_states(scenario: Scenario, truth: Any = None) -> ThreatState:
    """The scenario's threats ``[K]`` at t = 0 in the true world: those of
    :func:`~uah_jax.threats.motion.initial_states`, speeds × ``truth.speed_factor``.

    ``truth=None`` gives ``initial_states(scenario)`` itself.
    """
    init = initial_states(scenario)
    if truth is None:
        return init
    truth = truth_of(truth)
    return init._replace(speed=init.speed * jnp.asarray(truth.speed_factor, jnp.float32))


def _step(world_key, index, state: ThreatState, params: StepParams, terrain: Terrain, t,
          truth: Truth | None = None, uah_xy=None):
    k = state.x.shape[0]
    sub = jax.random.fold_in(world_key, index)
    u = jax.random.uniform(sub, (k,), jnp.float32)
    if truth is None:
        new, _ = jax.vmap(step_with_uniform, in_axes=(0, 0, 0, None, None))(
            u, state, params, terrain, t)
        return new
    chase = None
    if uah_xy is not None:
        # Its own stream (1 is the observation noise): the roulette's u stays the model's.
        chase = jax.random.uniform(jax.random.fold_in(sub, 2), (k,), jnp.float32) < truth.pursue

    def one(u_i, s_i, p_i, c_i):
        return step_with_uniform(u_i, s_i, p_i, terrain, t, turn_factor=truth.turn_factor,
                                 toward=uah_xy, chase=c_i)[0]

    return jax.vmap(one)(u, state, params, chase)


_world_step = jax.jit(_step)


def world_step(world_key, index, state: ThreatState, params: StepParams, terrain: Terrain, t,
               truth: Any = None, uah_xy=None):
    """Motion step ``index`` (starting at time ``t`` h) of every true threat ``[K]``.

    Args:
        world_key: the world's typed key; step ``index`` draws from
            ``fold_in(world_key, index)`` (and pursuit from its ``fold_in(., 2)``).
        index: int, the motion step.
        state: :class:`~uah_jax.threats.motion.ThreatState` ``[K]``.
        params: :func:`world_params` (built with the same ``truth``: its
            ``speed_factor`` acts there, not here).
        terrain: the scenario's terrain.
        t: time at the start of the step, h.
        truth: a :class:`Truth` or what :func:`truth_of` takes; ``None``: the model.
        uah_xy: the helicopter's position ``[2]`` (x, y km) at the start of the step;
            needed only when ``truth.pursue`` may be > 0.

    Returns:
        The :class:`~uah_jax.threats.motion.ThreatState` ``[K]`` after the step. Batch
        worlds with ``jax.vmap`` over ``(world_key, state, uah_xy)``.

    Raises:
        ValueError: for a bad ``truth``, or ``uah_xy`` missing or not ``[2]`` while
            threats pursue.

    References: eqs. 2, 3, 12, 16; ``docs/model.md`` §7.
    """
    truth, uah_xy = _resolve(truth, uah_xy, (2,))
    return _world_step(world_key, index, state, params, terrain, t, truth, uah_xy)


@jax.jit
def observe(world_key, index, state: ThreatState, obs_sigma_km, terrain: Terrain):
    """The observation after motion step ``index``: positions plus independent normal
    noise of ``obs_sigma_km`` (clipped to the map); heading and speed exact."""
    k = state.x.shape[0]
    n = jax.random.normal(jax.random.fold_in(jax.random.fold_in(world_key, index), 1), (2, k))
    hh, ww = terrain.heights.shape
    x = jnp.clip(state.x + obs_sigma_km * n[0], terrain.x_min,
                 terrain.x_min + (ww - 1) * terrain.cell_km)
    y = jnp.clip(state.y + obs_sigma_km * n[1], terrain.y_min,
                 terrain.y_min + (hh - 1) * terrain.cell_km)
    return state._replace(x=x, y=y)


@functools.partial(jax.jit, static_argnames=("n_steps",))
def _tracks(world_keys, init: ThreatState, params: StepParams, terrain: Terrain,
            truth: Truth | None, uah_xy, *, n_steps: int):
    dt = params.dt[0]

    def one(wk):
        def body(state, xs):
            m, toward = xs
            new = _step(wk, m, state, params, terrain, m.astype(jnp.float32) * dt, truth,
                        toward)
            return new, jnp.stack([new.x, new.y], axis=-1)

        _, xy = lax.scan(body, init, (jnp.arange(n_steps, dtype=jnp.int32), uah_xy))
        xy0 = jnp.stack([init.x, init.y], axis=-1)[None]  # xy: [N, K, 2]
        return jnp.swapaxes(jnp.concatenate([xy0, xy], axis=0), 0, 1)

    return jax.vmap(one)(world_keys)


def world_tracks(world_keys, init: ThreatState, params: StepParams, terrain: Terrain, *,
                 n_steps: int, truth: Any = None, uah_xy=None):
    """True positions ``[B, K, n_steps + 1, 2]`` of ``B`` worlds (step 0 = ``init``).

    World ``b`` is the one :func:`world_step` realises step by step from
    ``world_keys[b]`` with the same ``truth`` and UAH positions.

    Args:
        world_keys: typed keys ``[B]``.
        init: :class:`~uah_jax.threats.motion.ThreatState` ``[K]`` at t = 0
            (:func:`true_initial_states` with the same ``truth``).
        params: :func:`world_params` with the same ``truth``.
        terrain: the scenario's terrain.
        n_steps: motion steps (static).
        truth: a :class:`Truth` or what :func:`truth_of` takes; ``None``: the model.
        uah_xy: ``[n_steps, 2]`` the helicopter's position (km) at the start of each
            motion step along a fixed plan, the same in every world; needed only when
            ``truth.pursue`` may be > 0.

    Raises:
        ValueError: for a bad ``truth``, or ``uah_xy`` missing or not ``[n_steps, 2]``
            while threats pursue.

    References: eqs. 2, 3, 12, 16; ``docs/model.md`` §7.
    """
    truth, uah_xy = _resolve(truth, uah_xy, (n_steps, 2))
    return _tracks(world_keys, init, params, terrain, truth, uah_xy, n_steps=n_steps)


# Compilations are counted on the program (tests/mission/test_mission.py).
world_tracks._cache_size = _tracks._cache_size
