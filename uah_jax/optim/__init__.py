"""Bee-colony optimisers (ABC, CTS-ABC) as ``lax.scan`` over colony arrays, batched over
seeds, with optax gradient refinement (paper sec. 4, SPEC §6)."""

from uah_jax.optim import abc, colony, cts_abc, testfns
from uah_jax.optim.abc import ABCConfig
from uah_jax.optim.api import ALGORITHMS, Algorithm, Result, converged_at, solve, solve_many
from uah_jax.optim.colony import ColonyState, Info
from uah_jax.optim.cts_abc import CTSConfig
from uah_jax.optim.refine import RefineResult, refine

__all__ = [
    "ALGORITHMS",
    "ABCConfig",
    "Algorithm",
    "CTSConfig",
    "ColonyState",
    "Info",
    "RefineResult",
    "Result",
    "abc",
    "colony",
    "converged_at",
    "cts_abc",
    "refine",
    "solve",
    "solve_many",
    "testfns",
]
