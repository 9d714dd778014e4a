"""Path encoding and the path cost (paper sec. 3.3, eqs. 19–37)."""

from uah_jax.cost.problem import (
    G_ACCEL,
    PLANES,
    PathSamples,
    Problem,
    decode,
    frame_xy,
    make_problem,
    path_to_e,
    point_heights,
    point_x,
    resolve_planes,
    sample_path,
    straight_line,
    waypoint_xy,
)
from uah_jax.cost.terms import (
    CostTerms,
    cost_terms,
    path_cost,
    path_objective,
    path_points,
    smooth_cost_terms,
    smooth_path_cost,
    smooth_path_objective,
    total_cost,
    yaw_pitch_margins,
)

__all__ = [
    "G_ACCEL", "Problem", "decode", "make_problem", "CostTerms", "cost_terms", "path_cost",
    "path_points", "point_x", "smooth_cost_terms", "smooth_path_cost", "path_objective",
    "smooth_path_objective", "straight_line", "PathSamples", "sample_path", "total_cost",
    "yaw_pitch_margins", "PLANES", "path_to_e", "resolve_planes", "waypoint_xy", "frame_xy",
    "point_heights",
]
