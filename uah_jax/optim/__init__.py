"""Bee-colony optimisers (ABC, CTS-ABC) as ``lax.scan`` over colony arrays, batched over
seeds, with optax gradient refinement (paper sec. 4, eqs. 38-49; docs/model.md,
optimisers).

Modules: :mod:`~uah_jax.optim.colony` (the shared colony state and phases),
:mod:`~uah_jax.optim.abc`, :mod:`~uah_jax.optim.cts_abc` (one algorithm each),
``_refine`` (optax refinement, re-exported as :func:`refine`),
:mod:`~uah_jax.optim.registry` (name -> entry) and :mod:`~uah_jax.optim.api`
(:func:`solve`, :func:`solve_many`).
"""

from uah_jax.optim import abc, colony, cts_abc, registry
from uah_jax.optim._refine import (
    RefineResult,
    default_optimizer,
    refine,
    refine_core,
    temperatures,
)
from uah_jax.optim.abc import ABCConfig, ABCParams
from uah_jax.optim.api import Result, converged_at, map_seeds, solve, solve_many
from uah_jax.optim.colony import ColonyState, Info, n_iter_for, uniform_init
from uah_jax.optim.cts_abc import VARIANTS, CTSConfig, CTSParams
from uah_jax.optim.registry import ALGORITHMS, Algorithm

__all__ = [
    "ALGORITHMS",
    "ABCConfig",
    "ABCParams",
    "Algorithm",
    "CTSConfig",
    "CTSParams",
    "ColonyState",
    "Info",
    "RefineResult",
    "Result",
    "VARIANTS",
    "abc",
    "colony",
    "converged_at",
    "cts_abc",
    "default_optimizer",
    "n_iter_for",
    "refine",
    "refine_core",
    "registry",
    "solve",
    "solve_many",
    "map_seeds",
    "temperatures",
    "uniform_init",
]
