"""``uah-jax export [SCENARIO] --out FILE [--waypoints W | --mission DIR] [--which R]
[--format F] [--n N] [--firmware FW] [--above-terrain] [--end land|rtl|loiter]
[--start-time ISO] [--geoid-m M] [--force [REASON]]``: a path as a mission file for
ground-control software or GIS.

Writes the path with the scenario's threats and no-fly zones as a QGroundControl
``.plan`` (``.mission`` is the same JSON plan, the suffix QGroundControl also opens), an
ArduPilot / Mission Planner ``.waypoints`` (QGC WPL 110), a GeoJSON or a KML file
(:func:`uah_jax.export`; the format follows the suffix of ``--out`` unless ``--format``
is given). The path is ``--waypoints`` (a ``.npy`` array ``[m, 3]`` or a ``.json`` list
of ``[x km, y km, z m]``, or a JSON object with a ``"waypoints"`` list), or a mission
record folder ``--mission DIR`` (written by ``uah-jax plan``; the route it flew, or its
sampled track or one plan with ``--which``, and its own scenario when SCENARIO is left
out), or else the straight S→T line with ``N`` waypoints. The scenario needs a
geographic reference (a GeoTIFF terrain, or ``terrain.geo``); altitudes are written
above mean sea level (``docs/model.md``, "Real-world data"). Needs the ``geo`` extra.

The destination is checked first (suffix, folder; :func:`uah_jax.geo.check_destination`),
then the route against the scenario (:func:`uah_jax.geo.check_route`: under the terrain,
outside the DEM, through a zone, not a success by :func:`uah_jax.assess`): a failing
route is refused in one line and nothing is written, unless ``--force`` (the failed
checks and the reason are then recorded in the file). The mission ends as ``--end``
says (land at T by default) and flies at the plan's speed.
"""

from __future__ import annotations

import json

import numpy as np

from uah_jax.cli._common import (
    CliError,
    add_export_options,
    check_export_destination,
    command_parser,
    export_options,
    load_scenario,
    one_line,
    written,
)
from uah_jax.cost.problem import decode, make_problem, straight_line
from uah_jax.geo import FORMATS, ExportRefused, export
from uah_jax.scenario import Scenario

__all__ = ["add_parser", "run"]


def add_parser(subparsers):
    """Adds ``export`` to ``subparsers`` (:func:`~uah_jax.cli._common.command_parser`)."""
    p = command_parser(
        subparsers, "export", __doc__, scenario=False,
        help="write a path as a .plan/.mission, .waypoints, .geojson or .kml mission file")
    p.add_argument("scenario", nargs="?", default=None,
                   help="a scenario .json file with a geographic reference (optional with "
                   "--mission)")
    p.add_argument("--out", required=True,
                   help="output file; its suffix picks the format: "
                   + ", ".join(f"{'/'.join(v)} ({k})" for k, v in FORMATS.items()))
    p.add_argument("--waypoints", default=None,
                   help="the path: .npy [m, 3] or .json (x km, y km, z m); default: the "
                   "straight S->T line")
    p.add_argument("--mission", default=None,
                   help="a mission record folder (mission.json + mission.npz) to export")
    p.add_argument("--which", default="route",
                   help="with --mission: route (default: the route flown, from its plans' "
                   "waypoints), track (as sampled), first, last or a plan index")
    p.add_argument("--format", choices=sorted(FORMATS), default=None,
                   help="override the format implied by the suffix of --out")
    p.add_argument("--n", type=int, default=20,
                   help="waypoints of the straight line without --waypoints (default: 20)")
    add_export_options(p)
    return p


