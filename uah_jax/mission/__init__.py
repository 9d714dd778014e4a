"""The replanning driver (the paper's Fig. 2): fly a mission, record it, score it.

:func:`fly` runs the predict–plan–warn–replan loop — ``flight(...).init(key, world_key)``
then ``step(key, state) -> (state, info)`` per control step, over an immutable
:class:`FlightState` — and returns a :class:`Mission` record (Tables 5–6 via
:meth:`Mission.table`, ``save``/``load``);
:func:`evaluate_plans` scores fixed plans over many true worlds;
:func:`compare_strategies` puts the four strategies side by side.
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
from uah_jax.mission.record import Mission, PlanRecord, plan_label

__all__ = [
    "fly", "flight", "Flight", "FlightConfig", "FlightState", "FlightInfo", "STRATEGIES",
    "WARNINGS", "PlanOutcome", "Planner", "optim_planner", "recommended_planner",
    "Polyline", "polyline",
    "default_forecast_options",
    "exposure_of", "evaluate_plans", "compare_strategies", "world_keys", "Exposure",
    "exposure", "Mission", "PlanRecord", "plan_label",
]
