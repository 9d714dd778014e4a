"""Argument checks for the whole library's public functions (plain Python, no tracing).

Every check names the argument and shows the value, and skips values that are JAX
tracers: a numeric parameter may be traced (``vmap`` over ``tau1``, ``coverage``, ...),
and then only its shape and dtype are known.

A value of the wrong type raises :class:`ArgumentTypeError`, which is both a
``TypeError`` and a ``ValueError`` (as NumPy's ``AxisError`` is both a ``ValueError`` and
an ``IndexError``): callers that catch either keep working.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

Array = jax.Array


class ArgumentTypeError(TypeError, ValueError):
    """An argument of the wrong type (also a ``ValueError``, see the module docstring)."""


def is_tracer(value: Any) -> bool:
    """True for a JAX tracer (a value known only by shape and dtype)."""
    return isinstance(value, jax.core.Tracer)


def check_int(name: str, value: Any, lo: int, hi: int | None = None) -> int:
    """A Python integer in ``[lo, hi]`` (static options: sizes, counts)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ArgumentTypeError(f"`{name}` (={value!r}) must be an integer")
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
        raise ArgumentTypeError(f"`{name}` (={value!r}) must be a real scalar")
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


def check_bool(name: str, value: Any) -> bool:
    """A Python (or NumPy) boolean."""
    if not isinstance(value, (bool, np.bool_)):
        raise ArgumentTypeError(f"`{name}` (={value!r}) must be True or False")
    return bool(value)


def check_optional_int(name: str, value: Any, lo: int, hi: int | None = None) -> int | None:
    """``None`` or a Python integer in ``[lo, hi]``."""
    return None if value is None else check_int(name, value, lo, hi)


def check_float(name: str, value: Any, lo: float | None = None, hi: float | None = None,
                *, lo_open: bool = False) -> float:
    """A concrete finite real number (not a bool) in range, returned as a Python float
    (host options: tolerances, durations, noise levels)."""
    if isinstance(value, (bool, np.bool_)) or is_tracer(value):
        raise ArgumentTypeError(f"`{name}` (={value!r}) must be a real number")
    return float(check_number(name, value, lo, hi, lo_open=lo_open))

