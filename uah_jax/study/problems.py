"""The problems a study runs, by name: path planning on the maps and classic test functions.

* ``map1``, ``map2``: the presets with static threats (``n_waypoints`` free waypoints,
  E = [y_1..y_n, z_1..z_n], eq. 1), exact cost (eq. 19);
* ``map1-forecast``, ``map2-forecast``: the same with the exact forecast field of
  ``forecast(jax.random.key(0), scenario)`` (docs/model.md §4);
* any scenario ``.json`` path (static threats), e.g. one built on a real DEM;
* ``sphere``, ``rosenbrock``, ``rastrigin``, ``griewank``, ``ackley``: ``dim``-dimensional
  (default 30), **shifted** optima by default (:func:`uah_jax.testfns.default_shift`),
  since the printed CTS-ABC is biased toward the origin (docs/model.md §6.3).

A :class:`StudyProblem` carries the objective in the optimisers' ``(x, data)`` order, its
box and data, the smooth surrogate where one exists, and for paths the
:class:`~uah_jax.Problem` so plans can be assessed (:func:`uah_jax.assess`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

__all__ = ["StudyProblem", "get_problem", "MAP_PROBLEMS", "FUNCTION_PROBLEMS",
           "DEFAULT_PROBLEMS", "best_known"]

MAP_PROBLEMS = ("map1", "map2", "map1-forecast", "map2-forecast")
FUNCTION_PROBLEMS = ("sphere", "rosenbrock", "rastrigin", "griewank", "ackley")
#: The default study: five functions and four map problems.
DEFAULT_PROBLEMS = FUNCTION_PROBLEMS + MAP_PROBLEMS

#: Where ``benchmarks/best_known.py`` stores the best-known J of each map problem.
BEST_KNOWN_DIR = Path(__file__).resolve().parents[2] / "benchmarks" / "best_known"


class StudyProblem(NamedTuple):
    """One problem of a study.

    Attributes:
        name: its name in tables and file names.
        objective: ``objective(x [D], data) -> []`` (module-level: a static jit argument).
        lower, upper: ``[D]`` box.
        data: the objective's traced data (a :class:`~uah_jax.Problem`, or for a test
            function a :class:`uah_jax.testfns.Indexed`: which function, and its shift).
        smooth: ``smooth(x, data, temperature)`` surrogate for ``+refine`` entries, or
            ``None`` (refinement then descends the objective itself).
        problem: the path :class:`~uah_jax.Problem` (``None`` for test functions).
        scenario: the :class:`~uah_jax.Scenario` (``None`` for test functions).
        optimum: the known optimal value (0 for the shifted test functions), or
            ``None``.
    """

    name: str
    objective: Callable
    lower: Any
    upper: Any
    data: Any
    smooth: Callable | None
    problem: Any = None
    scenario: Any = None
    optimum: float | None = None

    @property
    def is_path(self) -> bool:
        return self.problem is not None


def get_problem(name: str, *, n_waypoints: int = 20, dim: int = 30,
                shifted: bool = True) -> StudyProblem:
    """The problem called ``name`` (see the module docstring).

    Args:
        name: a map problem, a test function, or a scenario ``.json`` path.
        n_waypoints: n for the path problems.
        dim: D for the test functions.
        shifted: shift the test functions' optima away from the origin.

    Raises:
        ValueError: an unknown name (the message lists the known ones), or a bad size.
    """
    import jax
    import jax.numpy as jnp

    from uah_jax import scenarios, testfns
    from uah_jax._checks import check_int
    from uah_jax.cost.problem import make_problem
    from uah_jax.cost.terms import path_objective, smooth_path_objective
    from uah_jax.scenario import Scenario
    from uah_jax.threats.forecast.api import forecast

    if name in FUNCTION_PROBLEMS:
        check_int("dim", dim, 2)
        lo, hi = testfns.box(name, dim)
        shift = testfns.default_shift(name, dim) if shifted else (
            jnp.ones(dim) if name == "rosenbrock" else jnp.zeros(dim))
        # one objective for all five (the function's index is data): each optimiser
        # compiles once for the five functions
        return StudyProblem(name, testfns.indexed, lo, hi, testfns.as_indexed(name, shift),
                            None, optimum=0.0)
    if name in MAP_PROBLEMS or name.endswith(".json"):
        base = name.removesuffix("-forecast")
        if base in scenarios.PRESETS:
            scenario = scenarios.get(base)
        elif name.endswith(".json"):
            if not os.path.exists(name):
                raise ValueError(f"problem file {name!r} not found")
            scenario = Scenario.from_json(name)
        else:  # pragma: no cover - MAP_PROBLEMS only holds preset bases
            raise ValueError(f"unknown map {base!r}")
        field = None
        if name.endswith("-forecast"):
            field = forecast(jax.random.key(0), scenario).field()
        problem = make_problem(scenario, field=field, n_waypoints=n_waypoints)
        label = Path(name).stem if name.endswith(".json") else name
        return StudyProblem(label, path_objective, problem.lower, problem.upper,
                            problem, smooth_path_objective, problem, scenario)
    known = list(DEFAULT_PROBLEMS) + ["<scenario>.json"]
    raise ValueError(f"unknown problem {name!r}; known: {known}")


def best_known(name: str, directory: Path | None = None) -> float | None:
    """The stored best-known J of a map problem (``benchmarks/best_known/<name>.json``,
    written by ``benchmarks/best_known.py``), or ``None`` when none is stored."""
    path = Path(directory or BEST_KNOWN_DIR) / f"{name}.json"
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    for key in ("best_J", "best_j", "J", "best"):
        if key in data:
            return float(data[key])
    return None
