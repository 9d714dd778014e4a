"""Planning on top of the paper's optimisers: the recommended planner and ``assess``.

``assess`` says whether a path is safe and flyable along the whole flown path;
``lift_path`` repairs one that dips below the terrain between sample points;
``encodings`` are search spaces that decode to the paper's path E (eq. 1);
``plan_path`` / ``plan_paths`` are the recommended planner (see ``docs/model.md``,
"Planner extensions").
"""

from uah_jax.plan._assess import Assessment, assess, assess_many
from uah_jax.plan.encodings import (
    ALTITUDES,
    Encoded,
    Encoding,
    decode_theta,
    encode,
    encoded_objective,
    smooth_encoded_objective,
    straight_e,
)
from uah_jax.plan.lift import lift_path
from uah_jax.plan.planner import PlanConfig, PlanResult, plan_path, plan_paths

__all__ = [
    "Assessment", "assess", "assess_many", "ALTITUDES", "Encoded", "Encoding",
    "decode_theta", "encode", "encoded_objective", "smooth_encoded_objective", "straight_e",
    "PlanConfig", "PlanResult", "plan_path", "plan_paths", "lift_path",
]
