"""``uah-jax plan SCENARIO [--algo NAME] [--strategy S] [--seed N] [--worlds N] [--out DIR]
[--forecast KEY=VALUE ...] [--export FILE [--firmware FW] [--above-terrain]
[--end land|rtl|loiter] [--start-time ISO] [--geoid-m M] [--force [REASON]]]``: fly one
mission with the predict–plan–warn–replan loop and write its record and pictures.

Flies the scenario once (:func:`uah_jax.fly`, the paper's Fig. 2; ``docs/model.md``,
replanning driver) with a progress line on stderr (step, simulated time, replans so far),
then prints the paper's Table 5/6 summary (:meth:`~uah_jax.Mission.table`), the
assessment of every plan and the mission's true exposure, and writes into ``--out``
(default ``./uah_out/``): ``mission.json`` + ``mission.npz`` (the record, loadable with
:meth:`uah_jax.Mission.load`), ``<name>_mission3d.png`` (Figs. 22/27),
``<name>_replanning.png`` (Figs. 21/26) and ``<name>_convergence.png`` (Figs. 23/28).
With ``--worlds N`` (default 100; 0 skips it) it then flies the four strategies in the
same N true worlds (:func:`uah_jax.mission.compare_worlds`), prints their success rates,
means ± standard errors and paired tests (Wilcoxon signed-rank against ``static`` and
``predict``, Holm-corrected), and writes ``strategies.json`` (every world's measures),
``<name>_exposure.png`` and ``<name>_worlds.png``. ``--truth`` flies worlds the
forecast gets wrong (``docs/model.md`` §7, "Worlds the forecast gets wrong"). Ctrl-C stops the
flight and still writes a valid record of what was flown (exit status 130).

Every forecast of the flight and of the comparison uses the same options: the driver's
defaults (:func:`uah_jax.mission.default_forecast_options`), ``particles`` from
``--particles``, then each ``--forecast KEY=VALUE`` (any option of
:func:`uah_jax.forecast` but the horizon, which the driver sets; so
``--forecast particles=N`` wins over ``--particles``).

``--export FILE`` also writes the route flown as a mission file (:func:`uah_jax.export`;
the options of ``uah-jax export``). Its destination is checked before anything else
(suffix, folder: :func:`uah_jax.geo.check_destination`), so a bad one costs no flight.
The route is checked after the flight (:func:`uah_jax.geo.check_route`); a refused route
(or a file that cannot be written) loses nothing: the record, tables and pictures are
written first, then the command exits with status 2 and the refusal's line
(``uah-jax export --mission DIR --out FILE --force`` writes it anyway). An interrupted
flight is not exported.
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
    add_export_options,
    add_forecast_option,
    add_out_option,
    check_export_destination,
    check_out_dir,
    command_parser,
    export_options,
    forecast_options,
    load_scenario,
    one_line,
    written,
)
from uah_jax.geo import FORMATS, ExportRefused, export
from uah_jax.mission import (
    STRATEGIES,
    compare_worlds,
    default_forecast_options,
    fly,
    optim_planner,
    recommended_planner,
    truth_of,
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
    p.add_argument("--worlds", type=int, default=100,
                   help="then fly the four strategies in the same N true worlds "
                   "(uah_jax.mission.compare_worlds) and print their success rates, means "
                   "± standard errors and paired tests; 0: no comparison (default: 100)")
    p.add_argument("--truth", default=None,
                   help="how the true threats move: 'model' (as the forecast assumes, "
                   "default), 'faster', 'persistent', 'pursuit' (worlds the forecast gets "
                   "wrong), or KEY=VALUE[,KEY=VALUE] of speed_factor, turn_factor, pursue")
    add_out_option(p, "uah_out")
    p.add_argument("--export", default=None, metavar="FILE",
                   help="also write the route flown as a mission file, by its suffix: "
                   + ", ".join(f"{'/'.join(v)} ({k})" for k, v in FORMATS.items())
                   + " (needs a georeferenced scenario and the 'geo' extra); checked before "
                   "the flight, and the route after it (see --force)")
    p.add_argument("--n-waypoints", type=int, default=16, dest="n_waypoints",
                   help="waypoints n of every plan (default: 16)")
    p.add_argument("--particles", type=int, default=256,
                   help="forecast particles per threat (default: 256; --forecast "
                   "particles=N wins)")
    p.add_argument("--colony", type=int, default=30, help="colony size (default: 30)")
    p.add_argument("--max-iter", type=int, default=100, dest="max_iter",
                   help="optimiser iterations per plan (default: 100)")
    add_forecast_option(p)
    add_export_options(p)
    return p


def _world_progress(strategy, step, max_steps, done, n):
    sys.stderr.write(f"\r{strategy:>13}: step {step:4d}/{max_steps}, {done:5d}/{n} worlds "
                     "arrived")
    sys.stderr.flush()


def _truth(text: str | None):
    """``--truth``: a preset name or ``KEY=VALUE[,KEY=VALUE]`` (checked)."""
    if text is None:
        return None
    spec = text
    if "=" in text:
        spec = {}
        for part in text.split(","):
            k, sep, v = part.partition("=")
            try:
                spec[k.strip()] = float(v)
            except ValueError:
                raise CliError(f"--truth {text!r}: {part!r} is not KEY=NUMBER") from None
    try:
        return truth_of(spec)
    except (TypeError, ValueError) as e:
        raise CliError(f"--truth {text!r}: {one_line(e)}") from None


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
    truth = _truth(args.truth)
    fopts = forecast_options(args.forecast,
                             {**default_forecast_options(), "particles": args.particles})
    xopts = export_options(args)
    fmt = None
    if args.export:  # before any reading or flying: a bad destination costs nothing
        fmt = check_export_destination(args.export, None, "--export", None)
    scenario = load_scenario(args.scenario)
    if not scenario.threats:
        raise CliError(f"scenario {scenario.name!r} has no threats to fly against")
    if args.export:
        if scenario.geo is None:
            raise CliError(f"--export needs a georeferenced scenario (a GeoTIFF terrain, or "
                           f"TerrainSpec(geo=uah_jax.Geo.local(lat, lon))); {scenario.name!r} "
                           "has none")
    out = check_out_dir(args.out)
    planner = recommended_planner() if args.algo == "recommended" else optim_planner(
        args.algo, colony_size=args.colony, max_iter=args.max_iter)
    fly_options = dict(n_waypoints=args.n_waypoints, forecast_options=fopts)
    key = jax.random.key(args.seed)
    wk = world_keys(args.seed, max(args.worlds, 1))[0]
    if truth is not None:
        fly_options["truth"] = truth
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
    interrupted = mission.status == "interrupted"
    # a refused or failed export is reported at the end, after the tables and pictures
    export_error = _export(mission, scenario, args.export, fmt, xopts, out) if (
        args.export and not interrupted) else None
    if args.export and interrupted:
        sys.stderr.write(f"the flight was interrupted: {args.export} not written "
                         f"(uah-jax export --mission {out} --out {args.export} writes "
                         "what was flown)\n")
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
            sys.stderr.write(f"comparing the strategies over {args.worlds} worlds ...\n")
            t1 = time.perf_counter()
            cmp = compare_worlds(key, scenario, world_keys(args.seed, args.worlds),
                                 planner=planner, progress=_world_progress, **fly_options)
            sys.stderr.write("\n")
            print(f"the four strategies in the same {args.worlds} true worlds "
                  f"({time.perf_counter() - t1:.0f} s):")
            print(format_comparison(cmp.means()))
            print()
            print(cmp.paired.table())
            path = os.path.join(out, "strategies.json")
            atomic_write(path, json.dumps(cmp.to_dict(), indent=1, allow_nan=False))
            print(f"wrote {path}")
            from uah_jax.plot.mission import plot_exposure, plot_paired
            from uah_jax.plot.style import pyplot, save_figure

            for name, fig in (("exposure", plot_exposure(cmp.means(), title=scenario.name)),
                              ("worlds", plot_paired(cmp, title=scenario.name))):
                try:
                    png = os.path.join(out, f"{scenario.name}_{name}.png")
                    print(f"wrote {save_figure(fig, png)}")
                finally:
                    pyplot().close(fig)
    except KeyboardInterrupt:
        sys.stderr.write("\ninterrupted; the mission record is complete up to here\n")
        return 130
    if export_error is not None:
        raise CliError(export_error)
    return 0


def _export(mission, scenario, path: str, fmt: str, options: dict, out: str) -> str | None:
    """Writes the route flown to ``path``; ``None`` when written, else the one line to
    report once the record, tables and pictures are written."""
    try:
        export(mission, path, scenario=scenario, **options)
    except ExportRefused as e:
        return (f"{one_line(e)}; nothing else is lost: the mission record is in {out!r} "
                f"(uah-jax export --mission {out} --out {path} --force writes the route)")
    except (ImportError, ValueError, TypeError) as e:
        return f"cannot export the route flown to {path!r}: {one_line(e)}"
    except OSError as e:
        msg = one_line(e.strerror or e)
        return msg if repr(path) in msg else f"cannot write {path!r}: {msg}"
    print(f"wrote {written(path, fmt)} (the route flown, ending: {options['end']})")
    return None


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
