"""The ``uah-jax`` command line: one module per command, on top of the library.

Commands:

* ``uah-jax scenario DEM.tif [ZONES.geojson] --start LAT,LON[,AGL] --target LAT,LON[,AGL]
  -o FILE.json [--name NAME] [--z-min M] [--z-max M] [--nodata nearest|error]
  [--speed KMH] [--h-safe M] [--crs CRS]``: a scenario JSON from a GeoTIFF DEM and a
  GeoJSON of threats and no-fly zones, S and T by latitude and longitude; prints its
  summary and the next command (:mod:`uah_jax.cli.scenario`).
* ``uah-jax show SCENARIO [--out DIR] [--n N]``: cost breakdown of the straight S→T
  line and a PNG of the terrain, threats, S, T and that line (:mod:`uah_jax.cli.show`).
* ``uah-jax forecast SCENARIO [--out DIR] [--seed S] [--particles P] [--horizon H]
  [--forecast KEY=VALUE ...]``:
  Monte Carlo threat forecast; writes the diffusion sequence (paper Fig. 19), the no-fly
  zone boundaries (Fig. 20) and sampled particle tracks (:mod:`uah_jax.cli.forecast`).
* ``uah-jax plan SCENARIO [--algo NAME] [--strategy S] [--seed N] [--worlds N] [--out DIR]
  [--forecast KEY=VALUE ...] [--export FILE [EXPORT OPTIONS]]``:
  fly a mission with the predict-plan-warn-replan loop; prints the Table 5/6 summary and
  the exposure, writes the mission record and its pictures, and with ``--export`` the
  route flown as a mission file (:mod:`uah_jax.cli.plan`).
* ``uah-jax bench [--problems ...] [--algos ...] [--seeds N] [--evals E] [--out DIR]``:
  the many-seed comparison study at an equal budget, resumable
  (:mod:`uah_jax.cli.bench`).
* ``uah-jax export [SCENARIO] --out FILE [--waypoints W | --mission DIR [--which R]]
  [--format F] [--n N] [EXPORT OPTIONS]``: a path or a flown mission as a
  QGroundControl ``.plan`` (or ``.mission``, the same JSON plan), ArduPilot
  ``.waypoints``, GeoJSON or KML (:mod:`uah_jax.cli.export`).

EXPORT OPTIONS (``plan --export`` and ``export``, :func:`~uah_jax.cli._common.add_export_options`):
``--firmware px4|ardupilot|generic``, ``--above-terrain``, ``--end land|rtl|loiter``
(default land), ``--start-time ISO`` (with its time zone), ``--geoid-m M``,
``--force [REASON]``. The destination is checked before any work; the route is checked
against the scenario (under the terrain, outside the DEM, through a zone, not a success
by :func:`uah_jax.assess`) and a failing one is refused in one line, nothing written,
unless ``--force`` (the failed checks and the reason are recorded in the file).

``SCENARIO`` is a preset name (``map1``, ``map2``) or a scenario JSON file. Compiled
programs are kept on disk between runs (:func:`uah_jax.enable_compilation_cache`: in
``$UAH_JAX_CACHE``, default ``~/.cache/uah_jax/xla``), so a repeated command skips its
compilations; ``uah-jax --no-cache COMMAND`` or ``UAH_JAX_CACHE=off`` turn that off.
A user error (a missing or invalid file, a bad option value, an unwritable output
folder, a refused export) prints one line, ``uah-jax: error: <message>``, on stderr and
exits with status 2; nothing, finished or partial, is left at a refused destination.
Python warnings raised while a command runs are printed once each when it ends (also on
an error or Ctrl-C), as ``warning: <message> (<count> times)`` lines on stderr
(:func:`~uah_jax.cli._common.collect_warnings`).

``plan`` and ``forecast`` take ``--forecast KEY=VALUE`` (repeatable) for any option of
:func:`uah_jax.forecast` (``--forecast sigma=1.5 --forecast speed_model=paper``); VALUE
is read as JSON when it parses, else as a string, and an unknown KEY is refused with
the accepted ones.

Adding a command: a module ``uah_jax/cli/<name>.py`` with ``add_parser(subparsers)``
(returns its ``ArgumentParser``) and ``run(args) -> int`` (raises
:class:`~uah_jax.cli._common.CliError` for user errors), listed in :data:`COMMANDS`;
options whose value may start with ``-`` (a southern latitude) are listed in its
``NEGATIVE_VALUE_FLAGS``.
The library never imports this package.
"""

from __future__ import annotations

import argparse
import re
import sys

from uah_jax.cli import bench, export, forecast, plan, scenario, show
from uah_jax.cli._common import CliError, collect_warnings, one_line

__all__ = ["main", "build_parser", "COMMANDS"]

#: The command modules, in the order ``uah-jax --help`` lists them.
COMMANDS = (scenario, show, forecast, plan, bench, export)

_NEGATIVE = re.compile(r"-\.?\d")


def _glue_negative_values(argv: list[str]) -> list[str]:
    """``FLAG -10.4,105.6`` as ``FLAG=-10.4,105.6`` for the flags a command lists in
    ``NEGATIVE_VALUE_FLAGS``: ``argparse`` takes a value that starts with ``-`` and is
    not a plain number for an option, so a southern latitude would be refused."""
    flags = {f for c in COMMANDS for f in getattr(c, "NEGATIVE_VALUE_FLAGS", ())}
    out: list[str] = []
    for a in argv:
        if out and out[-1] in flags and _NEGATIVE.match(a):
            out[-1] = f"{out[-1]}={a}"
        else:
            out.append(a)
    return out


def _enable_cache() -> None:
    from uah_jax._cache import enable_compilation_cache

    try:
        enable_compilation_cache()
    except OSError as e:  # e.g. an unwritable home: run without the cache
        print(f"uah-jax: warning: compiled programs are not kept ({one_line(e)}); "
              "set UAH_JAX_CACHE to a writable folder, or to off", file=sys.stderr)


def build_parser() -> argparse.ArgumentParser:
    """The ``uah-jax`` argument parser with every command of :data:`COMMANDS`.

    Returns:
        An ``ArgumentParser``; parsed arguments carry the command's ``run`` as ``_run``.
    """
    p = argparse.ArgumentParser(
        prog="uah-jax", description="Ground-threat-prediction path planning for an unmanned "
        "autonomous helicopter: scenario costs, threat forecasts and their pictures.")
    p.add_argument("--no-cache", action="store_true",
                   help="do not keep compiled programs on disk between runs (default: kept "
                   "in $UAH_JAX_CACHE, else ~/.cache/uah_jax/xla; UAH_JAX_CACHE=off also "
                   "turns this off)")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub).set_defaults(_run=command.run)
    return p


def main(argv=None) -> int:
    """Runs ``uah-jax`` with ``argv`` (default: ``sys.argv[1:]``).

    Python warnings raised by the command are printed once each, with their count, when
    it ends (:func:`~uah_jax.cli._common.collect_warnings`), before any error line.

    Args:
        argv: the arguments after the program name.

    Returns:
        The exit status: 0 on success, 2 for a user error (reported on stderr as
        ``uah-jax: error: <message>``).

    Raises:
        SystemExit: from ``argparse`` for ``--help`` (status 0) and malformed command
            lines (status 2, with its usage message).
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(_glue_negative_values(argv))
    try:
        with collect_warnings():  # each warning once, at the end, however the command ends
            if not args.no_cache:
                _enable_cache()
            return int(args._run(args) or 0)
    except CliError as e:
        print(f"uah-jax: error: {one_line(e)}", file=sys.stderr)
        return 2
