"""Monte Carlo ground-threat forecast → occupancy → diffusion → no-fly zones → distances.

The pipeline of the paper's Fig. 8 and Fig. 10 (sec. 3.2; ``docs/model.md`` §4), laid
out in the order the data flows:

* :mod:`~uah_jax.threats.forecast.config`: the options, split by where they act
  (:class:`ForecastConfig` shapes the compiled programs, :class:`ForecastParams` reach
  them as data, :class:`HostOptions` are read on the host; :func:`split_options`);
* :mod:`~uah_jax.threats.forecast.inputs`: what the host prepares for the programs
  (:func:`forecast_inputs`: states, step parameters, slots, kernels);
* :mod:`~uah_jax.threats.forecast.stages`: the jit-able stages, **simulate** (the motion
  model of :mod:`uah_jax.threats.motion`, ``particles`` copies per threat), **crops**
  and **occupancy** (at every slice, the fraction of a threat's particles nearest each
  node; sums to 1), **diffuse** (eqs. 17–18, :mod:`uah_jax.threats.diffusion`),
  **zones** (the highest-density region holding ``coverage`` of the mass,
  :mod:`uah_jax.threats.zones`), **distance** (km from every node of the map to the
  nearest zone node, and that node's terrain height) packed for the cost as a
  :class:`~uah_jax.threats.grid_field.GridField`;
* :mod:`~uah_jax.threats.forecast.result`: :class:`Forecast` and its queries;
* :mod:`~uah_jax.threats.forecast.api`: :func:`forecast`, :func:`forecast_zones`,
  :func:`add_table`.

**Crops.** A threat's particle cloud at one slice covers a bounded window (with the
default ``speed_model="recover"`` and Table 3's threats, at most ~45 km across on Map 1
and ~75 km on Map 2 over their default horizons), so the occupancy, diffusion and zone
stages work on a ``crop_cells × crop_cells`` window of the grid placed on the cloud (the
rest of the grid is exactly 0); only the distance field covers the whole map. Unless
given, the crops and distance rows are sized from the threats' speeds, the horizon and
the kernel (:func:`uah_jax.defaults_for`, ``docs/model.md`` §11: 83 and 63 cells on Map 1).
So are the slice ``dt_h``, ``sigma`` and the grid: on a fine DEM the forecast runs on
every f-th terrain node (``grid_cell_km``, :func:`forecast_grid`). If a cloud
plus the kernel does not fit its crop, the particles outside are moved to the crop's
border (``Forecast.fits`` is ``False`` there and :func:`forecast` warns): raise
``crop_cells``. The dense ``[K, S, H, W]`` arrays (``prob``, ``zones``, ``occupancy``,
``distance``, ``near_height``) are properties computed on demand.

**Diffusion width.** With ``sigma_growth="sqrt"`` (default) slice s is diffused with
``sigma_t = sigma · min(sqrt((t_s - t0) / 1 h), 1)`` (no diffusion at ``t0``: the zone
is then the observed cells, and a stationary threat's distance field agrees with its
static field to within a cell); ``"none"`` uses ``sigma`` at every slice (eq. 17 as
printed). All kernels share one static size set by ``max_sigma``.

Shapes depend only on the grid, the number of threats (or ``pad_to``), the
:class:`ForecastConfig` (``particles``, ``crop_cells``, ``distance_rows``, ...), the
kernel size and the number of slices ``S = ceil(horizon_h / dt_h) + 1``: repeated
forecasts with the same configuration reuse one compiled program, whatever ``t0``,
``states`` and the :class:`ForecastParams` numbers (``coverage``, ``sigma``, ...) are.

The function :func:`forecast` is also :func:`uah_jax.forecast`; ``uah_jax.threats.forecast``
is this package (a module, never hidden by a function of the same name).
"""

from uah_jax.threats.forecast.api import (
    add_table,
    default_horizon,
    forecast,
    forecast_zones,
    refresh_zones,
)
from uah_jax.threats.forecast.config import (
    OPTION_NAMES,
    ForecastConfig,
    ForecastOptions,
    ForecastParams,
    HostOptions,
    split_options,
)
from uah_jax.threats.forecast.inputs import (
    WORLD_OPTIONS,
    ForecastInputs,
    PreparedForecast,
    forecast_grid,
    forecast_inputs,
    forecast_inputs_at,
    prepare_forecast,
    resolve_options,
)
from uah_jax.threats.forecast.result import Forecast
from uah_jax.threats.forecast.stages import (
    crop_origins,
    occupancy_crops,
    simulate,
    table_stage,
    zones_stage,
)

__all__ = ["forecast", "forecast_zones", "refresh_zones", "add_table", "default_horizon",
           "PreparedForecast", "prepare_forecast", "forecast_inputs_at", "forecast_grid",
           "resolve_options", "WORLD_OPTIONS",
           "ForecastConfig", "ForecastParams", "HostOptions", "ForecastOptions",
           "split_options", "OPTION_NAMES", "ForecastInputs", "forecast_inputs", "Forecast",
           "simulate", "crop_origins", "occupancy_crops", "zones_stage", "table_stage"]
