"""Pictures of scenarios, paths and threat forecasts (matplotlib; NumPy in, figures out).

:func:`plot_scenario` draws a scenario with paths and their altitude profiles;
:func:`plot_diffusion_sequence`, :func:`plot_zone_boundaries` and
:func:`plot_particle_tracks` draw a threat forecast (the paper's Figs. 19–20),
:func:`plot_distance_fields` its distance fields, :func:`plot_forecast_sweep` a sweep of
its options, and
:func:`forecast_figures` writes those three as PNGs. The functions only draw what they are
given; matplotlib itself is imported on the first drawing call, not by ``import uah_jax``.
Colours and layouts are shared (``THREAT_COLOURS``, :func:`finish_map_axes`); every map
of a georeferenced scenario gets the exact WGS84 lat/lon graticule of
:func:`geo_graticule` (call it again after zooming an axes), and a scenario without
``geo`` gets nothing of it.
:func:`compact_figures` makes a Jupyter notebook store its figures as palette PNGs.
"""

from uah_jax.plot.forecast import (
    forecast_figures,
    plot_diffusion_sequence,
    plot_distance_fields,
    plot_forecast_sweep,
    plot_particle_tracks,
    plot_zone_boundaries,
)
from uah_jax.plot.graticule import geo_graticule
from uah_jax.plot.notebook import compact_figures
from uah_jax.plot.scenario import plot_scenario
from uah_jax.plot.style import THREAT_COLOURS, finish_map_axes

__all__ = ["plot_scenario", "plot_diffusion_sequence", "plot_zone_boundaries",
           "plot_particle_tracks", "plot_distance_fields", "plot_forecast_sweep",
           "forecast_figures", "compact_figures", "THREAT_COLOURS", "finish_map_axes",
           "geo_graticule"]
