"""``uah-jax scenario DEM.tif [ZONES.geojson] --start LAT,LON[,AGL] --target LAT,LON[,AGL]
-o FILE.json [--name NAME] [--z-min M] [--z-max M] [--nodata nearest|error] [--speed KMH]
[--h-safe M] [--crs CRS]``: a scenario JSON from a GeoTIFF DEM and a GeoJSON of threats
and no-fly zones.

Builds the scenario with :func:`uah_jax.geo.geo_scenario` (the DEM's georeference, its
south-west node at (0, 0) km and its pixel as the terrain cell; the GeoJSON's points as
threats and its polygons as no-fly zones, :mod:`uah_jax.geo.geojson`; S and T from WGS84
latitude and longitude, at the terrain there plus AGL metres, default H_safe), writes it
to ``-o`` (atomically; the DEM's absolute path is stored, so the file works from any
folder), prints its size, S and T (local km, altitude above mean sea level) and its
threats and zones, and the next command to run. ``docs/model.md``, "Real-world data".
A latitude or longitude west or south of zero is a negative number: ``--start
-10.49,105.61`` (or ``--start=-10.49,105.61``). Needs the ``geo`` extra.

The destination is checked before the DEM is read (a ``.json`` file, not a folder, in an
existing writable folder).
"""

from __future__ import annotations

import math
import os
import shlex

from uah_jax.cli._common import CliError, command_parser, one_line, parse_latlon, probe_folder

__all__ = ["add_parser", "run", "NEGATIVE_VALUE_FLAGS"]

#: Options whose value may start with ``-`` (a southern latitude, a western longitude):
#: :func:`uah_jax.cli.main` glues ``--start -10.4,105.6`` into ``--start=-10.4,105.6``,
#: which ``argparse`` would otherwise read as an unknown option.
NEGATIVE_VALUE_FLAGS = ("--start", "--target")


def add_parser(subparsers):
    """Adds ``scenario`` to ``subparsers`` (:func:`~uah_jax.cli._common.command_parser`)."""
    p = command_parser(subparsers, "scenario", __doc__, scenario=False,
                       help="build a scenario JSON from a GeoTIFF DEM and a GeoJSON")
    p.add_argument("dem", metavar="DEM.tif", help="the GeoTIFF DEM (heights in m AMSL)")
    p.add_argument("zones", nargs="?", default=None, metavar="ZONES.geojson",
                   help="threats (points) and no-fly zones (polygons), RFC 7946 GeoJSON")
    p.add_argument("--start", required=True, metavar="LAT,LON[,AGL]",
                   help="S: WGS84 degrees, and metres above the ground (default: H_safe)")
    p.add_argument("--target", required=True, metavar="LAT,LON[,AGL]",
                   help="T: as --start")
    p.add_argument("-o", "--out", required=True, metavar="FILE.json",
                   help="the scenario JSON to write (what show, forecast, plan and export "
                   "read)")
    p.add_argument("--name", default=None,
                   help="the scenario's name, used in picture names (default: the stem of "
                   "-o)")
    p.add_argument("--z-min", type=float, default=0.0, dest="z_min", metavar="M",
                   help="lowest altitude of the search box, m above the datum (default: 0)")
    p.add_argument("--z-max", type=float, default=None, dest="z_max", metavar="M",
                   help="highest altitude, m (default: the highest terrain + 500 m, "
                   "rounded up to 10 m)")
    p.add_argument("--nodata", choices=("nearest", "error"), default="nearest",
                   help="DEM nodata pixels: the nearest valid height, or refuse the file "
                   "(default: nearest)")
    p.add_argument("--speed", type=float, default=None, metavar="KMH",
                   help="cruise speed of the helicopter, km/h (default: the UAH's, 200)")
    p.add_argument("--h-safe", type=float, default=None, dest="h_safe", metavar="M",
                   help="minimal safe height above the terrain H_safe, m (default: 30); "
                   "also S and T's height without AGL")
    p.add_argument("--crs", default=None,
                   help="the DEM's CRS when its tags lack or misstate it (e.g. EPSG:28348)")
    return p


def _check_destination(path: str) -> str:
    if os.path.isdir(path):
        raise CliError(f"-o {path!r} is an existing folder: give a file name, e.g. "
                       f"{os.path.join(path, 'area.json')!r}")
    if not path.lower().endswith(".json"):
        raise CliError(f"-o {path!r}: give a .json file (the scenario JSON that show, "
                       "forecast, plan and export read)")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise CliError(f"cannot write {path!r}: the folder {folder!r} does not exist")
    try:
        probe_folder(folder)
    except OSError as e:
        raise CliError(f"cannot write {path!r}: folder {folder!r}: {e.strerror or e}") from None
    return path


