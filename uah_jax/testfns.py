"""Classic optimisation test functions ``[D] -> []``, optionally shifted (tests, benchmarks).

Each takes ``(x, shift=None)``: the shift is passed as the optimisers' ``data`` argument,
so a new shift reuses the compiled program. With a shift the optimum sits at ``x =
shift`` (value 0); without, at the usual place (ones for Rosenbrock, 0 otherwise).
:data:`BOXES` gives the usual search box and :func:`default_shift` an optimum away from
the origin and off the box centre.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

Array = jax.Array


def _z(x: Array, shift: Array | None) -> Array:
    return x if shift is None else x - shift


def sphere(x: Array, shift: Array | None = None) -> Array:
    """``sum z^2``."""
    z = _z(x, shift)
    return jnp.sum(z * z)


def rosenbrock(x: Array, shift: Array | None = None) -> Array:
    """``sum 100 (y_{i+1} - y_i^2)^2 + (1 - y_i)^2`` with ``y = x - shift + 1``."""
    y = x if shift is None else x - shift + 1.0
    return jnp.sum(100.0 * (y[1:] - y[:-1] ** 2) ** 2 + (1.0 - y[:-1]) ** 2)


def rastrigin(x: Array, shift: Array | None = None) -> Array:
    """``10 D + sum z^2 - 10 cos(2 pi z)``."""
    z = _z(x, shift)
    return 10.0 * z.shape[0] + jnp.sum(z * z - 10.0 * jnp.cos(2.0 * jnp.pi * z))


def griewank(x: Array, shift: Array | None = None) -> Array:
    """``1 + sum z^2 / 4000 - prod cos(z_i / sqrt(i))``."""
    z = _z(x, shift)
    i = jnp.arange(1, z.shape[0] + 1, dtype=z.dtype)
    return 1.0 + jnp.sum(z * z) / 4000.0 - jnp.prod(jnp.cos(z / jnp.sqrt(i)))


def ackley(x: Array, shift: Array | None = None) -> Array:
    """``-20 exp(-0.2 sqrt(mean z^2)) - exp(mean cos(2 pi z)) + 20 + e``."""
    z = _z(x, shift)
    r = jnp.sqrt(jnp.mean(z * z) + 1e-30)
    return (-20.0 * jnp.exp(-0.2 * r) - jnp.exp(jnp.mean(jnp.cos(2.0 * jnp.pi * z)))
            + 20.0 + jnp.e)


FUNCTIONS = {
    "sphere": sphere,
    "rosenbrock": rosenbrock,
    "rastrigin": rastrigin,
    "griewank": griewank,
    "ackley": ackley,
}



class Indexed(NamedTuple):
    """The data of :func:`indexed`: which function (its position in :data:`FUNCTIONS`) and
    its shift. Both are traced, so one compiled program serves every function."""

    index: Array  # int32 [], position in FUNCTIONS
    shift: Array  # [D]


_BRANCHES = tuple(FUNCTIONS.values())


def indexed(x: Array, data: Indexed) -> Array:
    """The function ``data.index`` of :data:`FUNCTIONS` at ``x`` shifted by ``data.shift``
    (``lax.switch``; the index is unbatched under ``vmap`` over candidates and seeds, so
    only the chosen function runs). A study runs all five functions with one compiled
    program per optimiser this way instead of five."""
    return jax.lax.switch(data.index, _BRANCHES, x, data.shift)


def as_indexed(name: str, shift: Array) -> Indexed:
    """:class:`Indexed` data for the function called ``name`` with ``shift``."""
    if name not in FUNCTIONS:
        raise ValueError(f"unknown test function {name!r}; known: {list(FUNCTIONS)}")
    return Indexed(jnp.asarray(list(FUNCTIONS).index(name), jnp.int32), jnp.asarray(shift))


# Usual symmetric boxes [-b, b].
BOXES = {
    "sphere": 100.0,
    "rosenbrock": 30.0,
    "rastrigin": 5.12,
    "griewank": 600.0,
    "ackley": 32.0,
}


def box(name: str, dim: int, dtype=jnp.float32) -> tuple[Array, Array]:
    """``(lower, upper)`` ``[dim]`` of the usual box of function ``name``."""
    b = BOXES[name]
    return -b * jnp.ones(dim, dtype), b * jnp.ones(dim, dtype)


def default_shift(name: str, dim: int, dtype=jnp.float32) -> Array:
    """A shift ``[dim]`` in ``[0.3 b, 0.5 b]`` (``b`` the box half-width): away from the
    origin, off the box centre, not on a diagonal."""
    b = BOXES[name]
    j = jnp.arange(dim, dtype=dtype)
    return b * (0.3 + 0.1 * jnp.mod(j, 3.0))
