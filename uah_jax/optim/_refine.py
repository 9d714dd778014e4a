"""Gradient refinement of a solution with optax, projected onto the box.

From a start ``x0``, ``steps`` steps of an optax optimiser on a differentiable surrogate
``smooth`` (default: the objective itself), each followed by projection (clipping) onto
the box. The optimiser works on the box-normalised variable ``u = (x - lower) /
(upper - lower)`` in ``[0, 1]^D``, so learning rates are fractions of each dimension's
width (a path's y in km and z in m get comparable steps). Default optimiser:
``optax.adam`` with a cosine-decayed learning rate from ``lr = 1e-2`` (1 % of the box
width) to 0 over the ``steps``.

After every step the iterate's **exact** objective is evaluated; the result is the best
of the start and all iterates by exact objective, so refinement never returns a worse
exact cost than its start. Counts: ``n_grads = steps`` gradient calls of ``smooth``,
``n_evals = steps`` exact evaluations (+1 when the start's value ``f0`` is not given).

Temperature: with ``temperature=None`` the surrogate is called like the objective,
``smooth(x)`` or ``smooth(x, data)``. With ``temperature=T`` (a scalar) or
``(T_start, T_end)`` (annealed geometrically over the steps), it is called as
``smooth(x, data, T_t)`` (``data`` may be None).

The learning rate ``lr`` and the temperatures are traced (a new value reuses the
compiled program); ``steps`` and the optimiser object are static.

References:
    docs/model.md (optimisers: gradient refinement). The paper reports exact costs
    only (sec. 5); the refinement is this library's extension.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from jax import lax

from uah_jax.optim import colony
from uah_jax.optim._checks import check_box, check_int, check_number

Array = jax.Array


class RefineResult(NamedTuple):
    """Result of :func:`refine`.

    Attributes:
        x: ``[D]`` best of start and iterates (exact objective).
        f: ``[]`` its exact objective.
        f0: ``[]`` exact objective of the start.
        history: ``[steps]`` best-so-far exact objective after each step.
        loss: ``[steps]`` surrogate value at each step's point (before the update).
        n_evals: ``[]`` exact objective evaluations.
        n_grads: ``[]`` gradient evaluations of the surrogate.
    """

    x: Array
    f: Array
    f0: Array
    history: Array
    loss: Array
    n_evals: Array
    n_grads: Array


def default_optimizer(steps: int, lr: Any = 1e-2) -> optax.GradientTransformation:
    """Adam with a cosine decay from ``lr`` to 0 over ``steps`` (normalised coordinates);
    ``lr`` may be traced."""
    return optax.adam(optax.cosine_decay_schedule(lr, max(int(steps), 1)))


def temperatures(temperature: Any, steps: int, dtype: Any) -> Array | None:
    """Per-step temperatures ``[steps]``: constant, or geometric from start to end."""
    if temperature is None:
        return None
    t = jnp.asarray(temperature, dtype)
    if t.ndim == 0:
        return jnp.broadcast_to(t, (steps,))
    frac = jnp.arange(steps, dtype=dtype) / max(steps - 1, 1)
    return t[0] * (t[1] / t[0]) ** frac


def _call(fn: Callable, x: Array, data: Any, temp: Array | None) -> Array:
    if temp is not None:
        return fn(x, data, temp)
    if data is None:
        return fn(x)
    return fn(x, data)


def refine_core(
    objective: Callable,
    smooth: Callable | None,
    optimizer: optax.GradientTransformation,
    steps: int,
    x0: Array,
    f0: Array | None,
    lower: Array,
    upper: Array,
    data: Any = None,
    temps: Array | None = None,
) -> RefineResult:
    """Traceable body of :func:`refine` (no validation, no jit)."""
    smooth = objective if smooth is None else smooth
    width = upper - lower
    extra = 0
    if f0 is None:
        f0 = colony.sanitize(jnp.asarray(_call(objective, x0, data, None), x0.dtype))
        extra = 1

    def loss_fn(u, temp):
        return jnp.asarray(_call(smooth, lower + u * width, data, temp), x0.dtype)

    u0 = jnp.clip((x0 - lower) / width, 0.0, 1.0)
    opt_state = optimizer.init(u0)
    temps_xs = jnp.zeros((steps,), x0.dtype) if temps is None else temps

    def body(carry, temp):
        u, opt_state, bx, bf = carry
        val, g = jax.value_and_grad(loss_fn)(u, None if temps is None else temp)
        g = jnp.where(jnp.isfinite(g), g, 0.0)
        updates, opt_state = optimizer.update(g, opt_state, u)
        u = jnp.clip(optax.apply_updates(u, updates), 0.0, 1.0)
        x = lower + u * width
        f = colony.sanitize(jnp.asarray(_call(objective, x, data, None), x0.dtype))
        better = f < bf
        bx = jnp.where(better, x, bx)
        bf = jnp.where(better, f, bf)
        return (u, opt_state, bx, bf), (bf, val)

    (_, _, bx, bf), (hist, loss) = lax.scan(body, (u0, opt_state, x0, f0), temps_xs)
    return RefineResult(
        x=bx, f=bf, f0=f0, history=hist, loss=loss,
        n_evals=jnp.asarray(steps + extra, jnp.int32),
        n_grads=jnp.asarray(steps, jnp.int32),
    )


@functools.partial(jax.jit, static_argnames=("objective", "smooth", "optimizer", "steps"))
def _refine_jit(x0, lower, upper, data, temps, lr, *, objective, smooth, optimizer, steps):
    opt = default_optimizer(steps, lr) if optimizer is None else optimizer
    return refine_core(objective, smooth, opt, steps, x0, None, lower, upper, data, temps)


def refine(
    objective: Callable,
    x0: Array,
    lower: Array,
    upper: Array,
    smooth: Callable | None = None,
    steps: int = 100,
    optimizer: optax.GradientTransformation | None = None,
    *,
    data: Any = None,
    temperature: Any = None,
    lr: Any = 1e-2,
) -> RefineResult:
    """Refine ``x0`` by projected gradient steps on ``smooth``; keep the exact best.

    Args:
        objective: exact objective ``[D] -> []`` (or ``([D], data) -> []``).
        x0: ``[D]`` start (clipped into the box).
        lower, upper: ``[D]`` finite box, ``lower < upper``.
        smooth: differentiable surrogate; ``None`` uses ``objective``.
        steps: number of optimiser steps (>= 1).
        optimizer: an optax transformation acting on box-normalised coordinates; ``None``
            is Adam with cosine decay from ``lr``. It is a static (jit) argument hashed
            by identity: build it once and reuse it.
        data: optional pytree passed to objective and surrogate.
        temperature: ``None``, a scalar, or ``(start, end)``; see the module docstring.
        lr: learning rate of the default optimiser (fraction of the box width; may be
            traced).

    Returns:
        :class:`RefineResult`.

    Raises:
        ValueError: on bad shapes or ``steps < 1``.

    Examples:
        >>> r = refine(uah_jax.testfns.sphere, x0, lower, upper, steps=50)
    """
    lower, upper = check_box(lower, upper)
    x0 = jnp.asarray(x0, lower.dtype)
    if x0.shape != lower.shape:
        raise ValueError(f"`x0` must have the box's shape {lower.shape}, got {x0.shape}")
    steps = check_int("steps", steps, 1)
    check_number("lr", lr, 0.0, lo_open=True)
    temps = temperatures(temperature, steps, lower.dtype)
    return _refine_jit(x0, lower, upper, data, temps, jnp.asarray(lr, lower.dtype),
                       objective=objective, smooth=smooth, optimizer=optimizer, steps=steps)
