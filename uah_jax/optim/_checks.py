"""Boundary checks shared by the optimisers' public functions (plain Python, no tracing).

Every check names the argument and shows the value (``ValueError``/``TypeError``), and
skips values that are JAX tracers: a numeric parameter may be traced (``vmap`` over
``tau1``, ``limit``, ...), and then only its shape and dtype are known.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

Array = jax.Array


def is_tracer(value: Any) -> bool:
    """True for a JAX tracer (a value known only by shape and dtype)."""
    return isinstance(value, jax.core.Tracer)


def check_int(name: str, value: Any, lo: int, hi: int | None = None) -> int:
    """A Python integer in ``[lo, hi]`` (static options: sizes, counts)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"`{name}` (={value!r}) must be an integer")
    if value < lo or (hi is not None and value > hi):
        rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ValueError(f"`{name}` (={value!r}) must be {rng}")
    return int(value)


def check_number(name: str, value: Any, lo: float | None = None, hi: float | None = None,
                 *, integer: bool = False, lo_open: bool = False) -> Any:
    """A numeric parameter that may be traced: scalar, finite, in range when concrete.

    Returns the value unchanged (a tracer, a Python number or an array scalar).
    """
    if is_tracer(value):
        if jnp.ndim(value) != 0:
            raise ValueError(f"`{name}` must be a scalar, got a traced array of shape "
                             f"{jnp.shape(value)} (vmap over it instead)")
        return value
    arr = np.asarray(value)
    if arr.ndim != 0 or arr.dtype.kind not in "biuf" or arr.dtype == bool:
        raise TypeError(f"`{name}` (={value!r}) must be a real scalar")
    v = float(arr)
    if not math.isfinite(v):
        raise ValueError(f"`{name}` (={value!r}) must be finite")
    if integer and v != round(v):
        raise ValueError(f"`{name}` (={value!r}) must be an integer")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise ValueError(f"`{name}` (={value!r}) must be {'>' if lo_open else '>='} {lo}")
    if hi is not None and v > hi:
        raise ValueError(f"`{name}` (={value!r}) must be <= {hi}")
    return value


def check_choice(name: str, value: Any, choices: tuple) -> Any:
    """One of ``choices``; the message lists them."""
    if value not in choices:
        raise ValueError(f"`{name}` (={value!r}) must be one of {list(choices)}")
    return value


def as_keys(key: Any, batched: bool) -> Array:
    """A typed key ``[]`` (or ``[B]`` when ``batched``); raw uint32 ``[..., 2]`` is wrapped."""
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


def check_box(lower: Any, upper: Any) -> tuple[Array, Array]:
    """``lower``/``upper`` as float arrays of one shape ``[D]``, ``D >= 1``; when concrete,
    finite with ``lower < upper`` everywhere."""
    lower = jnp.asarray(lower)
    upper = jnp.asarray(upper)
    if not jnp.issubdtype(lower.dtype, jnp.floating):
        lower = lower.astype(jnp.result_type(float))
    upper = upper.astype(lower.dtype)
    if lower.ndim != 1 or lower.shape != upper.shape or lower.shape[0] < 1:
        raise ValueError(
            f"`lower` and `upper` must be 1-D of the same length >= 1, got shapes "
            f"{lower.shape} and {upper.shape}"
        )
    if not (is_tracer(lower) or is_tracer(upper)):
        lo, hi = np.asarray(lower), np.asarray(upper)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ValueError(f"`lower`/`upper` must be finite, got {lo} / {hi}")
        if not np.all(lo < hi):
            bad = np.flatnonzero(~(lo < hi))
            raise ValueError(f"`lower` must be < `upper` in every dimension; fails at {bad}")
    return lower, upper


def check_objective(objective: Callable, lower: Array, data: Any) -> None:
    """``objective`` accepts ``x [D]`` (and ``data``) and returns a scalar."""
    if not callable(objective):
        raise TypeError(f"`objective` (={objective!r}) must be callable")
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


def check_init(init: Callable | None, lower: Array, colony_size: int, data: Any) -> None:
    """``init(key, lower, upper, colony_size, data)`` returns ``[colony_size, D]``."""
    if init is None:
        return
    if not callable(init):
        raise TypeError(f"`init` (={init!r}) must be callable or None")
    key = jax.eval_shape(lambda: jax.random.key(0))
    box = jax.ShapeDtypeStruct(lower.shape, lower.dtype)
    try:
        out = jax.eval_shape(lambda k, lo, hi, d: init(k, lo, hi, colony_size, d),
                             key, box, box, data)
    except TypeError as e:
        raise TypeError(
            "`init` must accept (key, lower, upper, colony_size, data); calling it failed "
            f"with: {e}"
        ) from e
    want = (colony_size, lower.shape[0])
    if getattr(out, "shape", None) != want:
        raise ValueError(f"`init` must return shape {want} ([colony_size, D]), got "
                         f"{getattr(out, 'shape', out)}")