def _read_error(e: OSError, args) -> CliError:
    """A reader's ``OSError`` as a line naming the file it could not read."""
    name = os.fspath(e.filename) if e.filename is not None else None
    if name is not None and args.zones is not None and (
            os.path.abspath(name) == os.path.abspath(args.zones)):
        what, path = "GeoJSON", args.zones
    else:
        what, path = "DEM", name if name is not None else args.dem
    reason = one_line(e.strerror or e)
    return CliError(reason if repr(path) in reason
                    else f"cannot read {what} {path!r}: {reason}")


def run(args) -> int:
    """Runs ``scenario`` for parsed ``args``.

    Returns:
        0 on success.

    Raises:
        CliError: a bad ``--start``/``--target`` (the library's message, e.g. a latitude
            out of range that looks swapped with the longitude), ``--speed``,
            ``--h-safe`` or destination; a DEM or GeoJSON that cannot be read or is
            invalid (the reader's message); a missing ``geo`` extra.
    """
    start = parse_latlon(args.start, "--start")
    target = parse_latlon(args.target, "--target")
    out = _check_destination(args.out)
    from uah_jax.geo import geo_scenario
    from uah_jax.scenario import UAHParams

    for flag, v, what in (("--speed", args.speed, "km/h > 0"),
                          ("--h-safe", args.h_safe, "m >= 0")):
        if v is not None and not (math.isfinite(v) and (v > 0 if flag == "--speed" else v >= 0)):
            raise CliError(f"{flag} must be a finite number of {what} (got {v:g})")
    options = {}
    uah = {k: v for k, v in (("speed_kmh", args.speed), ("h_safe", args.h_safe))
           if v is not None}
    if uah:
        try:
            options["uah"] = UAHParams(**uah)
        except (ValueError, TypeError) as e:
            raise CliError(f"--speed / --h-safe: {one_line(e)}") from None
    name = args.name if args.name is not None else os.path.splitext(os.path.basename(out))[0]
    zones = None if args.zones is None else os.path.abspath(args.zones)
    try:
        scenario = geo_scenario(os.path.abspath(args.dem), zones, start=start,
                                target=target, name=name, z_min=args.z_min,
                                z_max=args.z_max, nodata=args.nodata, crs=args.crs,
                                **options)
    except OSError as e:
        raise _read_error(e, args) from None
    except ImportError as e:
        raise CliError(one_line(e)) from None
    except (ValueError, TypeError) as e:  # in the command line's terms: flags, LAT,LON
        msg = one_line(e).replace("`start`", "--start").replace("`target`", "--target")
        raise CliError(msg.replace("(give (lat, lon))", "(give LAT,LON)")) from None
    try:
        scenario.to_json(out)
    except OSError as e:
        msg = one_line(e.strerror or e)
        raise CliError(msg if repr(out) in msg else f"cannot write {out!r}: {msg}") from None
    print(summary(scenario))
    print(f"wrote {out}")
    print(f"next: uah-jax plan {shlex.quote(out)} --export mission.plan")
    return 0


def summary(scenario) -> str:
    """A few lines on a georeferenced scenario: map size, cell, nodes, S and T (local km,
    m AMSL and above the ground, latitude and longitude), threats and zones."""
    import numpy as np

    from uah_jax.terrain import ground_height

    x0, x1, y0, y1, z0, z1 = scenario.bounds
    rows, cols = scenario.grid_shape
    geo = scenario.geo
    h = np.asarray(scenario.heights(), np.float64)
    lines = [f"scenario {scenario.name}: map {x1 - x0:.3f} x {y1 - y0:.3f} km, cell "
             f"{1000.0 * scenario.cell_km:g} m, {cols} x {rows} = {cols * rows} nodes, "
             f"altitudes {geo.amsl(z0):.1f} to {geo.amsl(z1):.1f} m AMSL ({geo.crs})"]
    for label, (x, y, z) in (("S", scenario.start), ("T", scenario.target)):
        lat, lon = geo.to_latlon(x, y)
        ground = float(ground_height(h, x, y, x_min=x0, y_min=y0, cell_km=scenario.cell_km))
        lines.append(f"  {label} at ({x:.3f}, {y:.3f}) km, {float(geo.amsl(z)):.1f} m AMSL "
                     f"({z - ground:.1f} m above the ground), lat {float(lat):.6f} lon "
                     f"{float(lon):.6f}")
    kinds = {}
    for t in scenario.threats:
        kinds[t.kind] = kinds.get(t.kind, 0) + 1
    lines.append(f"  {len(scenario.threats)} threat(s)"
                 + (" (" + ", ".join(f"{n} {k}" for k, n in kinds.items()) + ")"
                    if kinds else "")
                 + f", {len(scenario.zones)} no-fly zone(s)"
                 + (": " + ", ".join(z.name or str(i) for i, z in enumerate(scenario.zones))
                    if scenario.zones else ""))
    return "\n".join(lines)
