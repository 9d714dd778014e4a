"""Checks of the optimisers' own arguments (the box, the objective, ``init``); the
library-wide argument checks live in :mod:`uah_jax._checks` and are re-exported here."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from uah_jax._checks import (  # noqa: F401  (re-exported for the optimisers)
    ArgumentTypeError,
    as_keys,
    check_choice,
    check_int,
    check_number,
    is_tracer,
)

Array = jax.Array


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
