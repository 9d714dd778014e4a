"""Ground threats: fields the cost consumes (and, with the forecast issue, motion and
Monte Carlo forecasts)."""

from uah_jax.threats.field import StaticField, ThreatField, static_field

__all__ = ["StaticField", "ThreatField", "static_field"]
