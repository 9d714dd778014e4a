"""The forecast's entry points: :func:`forecast` (the whole pipeline),
:func:`forecast_zones` (without the distance table) and :func:`add_table` (the table of
zones forecast earlier)."""

from __future__ import annotations

import math
import warnings

import jax
import jax.numpy as jnp

from uah_jax._checks import check_bool, check_float, is_tracer
from uah_jax.scenario import Scenario
from uah_jax.threats.forecast.config import ForecastConfig
from uah_jax.threats.forecast.inputs import (
    ForecastInputs,
    PreparedForecast,
    default_horizon,
    forecast_grid,
    forecast_inputs,
    forecast_inputs_at,
)
from uah_jax.threats.forecast.result import Forecast
from uah_jax.threats.forecast.stages import table_stage, zones_program
from uah_jax.threats.motion import ThreatState

__all__ = ["forecast", "forecast_zones", "refresh_zones", "add_table", "default_horizon"]


def forecast(key, scenario: Scenario, t0: float = 0.0, horizon_h: float | None = None, *,
             states: ThreatState | None = None, **options) -> Forecast:
    """Monte Carlo forecast of the scenario's ground threats (sec. 3.2; ``docs/model.md``).

    Args:
        key: a typed PRNG key (``jax.random.key``).
        scenario: the :class:`~uah_jax.Scenario` (terrain, threats, Table 3 parameters).
        t0: time (h) of the observed states (slice 0); reaches the program as data.
        horizon_h: forecast length, h; default :func:`default_horizon` (1.5 × the
            straight S→T flight time). With ``dt_h`` it sets the number of slices
            ``S = ceil(horizon_h / dt_h) + 1`` (a shape).
        states: observed current states (a :class:`~uah_jax.threats.motion.ThreatState`
            with ``[K]`` arrays, e.g. from the replanning driver); default the
            scenario's initial threats. Types, intentions and radii come from the
            scenario. They reach the program as data.
        **options: any field of :class:`~uah_jax.threats.forecast.config.ForecastConfig`
            (what shapes the program: ``particles=512``, ``crop_cells=64``,
            ``distance_rows=48``, ``normalize_kernel``, ``field_dtype``),
            :class:`~uah_jax.threats.forecast.config.HostOptions` (read on the host:
            ``dt_h=1/30``, ``sigma_growth="sqrt"``, ``speed_model="recover"``,
            ``max_sigma``, ``pad_to``, ``check``, ...) or
            :class:`~uah_jax.threats.forecast.config.ForecastParams` (traced numbers:
            ``coverage=0.95``, ``sigma=2.0``, ``mu=0.0``, ``flat_deg=0.5``,
            ``lookahead_cells=1.0``, ``obs_sigma_km=0.0``). Changing only the last
            (and ``t0``, ``states``) reuses the compiled program; to sweep ``sigma``,
            fix ``max_sigma``.

    Returns:
        A :class:`~uah_jax.threats.forecast.result.Forecast`; ``forecast.field()`` is
        the cost's threat field.

    Raises:
        ValueError: unknown or invalid options, a bad ``t0``/``horizon_h``, or
            ``states`` of the wrong shape or outside the map.

    Examples:
        >>> import jax, jax.numpy as jnp, uah_jax
        >>> sc = uah_jax.scenarios.map1()
        >>> fc = uah_jax.forecast(jax.random.key(0), sc, particles=64)
        >>> problem = uah_jax.make_problem(sc, field=fc.field())
        >>> taus = jax.vmap(lambda c: uah_jax.forecast(
        ...     jax.random.key(0), sc, coverage=c, particles=64).tau)(jnp.array([0.8, 0.9]))
    """
    return _run(key, scenario, t0, horizon_h, states, options, table=True, live_h=None)


