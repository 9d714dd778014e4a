"""Path encoding and the path cost (paper sec. 3.3, eqs. 19–37)."""

from uah_jax.cost.problem import G_ACCEL, Problem, decode, make_problem, point_x, straight_line
from uah_jax.cost.terms import (
    CostTerms,
    cost_terms,
    path_cost,
    path_objective,
    path_points,
    smooth_cost_terms,
    smooth_path_cost,
    smooth_path_objective,
)

__all__ = [
    "G_ACCEL", "Problem", "decode", "make_problem", "CostTerms", "cost_terms", "path_cost",
    "path_points", "point_x", "smooth_cost_terms", "smooth_path_cost", "path_objective",
    "smooth_path_objective", "straight_line",
]
