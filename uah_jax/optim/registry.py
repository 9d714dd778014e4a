"""The optimiser registry: name -> algorithm entry (run function, config and params classes).

Each :class:`Algorithm` names the module-level ``run`` of its colony (``abc.run`` or
``cts_abc.run``), its static config class (a frozen dataclass that validates itself)
and its numeric params class (a NamedTuple of traced numbers), plus any config fields
the entry fixes (``variant``) and whether gradient refinement follows. The options
:func:`~uah_jax.optim.solve` accepts for an entry are derived from those classes' fields,
so a new config field is accepted without touching a hand-kept list, and a misspelt
option or value raises naming the argument and the accepted ones.

Benchmarks and tests loop over :data:`ALGORITHMS` (optax ``contrib/_common_test.py``,
evosax's strategy registry).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any

from uah_jax.optim import abc, cts_abc

__all__ = ["Algorithm", "ALGORITHMS", "COMMON_OPTIONS", "REFINE_OPTIONS", "get"]

#: Options every entry accepts (besides its config and params fields): the evaluation
#: budget, the tolerances of ``converged_at`` and the initial-colony hook.
COMMON_OPTIONS = ("max_evals", "rtol", "atol", "init")
#: Options of the ``+refine`` entries.
REFINE_OPTIONS = ("smooth", "refine_steps", "refine_lr", "temperature", "optimizer")


@dataclasses.dataclass(frozen=True)
class Algorithm:
    """A registry entry.

    Attributes:
        name: the registry key, e.g. ``"cts-abc-anchored+refine"``.
        run: ``run(key, objective, lower, upper, data, config, params, budget, init)``
            -> ``(ColonyState, Info)`` (``abc.run`` or ``cts_abc.run``).
        config: the static config class (frozen dataclass, validates in
            ``__post_init__``).
        params: the numeric params class (NamedTuple with a ``checked(dtype)`` method).
        fixed: ``(field, value)`` pairs of config fields this entry fixes (not user
            options), e.g. ``(("variant", "anchored"),)``.
        refine: whether optax refinement follows the colony.
    """

    name: str
    run: Callable
    config: type
    params: type
    fixed: tuple[tuple[str, Any], ...] = ()
    refine: bool = False

    @property
    def variant(self) -> str | None:
        """The CTS-ABC reading this entry fixes (``None`` for canonical ABC)."""
        return dict(self.fixed).get("variant")

    @property
    def config_options(self) -> tuple[str, ...]:
        fixed = dict(self.fixed)
        return tuple(f.name for f in dataclasses.fields(self.config) if f.name not in fixed)

    @property
    def param_options(self) -> tuple[str, ...]:
        # an entry that fixes the reading does not take CTSParams.anchored from the user
        hidden = ("anchored",) if self.variant is not None else ()
        return tuple(f for f in self.params._fields if f not in hidden)

    def shared(self, config: Any, params: Any) -> tuple[Any, Any]:
        """``(config, params)`` with the fixed reading moved into the traced params
        (:func:`~uah_jax.optim.cts_abc.share_readings`), so ``cts-abc`` and
        ``cts-abc-anchored`` (with the same sizes) run one compiled program; other
        entries unchanged."""
        if self.variant is None:
            return config, params
        return cts_abc.share_readings(config, params)

    @property
    def options(self) -> tuple[str, ...]:
        """Every keyword :func:`~uah_jax.optim.solve` accepts for this entry."""
        return (self.config_options + self.param_options + COMMON_OPTIONS
                + (REFINE_OPTIONS if self.refine else ()))


def _entries():
    abc_e = dict(run=abc.run, config=abc.ABCConfig, params=abc.ABCParams)
    cts_e = dict(run=cts_abc.run, config=cts_abc.CTSConfig, params=cts_abc.CTSParams)
    base = (
        ("abc", abc_e, ()),
        ("cts-abc", cts_e, (("variant", "paper"),)),
        ("cts-abc-anchored", cts_e, (("variant", "anchored"),)),
    )
    for refine in (False, True):
        for name, entry, fixed in base:
            full = name + ("+refine" if refine else "")
            yield full, Algorithm(full, fixed=fixed, refine=refine, **entry)


#: name -> :class:`Algorithm`: ``abc``, ``cts-abc`` (the paper's printed equations),
#: ``cts-abc-anchored``, and each with ``+refine``.
ALGORITHMS: Mapping[str, Algorithm] = MappingProxyType(dict(_entries()))


def get(name: str) -> Algorithm:
    """The entry called ``name``; a ``ValueError`` lists the registered names."""
    if not isinstance(name, str) or name not in ALGORITHMS:
        raise ValueError(f"`name` (={name!r}) must be one of {sorted(ALGORITHMS)}")
    return ALGORITHMS[name]