def forecast_zones(key, scenario: Scenario, t0: float = 0.0, horizon_h: float | None = None,
                   *, states: ThreatState | None = None, live_h=None, **options) -> Forecast:
    """:func:`forecast` without its distance table: stages 1–4 only (simulate →
    occupancy → diffusion → zones), the same zones as :func:`forecast` with the same
    arguments.

    The distance table is most of a forecast's time (``docs/model.md`` §4.6); the zones
    alone answer point queries (:meth:`Forecast.distance_at
    <uah_jax.threats.forecast.result.Forecast.distance_at>`), which is all the
    replanning driver's collision warning needs. ``table`` and ``exact`` are ``None``;
    :func:`add_table` computes them when a plan needs the cost's field.

    Args:
        live_h: compute only the slices up to ``t0 + live_h`` (h; may be traced); the
            later slices keep the shapes but are empty (zero probability, no zone,
            particles held at their last computed state) and are not computed. The
            computed slices equal the full forecast's bit for bit (same key, same
            compiled program). ``None``: every slice. The replanning driver checks the
            rest of a plan this way, with ``live_h`` just past the plan's arrival.
        others: as :func:`forecast`.

    Raises: as :func:`forecast`, and ``ValueError`` for a negative or non-finite
    ``live_h``.
    """
    if live_h is not None and not is_tracer(live_h):
        check_float("live_h", live_h, 0.0)
    return _run(key, scenario, t0, horizon_h, states, options, table=False, live_h=live_h)


def add_table(fc: Forecast, scenario: Scenario, *, distance_rows: int | None = None,
              field_dtype: str = "float32", check: bool = True,
              grid_cell_km: float | None = None) -> Forecast:
    """The forecast ``fc`` (from :func:`forecast_zones`) with its distance table and
    ``exact`` flags (``docs/model.md`` §4.5–4.6); give the ``distance_rows``,
    ``field_dtype`` and ``grid_cell_km`` the zones were forecast with (``None``: 3/4 of
    the crop, as the derived default, and the forecast's own grid, read from
    ``fc.cell_km``).
    """
    crop = fc.zone_crop.shape[-1]
    rows = int(math.ceil(0.75 * crop)) if distance_rows is None else int(distance_rows)
    cfg = ForecastConfig(distance_rows=min(rows, crop), crop_cells=crop,
                         field_dtype=field_dtype)
    check_bool("check", check)
    if grid_cell_km is None and not is_tracer(fc.cell_km):
        grid_cell_km = float(fc.cell_km)
    table, exact = table_stage(fc.zone_crop, fc.origin, forecast_grid(scenario, grid_cell_km),
                               rows=cfg.distance_rows, field_dtype=cfg.field_dtype)
    out = fc._replace(table=table, exact=exact)
    if check and not any(is_tracer(leaf) for leaf in jax.tree.leaves(out)):
        _warn(out, fits=False, exact=True, stacklevel=3)
    return out


def _n_live(live_h, n_slices: int, dt_h: float):
    """The number of slices ``forecast_zones`` computes (an int32 array)."""
    if live_h is None:
        return jnp.int32(n_slices)
    if is_tracer(live_h):
        return jnp.clip(jnp.ceil(jnp.asarray(live_h, jnp.float32) / dt_h - 1e-6)
                        .astype(jnp.int32) + 1, 1, n_slices)
    return jnp.int32(min(n_slices, int(math.ceil(live_h / dt_h - 1e-9)) + 1))