def _read_waypoints(path: str) -> np.ndarray:
    try:
        if path.lower().endswith(".npy"):
            arr = np.load(path, allow_pickle=False)
        elif path.lower().endswith(".json"):
            with open(path, encoding="utf-8") as fh:
                data = json.load(fh)
            arr = data.get("waypoints") if isinstance(data, dict) else data
        else:
            raise CliError(f"--waypoints {path!r} must be a .npy or .json file")
    except OSError as e:
        raise CliError(f"cannot read --waypoints {path!r}: {e.strerror or e}") from None
    except (ValueError, TypeError) as e:  # bad JSON, a pickled .npy
        raise CliError(f"--waypoints {path!r}: {one_line(e)}") from None
    try:
        arr = np.asarray(arr, np.float64)
    except (TypeError, ValueError):
        raise CliError(f"--waypoints {path!r} must hold an [m, 3] array of numbers") from None
    return arr


def _read_mission(folder: str):
    from uah_jax.mission import Mission

    try:
        return Mission.load(folder)
    except OSError as e:
        raise CliError(f"cannot read mission record {folder!r}: {e.strerror or e}") from None
    except (ValueError, KeyError) as e:
        raise CliError(f"mission record {folder!r}: {one_line(e)}") from None


def run(args) -> int:
    """Runs ``export`` for parsed ``args`` (``scenario``, ``out``, ``waypoints``,
    ``mission``, ``which``, ``format``, ``n`` and :func:`~uah_jax.cli._common.add_export_options`'
    flags).

    The destination and the flags are checked before anything is read.

    Returns:
        0 on success.

    Raises:
        CliError: a bad scenario, ``--n``, waypoints file, mission record, ``--which``,
            flag or destination; a scenario without a geographic reference; a route
            refused by its checks (:class:`uah_jax.geo.ExportRefused`: its one line, no
            file written); or a missing ``geo`` extra.
    """
    if args.n < 1:
        raise CliError(f"--n must be >= 1 (got {args.n})")
    if args.mission is not None and args.waypoints is not None:
        raise CliError("give --waypoints or --mission, not both")
    options = export_options(args)
    fmt = check_export_destination(args.out, args.format, "--out")
    mission = _read_mission(args.mission) if args.mission is not None else None
    if args.scenario is not None:
        scenario = load_scenario(args.scenario)
    elif mission is not None:
        try:
            scenario = Scenario.from_dict(mission.scenario)
        except (ValueError, TypeError, OSError) as e:
            raise CliError(f"mission record {args.mission!r}: {one_line(e)}") from None
    else:
        raise CliError("give a SCENARIO (or --mission DIR)")
    if scenario.geo is None:
        raise CliError(f"scenario {scenario.name!r} has no geographic reference: build it "
                       "on a GeoTIFF (TerrainSpec.from_geotiff) or give its terrain "
                       "geo=Geo.local(lat, lon)")
    which = int(args.which) if args.which.lstrip("-").isdigit() else args.which
    if mission is not None:
        waypoints, what = mission, f"mission {args.mission} ({which})"
    elif args.waypoints is not None:
        waypoints, what = _read_waypoints(args.waypoints), f"the path {args.waypoints}"
    else:
        problem = make_problem(scenario, n_waypoints=args.n)
        waypoints = np.asarray(decode(problem, straight_line(problem)))
        what = f"the straight S->T line ({args.n} waypoints)"
    try:
        export(waypoints, args.out, args.format, scenario=scenario, which=which, **options)
    except ExportRefused as e:  # the route fails a check: its own line says which, and --force
        raise CliError(one_line(e)) from None
    except ImportError as e:
        raise CliError(one_line(e)) from None
    except (ValueError, TypeError) as e:
        raise CliError(f"cannot export {what}: {one_line(e)}") from None
    except OSError as e:
        msg = one_line(e.strerror or e)
        raise CliError(msg if repr(args.out) in msg else f"cannot write {args.out!r}: {msg}") \
            from None
    print(f"wrote {written(args.out, fmt)} ({what}, {len(scenario.threats)} threat(s), "
          f"{len(scenario.zones)} no-fly zone(s), ending: {args.end})")
    return 0
