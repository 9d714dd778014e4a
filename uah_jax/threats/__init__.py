"""Ground threats: the motion model, Monte Carlo forecasts, no-fly zones, distance fields,
and the fields the cost consumes (static and gridded).

``uah_jax.threats.forecast`` is the forecast's package (``uah_jax/threats/forecast/``:
config → inputs → stages → result → api); the function is
:func:`uah_jax.forecast` (``uah_jax.threats.forecast.forecast``)."""

from uah_jax.threats._disc_field import DiscField, disc_field
from uah_jax.threats.diffusion import diffuse, diffusion_kernel
from uah_jax.threats.distance import distance_transform, distance_transform_full
from uah_jax.threats.field import StaticField, ThreatField, static_field
from uah_jax.threats.forecast.api import add_table, default_horizon, forecast_zones
from uah_jax.threats.forecast.config import ForecastConfig, ForecastParams
from uah_jax.threats.forecast.result import Forecast
from uah_jax.threats.grid_field import GridField
from uah_jax.threats.motion import (
    SPEED_MODELS,
    StepInfo,
    StepParams,
    ThreatState,
    initial_states,
    step,
    step_params,
)
from uah_jax.threats.polygons import (
    PolygonField,
    StackedField,
    add_zones,
    polygon_field,
    scenario_field,
    stack_fields,
)
from uah_jax.threats.slots import ThreatSlots, threat_slots
from uah_jax.threats.zones import hdr_threshold, no_fly_zones, zone_boundary

__all__ = [
    "StaticField", "ThreatField", "static_field",
    "SPEED_MODELS", "ThreatState", "StepParams", "StepInfo", "step", "step_params",
    "initial_states", "Forecast", "ForecastConfig", "ForecastParams", "forecast",
    "forecast_zones", "add_table",
    "default_horizon", "GridField", "DiscField", "disc_field", "ThreatSlots", "threat_slots",
    "diffusion_kernel", "diffuse", "hdr_threshold", "no_fly_zones", "zone_boundary",
    "distance_transform", "distance_transform_full",
    "PolygonField", "StackedField", "polygon_field", "stack_fields", "add_zones",
    "scenario_field",
]
