"""The replanning driver (the paper's Fig. 2): fly a mission, record it, score it.

:func:`fly` runs the predict–plan–warn–replan loop — ``flight(...).init(key, world_key)``
then ``step(key, state) -> (state, info)`` per control step, over an immutable
:class:`FlightState` — and returns a :class:`Mission` record (Tables 5–6 via
:meth:`Mission.table`, ``save``/``load``);
:func:`evaluate_plans` scores fixed plans over many true worlds;
:func:`compare_strategies` puts the four strategies side by side;
:func:`fly_many` flies one strategy in many worlds at once and :func:`paired_comparison`
compares strategies flown in the same worlds (Wilcoxon signed-rank, Holm).
"""

from uah_jax.mission._exposure import Exposure, exposure
from uah_jax.mission.driver import (
    STRATEGIES,
    WARNINGS,
    Flight,
    FlightConfig,
    FlightInfo,
    FlightState,
    Planner,
    PlanOutcome,
    Polyline,
    default_forecast_options,
    exposure_of,
    flight,
    fly,
    optim_planner,
    polyline,
    recommended_planner,
)
from uah_jax.mission.evaluate import compare_strategies, evaluate_plans, world_keys
from uah_jax.mission.many import (
    PICTURE_MEMORY_BYTES,
    WORLD_METRICS,
    ManyMissions,
    WorldComparison,
    compare_worlds,
    fly_many,
)
from uah_jax.mission.paired import (
    DEFAULT_METRICS,
    DEFAULT_TIE_TOL,
    PairedComparison,
    SignedRank,
    paired_comparison,
    signed_rank_test,
)
from uah_jax.mission.record import Mission, PlanRecord, plan_label
from uah_jax.mission.world import TRUTHS, Truth, truth_of

__all__ = [
    "fly", "flight", "Flight", "FlightConfig", "FlightState", "FlightInfo", "STRATEGIES",
    "WARNINGS", "PlanOutcome", "Planner", "optim_planner", "recommended_planner",
    "Polyline", "polyline",
    "default_forecast_options",
    "exposure_of", "evaluate_plans", "compare_strategies", "world_keys", "Exposure",
    "exposure", "Mission", "PlanRecord", "plan_label",
    "fly_many", "ManyMissions", "compare_worlds", "WorldComparison", "WORLD_METRICS",
    "PICTURE_MEMORY_BYTES",
    "paired_comparison", "PairedComparison", "signed_rank_test", "SignedRank",
    "DEFAULT_METRICS", "DEFAULT_TIE_TOL", "Truth", "TRUTHS", "truth_of",
]
