"""``uah-jax plan SCENARIO [--algo NAME] [--strategy S] [--seed N] [--worlds N] [--out DIR]
[--forecast KEY=VALUE ...]``: fly one mission with the predict–plan–warn–replan loop and
write its record and pictures.

Flies the scenario once (:func:`uah_jax.fly`, the paper's Fig. 2; ``docs/model.md``,
replanning driver) with a progress line on stderr (step, simulated time, replans so far),
then prints the paper's Table 5/6 summary (:meth:`~uah_jax.Mission.table`), the
assessment of every plan and the mission's true exposure, and writes into ``--out``
(default ``./uah_out/``): ``mission.json`` + ``mission.npz`` (the record, loadable with
:meth:`uah_jax.Mission.load`), ``<name>_mission3d.png`` (Figs. 22/27),
``<name>_replanning.png`` (Figs. 21/26) and ``<name>_convergence.png`` (Figs. 23/28).
With ``--worlds N`` (default 1; 0 skips it) it then compares the four strategies on
the same true worlds (replanning strategies over N worlds, fixed plans over
max(N, 1000)), prints their
exposure and writes ``strategies.json`` and ``<name>_exposure.png``. Ctrl-C stops the
flight and still writes a valid record of what was flown (exit status 130).

Every forecast of the flight and of the comparison uses the same options: the driver's
defaults (:func:`uah_jax.mission.default_forecast_options`), ``particles`` from
``--particles``, then each ``--forecast KEY=VALUE`` (any option of
:func:`uah_jax.forecast` but the horizon, which the driver sets; so
``--forecast particles=N`` wins over ``--particles``).
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time

import jax
import numpy as np

from uah_jax import optim
from uah_jax._io import atomic_write
from uah_jax.cli._common import (
    CliError,
    add_forecast_option,
    add_out_option,
    check_out_dir,
    command_parser,
    forecast_options,
    load_scenario,
)
from uah_jax.geo import export
from uah_jax.mission import (
    STRATEGIES,
    compare_strategies,
    default_forecast_options,
    fly,
    optim_planner,
    recommended_planner,
    world_keys,
)

__all__ = ["add_parser", "run"]

def add_parser(subparsers):
    """Adds ``plan`` to ``subparsers`` (:func:`~uah_jax.cli._common.command_parser`)."""
    p = command_parser(subparsers, "plan", __doc__,
                       help="fly a mission (predict, plan, warn, replan)")
    p.add_argument("--algo", default="recommended",
                   help="'recommended' (uah_jax.plan_path: safe, flyable plans; ignores "
                   f"--colony/--max-iter) or a registry optimiser, one of "
                   f"{sorted(optim.ALGORITHMS)} (default: recommended)")
    p.add_argument("--strategy", default="replan",
                   help=f"one of {list(STRATEGIES)} (default: replan)")
    p.add_argument("--seed", type=int, default=0, help="seed of plans and world (default: 0)")
    p.add_argument("--worlds", type=int, default=1,
                   help="compare the four strategies over this many true worlds "
                   "(the replanning ones; fixed plans over max(N, 1000)); 0: no comparison "
                   "(default: 1, the mission's own world)")
    add_out_option(p, "uah_out")
    p.add_argument("--export", default=None, metavar="FILE",
                   help="also write the flown route as a mission file: .plan "
                   "(QGroundControl), .waypoints (ArduPilot), .geojson or .kml (needs a "
                   "georeferenced scenario or the 'geo' extra for lat/lon)")
    p.add_argument("--n-waypoints", type=int, default=16, dest="n_waypoints",
                   help="waypoints n of every plan (default: 16)")
    p.add_argument("--particles", type=int, default=256,
                   help="forecast particles per threat (default: 256; --forecast "
                   "particles=N wins)")
    p.add_argument("--colony", type=int, default=30, help="colony size (default: 30)")
    p.add_argument("--max-iter", type=int, default=100, dest="max_iter",
                   help="optimiser iterations per plan (default: 100)")
    add_forecast_option(p)
    return p


def _progress(step, t, n_replans):
    sys.stderr.write(f"\rflying: step {step:4d}  t = {t * 60:6.1f} min  replans {n_replans:3d}")
    sys.stderr.flush()


def run(args) -> int:
    """Runs ``plan`` for parsed ``args``.

    Returns:
        0 on success, 130 when interrupted (the record of what was flown is written).

    Raises:
        CliError: an unknown algorithm or strategy, a bad ``--worlds`` or ``--forecast``,
            a scenario that cannot be loaded or has no threats, or an output folder that
            cannot be written.
    """
    if args.algo not in optim.ALGORITHMS and args.algo != "recommended":
        raise CliError(f"unknown algorithm {args.algo!r}: use one of "
                       f"{sorted(optim.ALGORITHMS) + ['recommended']}")
    if args.strategy not in STRATEGIES:
        raise CliError(f"unknown strategy {args.strategy!r}: use one of {list(STRATEGIES)}")
    for flag, v, lo in (("--worlds", args.worlds, 0), ("--n-waypoints", args.n_waypoints, 1),
                        ("--particles", args.particles, 1), ("--colony", args.colony, 4),
                        ("--max-iter", args.max_iter, 1)):
        if v < lo:
            raise CliError(f"{flag} must be >= {lo} (got {v})")
    fopts = forecast_options(args.forecast,
                             {**default_forecast_options(), "particles": args.particles})
    scenario = load_scenario(args.scenario)
    if not scenario.threats:
        raise CliError(f"scenario {scenario.name!r} has no threats to fly against")
    out = check_out_dir(args.out)
    if args.export:
        suffix = os.path.splitext(args.export)[1].lower()
        if suffix not in (".plan", ".waypoints", ".mission", ".geojson", ".kml"):
            raise CliError(f"--export {args.export!r}: use a .plan, .waypoints, .geojson or "
                           ".kml file")
        if scenario.geo is None:
            raise CliError(f"--export needs a georeferenced scenario (a GeoTIFF terrain, or "
                           f"TerrainSpec(geo=uah_jax.Geo.local(lat, lon))); {scenario.name!r} "
                           "has none")
    planner = recommended_planner() if args.algo == "recommended" else optim_planner(
        args.algo, colony_size=args.colony, max_iter=args.max_iter)
    fly_options = dict(n_waypoints=args.n_waypoints, forecast_options=fopts)
    key = jax.random.key(args.seed)
    wk = world_keys(args.seed, max(args.worlds, 1))[0]
    t0 = time.perf_counter()
    # Ctrl-C: Python drops a KeyboardInterrupt raised while a finaliser runs (JAX frees
    # arrays all the time), so the handler also sets a flag that the progress callback
    # turns into a KeyboardInterrupt inside the flight loop (the driver then ends the
    # mission with status "interrupted").
    stop = []

    def on_sigint(signum, frame):
        stop.append(signum)
        raise KeyboardInterrupt

    def progress(step, t_h, n_replans):
        _progress(step, t_h, n_replans)
        if stop:
            raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        # its warnings (a cloud overflowing its crop at every replan) are printed once
        # each when the command ends (uah_jax.cli._common.collect_warnings)
        mission = fly(key, scenario, strategy=args.strategy, planner=planner,
                      world_key=wk, progress=progress, **fly_options)
        # until the record is saved, a Ctrl-C only marks the mission interrupted (the
        # save is atomic, but an interrupted save would lose what was flown)
        signal.signal(signal.SIGINT, lambda signum, frame: stop.append(signum))
        if stop:
            mission.status = "interrupted"
        sys.stderr.write("\n")
        try:
            mission.save(out)
        except OSError as e:
            raise CliError(f"cannot write the mission record to {out!r}: "
                           f"{e.strerror or e}") from None
        if stop and mission.status != "interrupted":
            mission.status = "interrupted"
            mission.save(out)
    finally:
        signal.signal(signal.SIGINT, previous)
    if args.export:
        try:
            written = export(mission, args.export, scenario=scenario)
        except (ImportError, ValueError, OSError) as e:
            raise CliError(f"cannot export to {args.export!r}: {e}") from None
        print(f"wrote {written or args.export}")
    interrupted = mission.status == "interrupted"
    try:
        print(f"scenario {scenario.name}: strategy {args.strategy}, algorithm {args.algo}, "
              f"seed {args.seed}: {mission.status} in {time.perf_counter() - t0:.1f} s "
              "(compilation included)")
        print(mission.table())
        print()
        print(mission.assessment_table())
        print()
        print(mission.summary())
        print(f"wrote {os.path.join(out, 'mission.json')} and mission.npz")
        if interrupted:
            return 130
        from uah_jax.plot.mission import mission_figures

        heights = np.asarray(scenario.heights())
        try:
            for p in mission_figures(mission, heights, out):
                print(f"wrote {p}")
        except OSError as e:
            raise CliError(f"cannot write the pictures to {out!r}: {e.strerror or e}") from None
        if args.worlds > 0:
            sys.stderr.write("comparing the strategies ...\n")
            cmp = compare_strategies(
                key, scenario, worlds=args.worlds, fixed_worlds=max(args.worlds, 1000),
                seed=args.seed, planner=planner, flown={args.strategy: mission},
                **fly_options,
                progress=lambda s, i, n: (sys.stderr.write(f"\r{s}: world {i}/{n}"),
                                          sys.stderr.flush()))
            sys.stderr.write("\n")
            print(format_comparison(cmp))
            path = os.path.join(out, "strategies.json")
            atomic_write(path, json.dumps(cmp, indent=1))
            print(f"wrote {path}")
            from uah_jax.plot.mission import plot_exposure
            from uah_jax.plot.style import pyplot, save_figure

            fig = plot_exposure(cmp, title=scenario.name)
            try:
                png = os.path.join(out, f"{scenario.name}_exposure.png")
                print(f"wrote {save_figure(fig, png)}")
            finally:
                pyplot().close(fig)
    except KeyboardInterrupt:
        sys.stderr.write("\ninterrupted; the mission record is complete up to here\n")
        return 130
    return 0


def format_comparison(cmp: dict) -> str:
    """The strategies' exposure as a table (with the success rate of their plans)."""
    lines = [f"{'strategy':<15}{'worlds':>7}{'exposure min':>14}{'exposed km':>12}"
             f"{'frac exposed':>14}{'plans ok':>10}{'replans':>9}{'length km':>11}"
             f"{'compute s':>11}"]
    for s, r in cmp.items():
        lines.append(f"{s:<15}{r['worlds']:>7d}{r['mean_time_min']:>14.2f}"
                     f"{r['mean_distance_km']:>12.2f}{r['frac_exposed']:>14.2f}"
                     f"{r.get('plan_success', float('nan')):>10.0%}"
                     f"{r.get('replans', float('nan')):>9.1f}"
                     f"{r['path_length_km']:>11.1f}{r['compute_s']:>11.2f}")
    return "\n".join(lines)
