"""``uah-jax forecast SCENARIO [--out DIR]``: forecast a scenario's threats, print a
summary and write the three forecast pictures (diffusion, zones, particle tracks).

Wire into the main parser with :func:`add_forecast_parser` (``sub`` is the
``add_subparsers`` object), or run :func:`main_forecast` directly.
"""

from __future__ import annotations

import argparse
import time

__all__ = ["add_forecast_parser", "forecast_command", "main_forecast"]


def add_forecast_parser(sub) -> argparse.ArgumentParser:
    """Adds the ``forecast`` subcommand to an ``argparse`` subparsers object."""
    p = sub.add_parser("forecast", help="Monte Carlo threat forecast and its pictures")
    _arguments(p)
    p.set_defaults(func=forecast_command)
    return p


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="map1, map2 or a scenario .json file")
    p.add_argument("--out", default="out", help="output folder (default: out)")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed (default: 0)")
    p.add_argument("--particles", type=int, default=512, help="particles per threat (512)")
    p.add_argument("--horizon", type=float, default=None,
                   help="horizon in hours (default: 1.5 x the straight S->T flight time)")


def forecast_command(args) -> int:
    """Runs the subcommand for parsed ``args`` (scenario, out, seed, particles, horizon)."""
    import jax
    import numpy as np

    import uah_jax
    from uah_jax.plot import forecast_figures

    try:
        from uah_jax.cli import load_scenario
    except ImportError:  # pragma: no cover - the lead's CLI module is optional here
        load_scenario = uah_jax.scenarios.get
    if args.particles < 1:
        raise SystemExit(f"uah-jax: --particles (={args.particles}) must be >= 1")
    scenario = load_scenario(args.scenario)
    if not scenario.threats:
        raise SystemExit(f"uah-jax: scenario {scenario.name!r} has no threats to forecast")
    key = jax.random.key(args.seed)
    t = time.perf_counter()
    fc = jax.block_until_ready(uah_jax.threats.forecast(
        key, scenario, horizon_h=args.horizon, particles=args.particles))
    first = time.perf_counter() - t
    t = time.perf_counter()
    fc = jax.block_until_ready(uah_jax.threats.forecast(
        key, scenario, horizon_h=args.horizon, particles=args.particles))
    again = time.perf_counter() - t
    s = int(fc.times.shape[0])
    print(f"scenario {scenario.name}: {len(scenario.threats)} threats, {s} slices of "
          f"{float(fc.times[1] - fc.times[0]) * 60:.1f} min over "
          f"{float(fc.times[-1] - fc.times[0]):.2f} h, grid {scenario.grid_shape[1]} x "
          f"{scenario.grid_shape[0]}, {args.particles} particles per threat")
    print(f"forecast: {first:.2f} s with compilation, {again:.2f} s again")
    zones = np.asarray(fc.zones)
    cell2 = scenario.cell_km**2
    print(f"{'threat':<14}{'zone km2 at t0':>16}{'at the end':>12}{'drift km':>10}")
    for k, thr in enumerate(scenario.threats):
        x, y = np.asarray(fc.tracks.x[k]), np.asarray(fc.tracks.y[k])
        drift = float(np.hypot(x[-1].mean() - x[0, 0], y[-1].mean() - y[0, 0]))
        print(f"{k + 1}: {thr.kind:<11}{zones[k, 0].sum() * cell2:>16.0f}"
              f"{zones[k, -1].sum() * cell2:>12.0f}{drift:>10.1f}")
    for path in forecast_figures(scenario, fc, args.out):
        print(f"wrote {path}")
    return 0


def main_forecast(argv=None) -> int:
    """Stand-alone entry: ``python -m uah_jax.threats.cli_forecast map2 --out out``."""
    p = argparse.ArgumentParser(prog="uah-jax forecast", description=__doc__.split("\n\n")[0])
    _arguments(p)
    return forecast_command(p.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main_forecast())