def refresh_zones(key, prepared: PreparedForecast, t0=0.0, states: ThreatState | None = None,
                  *, live_h=None, near=None) -> Forecast:
    """:func:`forecast_zones` from inputs prepared once (:func:`~uah_jax.threats.forecast.
    inputs.prepare_forecast`): the same zones, bit for bit, as ``forecast_zones(key,
    scenario, t0, horizon_h, states=states, live_h=live_h, **options)`` with the
    preparation's scenario, horizon and options, without validating and rebuilding the
    slots, step parameters and kernels at every call (the replanning driver refreshes
    its picture this way at every control step).

    ``near = (points [P, >=2], times [P])`` or ``(points, times, valid [P])``: the
    forecast will only be asked whether those timed points (x, y km; h) are within
    R_max of a zone (:meth:`~uah_jax.threats.forecast.result.Forecast.distance_at`, the
    driver's collision check), so only the (threat, slice) pairs one of them could be
    within R_max of are diffused and thresholded
    (:func:`~uah_jax.threats.forecast.stages.near_pairs`); the other zones are empty.
    At those points the answer is the full forecast's; the distances of points farther
    than R_max may read +inf instead of their value.
    """
    if live_h is not None and not is_tracer(live_h):
        check_float("live_h", live_h, 0.0)
    p = forecast_inputs_at(prepared, t0, states)
    if near is not None:
        pts = jnp.asarray(near[0], jnp.float32)
        tq = jnp.asarray(near[1], jnp.float32)
        valid = (jnp.ones(tq.shape, bool) if len(near) < 3
                 else jnp.asarray(near[2], bool))
        near = (pts[:, 0], pts[:, 1], tq, valid)
    return _run_inputs(key, p, prepared.scenario, t0, table=False, live_h=live_h, near=near,
                       grid=prepared.grid)


def _run(key, scenario, t0, horizon_h, states, options, *, table: bool, live_h) -> Forecast:
    p = forecast_inputs(scenario, t0, horizon_h, states=states, **options)
    return _run_inputs(key, p, scenario, t0, table=table, live_h=live_h, stacklevel=5)


def _run_inputs(key, p: ForecastInputs, scenario, t0, *, table: bool, live_h,
                stacklevel: int = 4, near=None, grid=None) -> Forecast:
    cfg, fp, host = p.options
    terrain = forecast_grid(scenario, host.grid_cell_km) if grid is None else grid
    h, w = terrain.heights.shape
    if p.kernel.shape[-1] > min(cfg.crop_cells, h, w):
        raise ValueError(f"`crop_cells` (={cfg.crop_cells}) must be >= the diffusion kernel's "
                         f"size ({p.kernel.shape[-1]} cells of {float(terrain.cell_km):g} km "
                         f"for sigma up to {host.max_sigma} km): raise `crop_cells` or "
                         "`grid_cell_km`, or leave them to the scenario's defaults")
    f32 = lambda v: v if is_tracer(v) else jnp.float32(v)  # noqa: E731
    args = (key, p.init, p.step_params, terrain, p.kernel, f32(fp.coverage),
            f32(fp.obs_sigma_km), f32(t0), p.radius, p.kind, p.active)
    n_live = jnp.int32(p.n_slices) if table else _n_live(live_h, p.n_slices, float(host.dt_h))
    fc = zones_program(*args, n_live, near, cfg=cfg, n_slices=p.n_slices)
    if table:
        tab, exact = table_stage(fc.zone_crop, fc.origin, terrain, rows=cfg.distance_rows,
                                 field_dtype=cfg.field_dtype)
        fc = fc._replace(table=tab, exact=exact)
    if host.check and not any(is_tracer(leaf) for leaf in jax.tree.leaves(fc)):
        _warn(fc, fits=True, exact=fc.exact is not None, stacklevel=stacklevel)
    return fc


def _warn(fc: Forecast, *, fits: bool, exact: bool, stacklevel: int) -> None:
    ok_fit, ok_exact = (bool(v) for v in jax.device_get(
        (jnp.all(fc.fits | ~fc.active[:, None]) if fits else True,
         jnp.all(fc.exact) if exact else True)))
    if not ok_fit:
        warnings.warn("a particle cloud overflowed its crop (`Forecast.fits`); its "
                      "occupancy is clipped to the crop: raise `crop_cells`", stacklevel=stacklevel)
    if not ok_exact:
        warnings.warn("a no-fly zone spans more rows than `distance_rows`; its "
                      "distances are upper bounds (`Forecast.exact`): raise "
                      "`distance_rows`", stacklevel=stacklevel)
