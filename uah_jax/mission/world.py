"""The true world of a mission: one realisation of the threat motion model, and noisy
observations of it.

The true threats follow the same stochastic model as the forecast's particles
(:mod:`uah_jax.threats.motion`, eqs. 2–16), driven by a separate *world key*: motion step
``m`` draws its uniforms from ``fold_in(world_key, m)`` and the observation after it its
noise from ``fold_in(fold_in(world_key, m), 1)``. So a world is a pure function of its
key, whichever strategy flies in it and however long: :func:`~uah_jax.mission.fly` steps
it one control step at a time and :func:`world_tracks` realises many worlds at once
(``vmap``) for :func:`~uah_jax.mission.evaluate_plans`, and both see the same threats.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax import lax

from uah_jax.scenario import Scenario
from uah_jax.terrain import Terrain
from uah_jax.threats.motion import StepParams, ThreatState, step_params, step_with_uniform
from uah_jax.threats.slots import threat_slots

__all__ = ["world_params", "world_step", "observe", "world_tracks"]


def world_params(scenario: Scenario, *, dt_h: float, t_total: float,
                 speed_model: str = "recover", flat_deg: float = 0.5,
                 lookahead_cells: float = 1.0) -> StepParams:
    """:class:`~uah_jax.threats.motion.StepParams` ``[K]`` of the scenario's true threats
    (a threat with initial speed 0 stays put)."""
    slots = threat_slots(scenario)
    plist = [step_params(slots.motion[i], int(slots.intention[i]), dt=dt_h, t_total=t_total,
                         flat_deg=flat_deg, lookahead_km=lookahead_cells * scenario.cell_km,
                         speed_model=speed_model, mobile=bool(slots.speed[i] > 0))
             for i in range(slots.size)]
    return jax.tree.map(lambda *a: jnp.stack(a), *plist)


def _step(world_key, index, state: ThreatState, params: StepParams, terrain: Terrain, t):
    k = state.x.shape[0]
    u = jax.random.uniform(jax.random.fold_in(world_key, index), (k,), jnp.float32)
    new, _ = jax.vmap(step_with_uniform, in_axes=(0, 0, 0, None, None))(
        u, state, params, terrain, t)
    return new


@jax.jit
def world_step(world_key, index, state: ThreatState, params: StepParams, terrain: Terrain, t):
    """Motion step ``index`` (starting at time ``t`` h) of every true threat ``[K]``."""
    return _step(world_key, index, state, params, terrain, t)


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
def world_tracks(world_keys, init: ThreatState, params: StepParams, terrain: Terrain, *,
                 n_steps: int):
    """True positions ``[B, K, n_steps + 1, 2]`` of ``B`` worlds (step 0 = ``init``)."""
    dt = params.dt[0]

    def one(wk):
        def body(state, m):
            new = _step(wk, m, state, params, terrain, m.astype(jnp.float32) * dt)
            return new, jnp.stack([new.x, new.y], axis=-1)

        _, xy = lax.scan(body, init, jnp.arange(n_steps, dtype=jnp.int32))  # [N, K, 2]
        xy0 = jnp.stack([init.x, init.y], axis=-1)[None]
        return jnp.swapaxes(jnp.concatenate([xy0, xy], axis=0), 0, 1)

    return jax.vmap(one)(world_keys)
