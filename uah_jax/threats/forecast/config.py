"""The options of a forecast, in three groups by where each one acts (``docs/model.md``
§4.7).

:func:`~uah_jax.threats.forecast.api.forecast` takes every option by keyword;
:func:`split_options` sorts them into a :class:`ForecastOptions`:

1. :class:`ForecastConfig`, what shapes the compiled programs: the static argument of
   the jitted stages. Every field is read by a program, so changing one compiles anew.
2. :class:`ForecastParams`, the numbers that reach the programs as data: they may be
   JAX arrays or tracers (a ``vmap`` over ``coverage``, a loop over ``sigma`` without
   recompiling).
3. :class:`HostOptions`, what is read on the host before the programs run: the motion
   model's step parameters (``dt_h``, ``speed_model``, ``slope_block``,
   ``hold_stopped``), the kernels (``truncate``, ``max_sigma``, ``sigma_growth``), the
   padded threat slots (``pad_to``) and the warning check (``check``). They reach the
   programs only as data or through a shape (the number of slices, the kernel's size,
   the number of slots), never as a static argument: changing one alone recompiles
   only when a shape changes. Being Python values, they cannot be traced.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import NamedTuple

from uah_jax._checks import (
    check_bool,
    check_choice,
    check_float,
    check_int,
    check_number,
    check_optional_int,
)
from uah_jax.threats.diffusion import SIGMA_GROWTH
from uah_jax.threats.motion import SPEED_MODELS

__all__ = ["ForecastConfig", "ForecastParams", "HostOptions", "ForecastOptions",
           "split_options", "OPTION_NAMES", "FIELD_DTYPES"]

#: The storage dtypes of the distance table (``field_dtype``).
FIELD_DTYPES = ("float16", "float32")


@dataclasses.dataclass(frozen=True)
class ForecastConfig:
    """What shapes the forecast's compiled programs (frozen, hashable: their static
    argument, so equal configs share one compilation).

    Attributes:
        particles: Monte Carlo particles per threat.
        normalize_kernel: ``True``: the kernel sums to 1 and each slice keeps its mass;
            ``False``: the paper's raw kernel (eq. 17).
        crop_cells: side of the window that holds a cloud's histogram, diffusion and
            zone (see :mod:`uah_jax.threats.forecast`); clipped to the grid. The forecast
            entry points size it from the scenario when not given
            (:func:`uah_jax.defaults_for`); the dataclass default is the old constant.
        distance_rows: rows of the distance column pass; distances are exact when a
            zone spans at most this many rows (``Forecast.exact``); <= ``crop_cells``
            (derived: 3/4 of the crop).
        field_dtype: ``"float32"`` (default) or ``"float16"``, storage of the table
            (float16 halves its memory; on CPU its reads are slower, as the conversion
            runs inside XLA's gather loop).
    """

    particles: int = 512
    normalize_kernel: bool = True
    crop_cells: int = 64
    distance_rows: int = 48
    field_dtype: str = "float32"

    def __post_init__(self):
        for name in ("particles", "crop_cells", "distance_rows"):
            check_int(name, getattr(self, name), 1)
        if self.distance_rows > self.crop_cells:
            raise ValueError(f"`distance_rows` (={self.distance_rows!r}) must be <= "
                             f"`crop_cells` (={self.crop_cells})")
        check_choice("field_dtype", self.field_dtype, FIELD_DTYPES)
        check_bool("normalize_kernel", self.normalize_kernel)


class ForecastParams(NamedTuple):
    """The numbers of a forecast that reach the compiled programs as data.

    Any of them may be a JAX array or tracer (``jax.vmap`` over ``coverage``, a Python
    loop over ``sigma`` without recompiling); concrete values are validated.

    Attributes:
        coverage: mass fraction held by a no-fly zone, in (0, 1] (default 0.95).
        sigma: diffusion standard deviation, km (eq. 17): the threats' position
            uncertainty one hour after the observation (it grows as the square root of
            the elapsed time, ``sigma_growth``); derived from the threats' mean speed
            when not given (:func:`uah_jax.defaults_for`: 2 km on the paper's maps);
            0 = no diffusion.
        mu: diffusion error mean, km (eq. 17; default 0).
        flat_deg: slope (degrees) at or below which terrain counts as flat (eqs. 10–11);
            below the smallest max slope of the scenario's threat types.
        lookahead_cells: minimal slope look-ahead, in terrain cells (see
            :func:`~uah_jax.threats.motion.step_params`).
        obs_sigma_km: standard deviation (km) of the observation noise of the given
            states: each particle starts at the observed position plus an independent
            normal offset in x and y (clipped to the map); default 0 (exact states).
    """

    coverage: float = 0.95
    sigma: float = 2.0
    mu: float = 0.0
    flat_deg: float = 0.5
    lookahead_cells: float = 1.0
    obs_sigma_km: float = 0.0


@dataclasses.dataclass(frozen=True)
class HostOptions:
    """The options read on the host, before the programs run (frozen).

    Attributes:
        dt_h: motion step = slice interval, h; with the horizon it sets the number of
            slices ``S``. The forecast entry points derive it from the scenario when it is
            not given (:func:`uah_jax.defaults_for`: 2 simulated minutes on the paper's
            maps); the dataclass default is the paper's 2 minutes.
        grid_cell_km: node spacing of the forecast's grid, km: a whole multiple of the
            terrain's ``cell_km`` (the grid takes every f-th terrain node and covers the
            map, its last row and column up to one cell past the map's edge); ``None``:
            the terrain's own grid. Derived from the scenario when not given (at most
            :data:`uah_jax.defaults.FORECAST_NODES` nodes a side).
        truncate: kernel radius in sigmas (3): weights at ``l > truncate · sigma_t`` are 0.
        max_sigma: static bound on the widest slice's width (km) that sets the
            kernel's array size, ``2 floor(truncate · max_sigma / cell) + 1``; ``None``:
            the given ``sigma``'s widest slice (``sigma`` must then be concrete). Give it
            to sweep or ``vmap`` over ``sigma``.
        sigma_growth: ``"sqrt"`` (default): the kernel width grows with the elapsed
            time, ``sigma_t = sigma · min(sqrt((t - t0) / 1 h), 1)``, no diffusion at
            ``t0``; ``"none"``: ``sigma`` at every slice (eq. 17 as printed).
        speed_model: ``"recover"`` (default) or ``"paper"``: the speed update reading of
            eqs. 13–16 (see :mod:`uah_jax.threats.motion`).
        slope_block: block candidate directions steeper than the type's max slope
            (extension; ``False``: only eqs. 10–11 act).
        hold_stopped: a threat whose (observed) speed is exactly 0 is a static threat
            ("speed 0, no prediction"): its particles stay put.
        pad_to: pad the threat axis to this many (inactive) slots; ``None``: no padding.
        check: warn when a cloud overflows its crop or a zone its distance rows (one
            device-to-host read after the forecast; skipped under ``jit``/``vmap``).
    """

    dt_h: float = 2.0 / 60.0
    grid_cell_km: float | None = None
    truncate: float = 3.0
    max_sigma: float | None = None
    sigma_growth: str = "sqrt"
    speed_model: str = "recover"
    slope_block: bool = True
    hold_stopped: bool = True
    pad_to: int | None = None
    check: bool = True

    def __post_init__(self):
        check_float("dt_h", self.dt_h, 0.0, lo_open=True)
        if self.grid_cell_km is not None:
            check_float("grid_cell_km", self.grid_cell_km, 0.0, lo_open=True)
        check_float("truncate", self.truncate, 0.0, lo_open=True)
        if self.max_sigma is not None:
            check_float("max_sigma", self.max_sigma, 0.0)
        check_choice("sigma_growth", self.sigma_growth, SIGMA_GROWTH)
        check_choice("speed_model", self.speed_model, SPEED_MODELS)
        for name in ("slope_block", "hold_stopped", "check"):
            check_bool(name, getattr(self, name))
        check_optional_int("pad_to", self.pad_to, 1)


class ForecastOptions(NamedTuple):
    """A forecast's options, split by where they act (:func:`split_options`)."""

    config: ForecastConfig
    params: ForecastParams
    host: HostOptions


_CONFIG_NAMES = tuple(f.name for f in dataclasses.fields(ForecastConfig))
_HOST_NAMES = tuple(f.name for f in dataclasses.fields(HostOptions))
_PARAM_NAMES = ForecastParams._fields
#: Every keyword a forecast accepts besides ``t0``, ``horizon_h`` and ``states``.
OPTION_NAMES = _CONFIG_NAMES + _HOST_NAMES + _PARAM_NAMES


def _check_params(fp: ForecastParams) -> None:
    """Validates the concrete entries of ``fp`` (tracers are skipped); the scenario's
    bound on ``flat_deg`` is checked with the scenario."""
    check_number("coverage", fp.coverage, 0.0, 1.0, lo_open=True)
    check_number("sigma", fp.sigma, 0.0)
    check_number("mu", fp.mu)
    check_number("flat_deg", fp.flat_deg, 0.0)
    check_number("lookahead_cells", fp.lookahead_cells, 0.0)
    check_number("obs_sigma_km", fp.obs_sigma_km, 0.0)


def split_options(options: Mapping) -> ForecastOptions:
    """The validated :class:`ForecastOptions` of a forecast's keyword options (any of
    :data:`OPTION_NAMES`; the others keep their defaults).

    Raises:
        ValueError: an unknown name (the message lists the accepted ones) or an invalid
            value (the message names it).

    Examples:
        >>> opts = split_options({"particles": 64, "coverage": 0.9, "dt_h": 0.05})
        >>> opts.config.particles, opts.params.coverage, opts.host.dt_h
        (64, 0.9, 0.05)
    """
    unknown = sorted(set(options) - set(OPTION_NAMES))
    if unknown:
        raise ValueError(f"unknown forecast option(s) {unknown}; accepted: {list(OPTION_NAMES)}")

    def pick(names):
        return {k: v for k, v in options.items() if k in names}

    config = ForecastConfig(**pick(_CONFIG_NAMES))
    host = HostOptions(**pick(_HOST_NAMES))
    params = ForecastParams(**pick(_PARAM_NAMES))
    _check_params(params)
    return ForecastOptions(config, params, host)
