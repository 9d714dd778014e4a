"""``uah-jax forecast SCENARIO [--out DIR] [--seed S] [--particles P] [--horizon H]
[--forecast KEY=VALUE ...]``: forecast a scenario's threats, print a summary and write
the forecast pictures.

Runs the Monte Carlo threat forecast once (:func:`uah_jax.forecast`: particle
motion, diffusion of eqs. 17–18 and no-fly zones of sec. 3.2.4; see ``docs/model.md`` §4),
prints its slices, its wall time (compilation included) and, per threat, the zone area at
the first and last slice and the mean drift, and writes ``DIR/<name>_diffusion.png``
(the paper's Fig. 19), ``DIR/<name>_zones.png`` (Fig. 20) and ``DIR/<name>_tracks.png``
(:func:`uah_jax.plot.forecast_figures`). ``--forecast KEY=VALUE`` (repeatable) sets any
other option of :func:`uah_jax.forecast` (``sigma``, ``coverage``, ``speed_model``,
``crop_cells``, ...; :func:`uah_jax.threats.forecast.config.split_options` lists them);
``--forecast particles=N`` wins over ``--particles``.
"""

from __future__ import annotations

import math
import time

import jax
import numpy as np

from uah_jax.cli._common import (
    CliError,
    add_forecast_option,
    add_out_option,
    check_out_dir,
    command_parser,
    forecast_options,
    load_scenario,
)
from uah_jax.plot import forecast_figures
from uah_jax.threats.forecast import api as forecast_api

__all__ = ["add_parser", "run"]


def add_parser(subparsers):
    """Adds ``forecast`` to ``subparsers`` (:func:`~uah_jax.cli._common.command_parser`)."""
    p = command_parser(subparsers, "forecast", __doc__,
                       help="Monte Carlo threat forecast and its pictures")
    add_out_option(p, "out")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed (default: 0)")
    p.add_argument("--particles", type=int, default=512,
                   help="particles per threat (default: 512; --forecast particles=N wins)")
    p.add_argument("--horizon", type=float, default=None,
                   help="horizon in hours (default: 1.5 x the straight S->T flight time)")
    add_forecast_option(p)
    return p


def run(args) -> int:
    """Runs ``forecast`` for parsed ``args`` (scenario, out, seed, particles, horizon,
    forecast).

    Returns:
        0 on success.

    Raises:
        CliError: a bad ``--particles``, ``--horizon`` or ``--forecast``, a scenario that
            cannot be loaded or has no threats, or an output folder that cannot be written.
    """
    if args.particles < 1:
        raise CliError(f"--particles must be >= 1 (got {args.particles})")
    if args.horizon is not None and not (math.isfinite(args.horizon) and args.horizon > 0):
        raise CliError(f"--horizon must be a finite number of hours > 0 (got {args.horizon:g})")
    options = forecast_options(args.forecast, dict(particles=args.particles))
    scenario = load_scenario(args.scenario)
    if not scenario.threats:
        raise CliError(f"scenario {scenario.name!r} has no threats to forecast")
    check_out_dir(args.out)
    t = time.perf_counter()
    fc = jax.block_until_ready(forecast_api.forecast(
        jax.random.key(args.seed), scenario, horizon_h=args.horizon, **options))
    elapsed = time.perf_counter() - t
    times = np.asarray(fc.times)
    step_min = (times[1] - times[0]) * 60 if times.size > 1 else 0.0
    print(f"scenario {scenario.name}: {len(scenario.threats)} threats, {times.size} slices of "
          f"{step_min:.1f} min over {times[-1] - times[0]:.2f} h, grid "
          f"{scenario.grid_shape[1]} x {scenario.grid_shape[0]}, {options['particles']} "
          "particles per threat")
    if args.forecast:
        print("forecast options: " + ", ".join(f"{k}={v!r}" for k, v in options.items()))
    print(f"forecast: {elapsed:.2f} s (compilation included)")
    zones = np.asarray(fc.zones)
    tx, ty = np.asarray(fc.tracks.x), np.asarray(fc.tracks.y)
    cell2 = scenario.cell_km**2
    print(f"{'threat':<14}{'zone km2 at t0':>16}{'at the end':>12}{'drift km':>10}")
    for k, thr in enumerate(scenario.threats):
        drift = float(np.hypot(tx[k, -1].mean() - tx[k, 0, 0], ty[k, -1].mean() - ty[k, 0, 0]))
        print(f"{k + 1}: {thr.kind:<11}{zones[k, 0].sum() * cell2:>16.0f}"
              f"{zones[k, -1].sum() * cell2:>12.0f}{drift:>10.1f}")
    try:
        paths = forecast_figures(scenario, fc, args.out)
    except OSError as e:
        raise CliError(f"cannot write the pictures to {args.out!r}: {e.strerror or e}") from None
    for path in paths:
        print(f"wrote {path}")
    return 0
