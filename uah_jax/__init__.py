"""uah_jax: ground-threat-prediction path planning for an unmanned autonomous helicopter."""

from uah_jax import geo, mission, optim, plot, scenarios, study, testfns
from uah_jax._cache import enable_compilation_cache
from uah_jax.cost import (
    PLANES,
    CostTerms,
    Problem,
    cost_terms,
    decode,
    make_problem,
    path_cost,
    path_objective,
    path_to_e,
    smooth_cost_terms,
    smooth_path_cost,
    smooth_path_objective,
    straight_line,
)
from uah_jax.defaults import WorldDefaults, defaults_for
from uah_jax.geo import Geo, export
from uah_jax.mission import Mission, evaluate_plans, fly
from uah_jax.plan import Assessment, PlanResult, assess, assess_many, plan_path, plan_paths
from uah_jax.scenario import (
    CostParams,
    MotionParams,
    MotionTable,
    NoFlyZone,
    Scenario,
    TerrainSpec,
    Threat,
    UAHParams,
)
from uah_jax.terrain import Terrain
from uah_jax.threats import (
    DiscField,
    Forecast,
    GridField,
    PolygonField,
    StackedField,
    StaticField,
    ThreatField,
    scenario_field,
    static_field,
)
from uah_jax.threats.forecast import forecast

__version__ = "0.1.0"

__all__ = [
    "optim", "plot", "scenarios", "study", "testfns", "Scenario", "Threat", "UAHParams",
    "CostParams", "MotionParams",
    "MotionTable", "TerrainSpec", "Terrain", "StaticField", "ThreatField", "static_field",
    "forecast", "Forecast", "GridField", "DiscField",
    "Problem", "make_problem", "decode", "CostTerms", "cost_terms", "path_cost",
    "smooth_cost_terms", "smooth_path_cost", "path_objective", "smooth_path_objective",
    "straight_line",
    "Assessment", "assess", "assess_many", "PlanResult", "plan_path", "plan_paths",
    "mission", "fly", "Mission", "evaluate_plans",
    "geo", "Geo", "export", "NoFlyZone", "PolygonField", "StackedField", "scenario_field",
    "enable_compilation_cache", "defaults_for", "WorldDefaults", "PLANES", "path_to_e",
]
