"""What the host prepares for a forecast's programs (:class:`ForecastInputs`): the
validated options, the number of slices, the threats' initial states and step
parameters, their slots and the per-slice diffusion kernels.

The number of slices is ``S = ceil(horizon_h / dt_h) + 1``: slice ``s`` is at time
``t0 + s · dt_h`` (slice 0 = the observed state) and the motion step equals the slice
interval.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from uah_jax._checks import check_float, check_number, is_tracer
from uah_jax.defaults import WorldDefaults, defaults_for
from uah_jax.scenario import Scenario
from uah_jax.terrain import Terrain
from uah_jax.threats.diffusion import kernel_radius, sigma_factors, slice_kernels
from uah_jax.threats.forecast.config import ForecastOptions, split_options
from uah_jax.threats.motion import StepParams, ThreatState, _step_params_np, initial_states
from uah_jax.threats.slots import threat_slots

__all__ = ["ForecastInputs", "PreparedForecast", "forecast_inputs", "prepare_forecast",
           "forecast_inputs_at", "default_horizon", "resolve_options", "forecast_grid",
           "WORLD_OPTIONS"]

#: The forecast options :func:`resolve_options` derives from the scenario when unset.
WORLD_OPTIONS = ("dt_h", "grid_cell_km", "sigma", "max_sigma", "crop_cells", "distance_rows")


class ForecastInputs(NamedTuple):
    """The inputs of a forecast's programs, prepared on the host.

    Attributes:
        options: the validated :class:`~uah_jax.threats.forecast.config.ForecastOptions`.
        n_slices: S, the number of time slices.
        init: ``[K]`` :class:`~uah_jax.threats.motion.ThreatState`, the observed states.
        step_params: ``[K]`` :class:`~uah_jax.threats.motion.StepParams` of the motion
            model.
        radius, kind, active: ``[K]`` R_max km, type codes, slot in use.
        kernel: ``[2R+1, 2R+1]`` (``sigma_growth="none"``) or ``[S, 2R+1, 2R+1]``
            diffusion kernels (:func:`~uah_jax.threats.diffusion.slice_kernels`).
    """

    options: ForecastOptions
    n_slices: int
    init: ThreatState
    step_params: StepParams
    radius: jnp.ndarray
    kind: jnp.ndarray
    active: jnp.ndarray
    kernel: jnp.ndarray


def default_horizon(scenario: Scenario) -> float:
    """1.5 × the straight S→T flight time at the UAH speed, h."""
    sx, sy, _ = scenario.start
    tx, ty, _ = scenario.target
    return 1.5 * math.hypot(tx - sx, ty - sy) / scenario.uah.speed_kmh


def resolve_options(scenario: Scenario, horizon_h: float | None, options) -> dict:
    """``options`` with every unset (missing or ``None``) option of :data:`WORLD_OPTIONS`
    derived from the scenario by :func:`uah_jax.defaults_for` (``docs/model.md`` §11);
    the given ones are kept and feed the later rules. A traced ``sigma`` keeps
    ``max_sigma`` unset (it must then be given: it sets the kernel's static size).
    """
    opts = dict(options)
    if not scenario.threats:
        return opts
    names = {f.name for f in WorldDefaults.__dataclass_fields__.values()}
    given = {k: v for k, v in opts.items() if (k in names or k in ("truncate", "sigma_growth"))
             and v is not None and not is_tracer(v)}
    traced_sigma = is_tracer(opts.get("sigma"))
    if traced_sigma and opts.get("max_sigma") is not None:
        given["sigma"] = opts["max_sigma"]  # the rules read the widest width
    d = defaults_for(scenario, horizon_h=horizon_h, **given)
    for name in WORLD_OPTIONS:
        if opts.get(name) is None and not (traced_sigma and name in ("sigma", "max_sigma")):
            opts[name] = getattr(d, name)
    return opts


def forecast_grid(scenario: Scenario, grid_cell_km: float | None = None) -> Terrain:
    """The forecast's grid as a :class:`~uah_jax.Terrain`: every f-th node of the
    scenario's terrain, ``f = grid_cell_km / cell_km`` (a whole number), in rows and
    columns enough to cover the map (nodes past its edge repeat the edge's heights);
    the terrain itself for ``None`` or ``f = 1``.

    Raises:
        ValueError: ``grid_cell_km`` not a whole multiple of the terrain's cell.
    """
    fi = _grid_factor(scenario, grid_cell_km)
    if fi == 1:
        return scenario.terrain_model()
    x0, _, y0 = scenario.bounds[:3]
    return Terrain.from_array(_subsampled(scenario, fi), float(scenario.cell_km) * fi, x0, y0)


def _grid_factor(scenario: Scenario, grid_cell_km) -> int:
    """f of :func:`forecast_grid` (a Python int: no array is built, so it is safe while
    tracing)."""
    cell = float(scenario.cell_km)
    f = 1.0 if grid_cell_km is None else float(grid_cell_km) / cell
    fi = int(round(f))
    if fi < 1 or abs(f - fi) > 1e-6 * max(1.0, f):
        raise ValueError(f"`grid_cell_km` (={grid_cell_km!r}) must be a whole multiple of "
                         f"the terrain's cell_km ({cell} km)")
    return fi


@functools.lru_cache(maxsize=16)
def _subsampled(scenario: Scenario, f: int) -> np.ndarray:
    """Every f-th node of the terrain, padded past its edge (NumPy, read-only). The cache
    holds NumPy only: a Terrain built while tracing holds tracers and must not outlive
    the trace."""
    h = scenario.heights()
    rows = np.minimum(np.arange(-(-(h.shape[0] - 1) // f) + 1) * f, h.shape[0] - 1)
    cols = np.minimum(np.arange(-(-(h.shape[1] - 1) // f) + 1) * f, h.shape[1] - 1)
    out = h[np.ix_(rows, cols)]
    out.setflags(write=False)
    return out


class PreparedForecast(NamedTuple):
    """The part of a forecast's inputs that depends on the scenario, the horizon and the
    options only — not on ``t0`` or the observed states — so a caller that forecasts
    again and again (the replanning driver, at every control step) validates and builds
    it once (:func:`prepare_forecast`) and adds each observation with
    :func:`forecast_inputs_at`.

    Attributes:
        scenario: the :class:`~uah_jax.Scenario`.
        options: the validated :class:`~uah_jax.threats.forecast.config.ForecastOptions`.
        n_slices: S.
        slots: the threat slots (padded to ``pad_to``).
        step_rows: per slot, the NumPy step parameters (``t_total`` set per observation).
        kernel: the per-slice diffusion kernels.
        grid: the forecast's grid (:func:`forecast_grid`), or ``None`` (built per call).
        step_params: ``step_rows`` stacked into one ``[K]``
            :class:`~uah_jax.threats.motion.StepParams` of device arrays, or ``None``
            (stacked per call).
    """

    scenario: Scenario
    options: ForecastOptions
    n_slices: int
    slots: object
    step_rows: tuple
    kernel: jnp.ndarray
    grid: Terrain | None = None
    step_params: StepParams | None = None


def prepare_forecast(scenario: Scenario, horizon_h: float | None = None,
                     **options) -> PreparedForecast:
    """The observation-independent inputs of a forecast (:class:`PreparedForecast`); the
    options the caller leaves unset are derived from the scenario
    (:func:`resolve_options`).

    Raises:
        ValueError: as :func:`forecast_inputs`, except the checks of ``t0`` and
            ``states``.
    """
    split_options(options)  # the caller's own options, checked before any derivation
    if not isinstance(scenario, Scenario):
        raise TypeError(f"`scenario` (={scenario!r}) must be a Scenario")
    horizon = check_float("horizon_h", default_horizon(scenario) if horizon_h is None
                          else horizon_h, 0.0, lo_open=True)
    opts = split_options(resolve_options(scenario, horizon, options))
    cfg, fp, host = opts
    gcell = float(scenario.cell_km) * _grid_factor(scenario, host.grid_cell_km)
    n_slices = int(math.ceil(horizon / host.dt_h - 1e-9)) + 1
    slots = threat_slots(scenario, host.pad_to)
    k = slots.size
    if k == 0:
        raise ValueError("`scenario` has no threats to forecast (give `pad_to` >= 1 for an "
                         "empty forecast of fixed shape)")
    min_max_slope = min(m.max_slope_deg for m in slots.motion)
    if not is_tracer(fp.flat_deg) and not float(fp.flat_deg) < min_max_slope:
        raise ValueError(f"`flat_deg` (={fp.flat_deg!r}) must be in [0, {min_max_slope}) "
                         "(the smallest max slope of the types)")
    sigma_c = None if is_tracer(fp.sigma) else float(fp.sigma)
    widest = (None if sigma_c is None else
              sigma_c * float(np.max(sigma_factors(n_slices, host.dt_h, host.sigma_growth))))
    if host.max_sigma is None:
        if sigma_c is None:
            raise ValueError("`max_sigma` (=None) must be given when `sigma` is traced "
                             "(it sets the kernel's static size)")
        max_sigma = widest
    else:
        max_sigma = float(host.max_sigma)
        if widest is not None and widest > max_sigma * (1 + 1e-9):
            raise ValueError(f"`sigma` (={fp.sigma!r}) must give slices no wider than "
                             f"`max_sigma` (={max_sigma}); its widest slice is {widest:.6g} km")
    rows = tuple(_step_params_np(slots.motion[i], int(slots.intention[i]), dt=host.dt_h,
                                 t_total=1.0, slope_block=host.slope_block,
                                 speed_model=host.speed_model) for i in range(k))
    r = kernel_radius(gcell, max_sigma, host.truncate)
    kernel = slice_kernels(gcell, fp.mu, fp.sigma, n_slices, host.dt_h, radius=r,
                           truncate=host.truncate, normalize=cfg.normalize_kernel,
                           growth=host.sigma_growth)
    # Built once here rather than at every observation (the driver refreshes its
    # picture at every control step of every world).
    stacked = jax.tree.map(lambda *a: jnp.asarray(np.stack(a)), *rows)
    return PreparedForecast(scenario, opts, n_slices, slots, rows, kernel,
                            forecast_grid(scenario, opts.host.grid_cell_km), stacked)


def forecast_inputs_at(prepared: PreparedForecast, t0=0.0,
                       states: ThreatState | None = None) -> ForecastInputs:
    """The :class:`ForecastInputs` of one observation: ``prepared`` with the threats'
    ``states`` (default the scenario's initial threats) at time ``t0`` h.

    Raises:
        ValueError: a bad ``t0``, or ``states`` of the wrong shape or outside the map.
    """
    check_number("t0", t0)
    scenario, opts, n_slices, slots = prepared[:4]
    cfg, fp, host = opts
    k_real, k = len(scenario.threats), slots.size
    init = initial_states(scenario, pad_to=k)
    if states is not None:
        init = _check_states(states, k_real, k, scenario)
    t_total = t0 + (n_slices - 1) * host.dt_h
    params = prepared.step_params
    if params is None:
        params = jax.tree.map(lambda *a: jnp.asarray(np.stack(a)), *prepared.step_rows)
    f32 = jnp.float32
    if is_tracer(fp.flat_deg):
        flat = jnp.asarray(fp.flat_deg, f32) * f32(math.pi / 180.0)
    else:
        flat = jnp.asarray(math.radians(float(fp.flat_deg)), f32)
    cell = float(scenario.cell_km) * _grid_factor(scenario, host.grid_cell_km)
    look = jnp.asarray(fp.lookahead_cells * cell, f32)
    active = jnp.asarray(slots.active)
    mobile = active & ~(host.hold_stopped & (init.speed == 0.0))
    bk = lambda a: jnp.broadcast_to(jnp.asarray(a, f32), (k,))  # noqa: E731
    params = params._replace(t_total=bk(t_total), flat=bk(flat), lookahead_km=bk(look),
                             mobile=mobile)
    return ForecastInputs(opts, n_slices, init, params, jnp.asarray(slots.radius),
                          jnp.asarray(slots.kind), active, prepared.kernel)


def forecast_inputs(scenario: Scenario, t0=0.0, horizon_h: float | None = None, *,
                    states: ThreatState | None = None, **options) -> ForecastInputs:
    """The validated inputs of ``forecast(key, scenario, t0, horizon_h, states=states,
    **options)`` (the same arguments, less the key); see
    :func:`~uah_jax.threats.forecast.api.forecast`. Equal to
    ``forecast_inputs_at(prepare_forecast(scenario, horizon_h, **options), t0, states)``.

    Raises:
        ValueError: unknown or invalid options, a bad ``t0``/``horizon_h``, a scenario
            without threats (and no ``pad_to``), or ``states`` of the wrong shape or
            outside the map.
    """
    opts = split_options(options)  # option errors first, as before
    if not isinstance(scenario, Scenario):
        raise TypeError(f"`scenario` (={scenario!r}) must be a Scenario")
    check_number("t0", t0)
    del opts
    return forecast_inputs_at(prepare_forecast(scenario, horizon_h, **options), t0, states)


def _check_states(states, k_real: int, k: int, scenario: Scenario) -> ThreatState:
    if not isinstance(states, ThreatState):
        raise TypeError(f"`states` (={type(states).__name__}) must be a ThreatState "
                        "(see uah_jax.threats.initial_states)")
    n = tuple(np.shape(states.x))
    if any(tuple(np.shape(a)) != n for a in states) or len(n) != 1 or n[0] not in (k_real, k):
        raise ValueError(f"`states` fields must all have shape ({k_real},) (one per threat) "
                         f"or ({k},) (padded), got {[np.shape(a) for a in states]}")
    x0, x1, y0, y1 = scenario.bounds[:4]
    if any(is_tracer(a) for a in states):
        if n[0] != k:
            raise ValueError(f"traced `states` must be padded to ({k},)")
        return ThreatState(jnp.asarray(states.x, jnp.float32),
                           jnp.asarray(states.y, jnp.float32),
                           jnp.mod(jnp.asarray(states.heading, jnp.int32), 8),
                           jnp.asarray(states.speed, jnp.float32))
    x, y, h, v = (np.asarray(a) for a in states)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y)) and np.all(np.isfinite(v))):
        raise ValueError("`states` must be finite")
    if np.any(v < 0):
        raise ValueError(f"`states.speed` (={v.tolist()}) must be >= 0")
    if np.any((x < x0) | (x > x1) | (y < y0) | (y > y1)):
        raise ValueError(f"`states` positions (x={x.tolist()}, y={y.tolist()}) must lie "
                         "inside the map")
    pad = k - n[0]
    f = lambda a, dt, fill: jnp.asarray(np.concatenate(  # noqa: E731
        [a.astype(dt), np.full(pad, fill, dt)]))
    return ThreatState(f(x, np.float32, x0), f(y, np.float32, y0),
                       f(np.mod(h.astype(np.int64), 8), np.int32, 0), f(v, np.float32, 0.0))
