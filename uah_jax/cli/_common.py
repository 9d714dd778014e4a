"""Pieces every ``uah-jax`` command shares: loading a scenario, checking the output
folder, the ``--forecast KEY=VALUE`` options, the mission-file options of ``plan
--export`` and ``export`` (checked before any work), ``LAT,LON`` values, collecting
warnings, writing pictures, the cost table, and :class:`CliError` for user errors.

A command raises :class:`CliError` for anything the user can fix (a missing or invalid
scenario file, a bad option value, an output folder that cannot be written);
:func:`uah_jax.cli.main` prints it as one line, ``uah-jax: error: <message>``, and exits
with status 2. Any other exception is a bug and keeps its traceback.

Python warnings raised while a command runs (a forecast cloud overflowing its crop,
repeated at every replan) are collected by :func:`collect_warnings` and printed once
each at the end, ``warning: <message> (<count> times)``, instead of one raw
``file:line: UserWarning:`` block per occurrence.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import sys
import tempfile
import warnings

from uah_jax import scenarios
from uah_jax.scenario import Scenario
from uah_jax.threats.forecast.config import split_options

__all__ = ["CliError", "probe_folder", "command_parser", "add_out_option", "load_scenario",
           "check_out_dir", "write_png", "format_terms", "one_line", "add_forecast_option",
           "forecast_options", "collect_warnings", "add_export_options", "export_options",
           "check_export_destination", "written", "parse_latlon"]


class CliError(Exception):
    """A user error: reported as one line on stderr, exit status 2, no traceback."""


def one_line(message) -> str:
    """``message`` as a single line (line breaks become spaces)."""
    return " ".join(part.strip() for part in str(message).splitlines() if part.strip())


def command_parser(subparsers, name: str, doc: str, help: str, *, scenario: bool = True):
    """The ``ArgumentParser`` of one command, added to ``subparsers``.

    Args:
        subparsers: the object returned by ``ArgumentParser.add_subparsers``.
        name: the command's name.
        doc: the command module's docstring; its first paragraph (without reST's double
            backquotes) is the description ``uah-jax NAME --help`` prints.
        help: the one line ``uah-jax --help`` prints for the command.
        scenario: add the positional ``scenario`` (a preset name or a scenario JSON
            file, read by :func:`load_scenario`).

    Returns:
        The new ``ArgumentParser``.
    """
    p = subparsers.add_parser(name, help=help,
                              description=doc.split("\n\n")[0].replace("``", ""))
    if scenario:
        p.add_argument("scenario", help="map1, map2 or a scenario .json file")
    return p


def add_out_option(parser, default: str) -> None:
    """Adds ``--out``, the output folder (checked by :func:`check_out_dir`)."""
    parser.add_argument("--out", default=default, help=f"output folder (default: {default})")


def load_scenario(spec: str) -> Scenario:
    """A preset by name (``map1``, ``map2``), or a scenario JSON file by path.

    Args:
        spec: a name in :data:`uah_jax.scenarios.PRESETS`, or the path of a scenario
            JSON file (as written by :meth:`~uah_jax.Scenario.to_json`).

    Returns:
        The validated :class:`~uah_jax.Scenario`, its DEM file (if any) read and checked
        against its bounds.

    Raises:
        CliError: an unknown name, a file that cannot be read, is not valid JSON or
            holds an invalid field (the message names the file and the field).
    """
    if spec in scenarios.PRESETS:
        return scenarios.get(spec)
    if not (spec.lower().endswith(".json") or os.path.exists(spec)):
        raise CliError(f"unknown scenario {spec!r}: use one of {sorted(scenarios.PRESETS)} "
                       "or a scenario .json file")
    try:
        scenario = Scenario.from_json(spec)
        # read its terrain now (a DEM file's fit, S and T above the ground), so those
        # errors are the user's, reported in one line
        scenario.heights()
        return scenario
    except OSError as e:  # missing, unreadable, a folder; or its DEM file
        reason = e.strerror or str(e)
        if e.filename is not None and os.fspath(e.filename) == spec:
            raise CliError(f"cannot read scenario file {spec!r}: {reason}") from None
        where = f" {os.fspath(e.filename)!r}" if e.filename is not None else ""
        raise CliError(f"scenario file {spec!r}: cannot read{where}: {reason}") from None
    except (ValueError, TypeError) as e:  # invalid JSON or field (the library's message)
        msg = one_line(e)
        raise CliError(msg if repr(spec) in msg else f"scenario file {spec!r}: {msg}") from None


def check_out_dir(out: str) -> str:
    """Makes sure ``out`` is a folder this process can write into (creating it if needed).

    Run before any long computation, so a bad ``--out`` fails at once.

    Args:
        out: the output folder.

    Returns:
        ``out``.

    Raises:
        CliError: ``out`` is an existing file, or cannot be created or written.
    """
    if os.path.exists(out) and not os.path.isdir(out):
        raise CliError(f"output folder {out!r} is an existing file, not a folder")
    try:
        os.makedirs(out, exist_ok=True)
        probe_folder(out)
    except OSError as e:
        raise CliError(f"cannot write to output folder {out!r}: {e.strerror or e}") from None
    return out


def probe_folder(folder: str) -> None:
    """Creates and removes a file in ``folder``: the one sure test that this process can
    write there (permission bits, ACLs, read-only mounts, quotas all answer it).

    Raises:
        OSError: the folder cannot be written.
    """
    fd, probe = tempfile.mkstemp(dir=folder, prefix=".uah-jax-probe-")
    os.close(fd)
    os.unlink(probe)


def write_png(fig, path: str, *, dpi: int = 110) -> str:
    """Writes ``fig`` to ``path`` atomically (temporary file, then ``os.replace``) and
    closes it.

    Args:
        fig: a matplotlib ``Figure``.
        path: destination PNG.
        dpi: resolution.

    Returns:
        ``path``.

    Raises:
        CliError: if the file cannot be written (nothing is left under ``path``).
    """
    from uah_jax.plot.style import pyplot, save_figure

    try:
        return save_figure(fig, path, dpi=dpi)
    except OSError as e:
        raise CliError(f"cannot write {path!r}: {e.strerror or e}") from None
    finally:
        pyplot().close(fig)


def format_terms(problem, terms, total) -> str:
    """A table of the cost terms: value, weight and weighted contribution (eq. 19).

    Args:
        problem: the :class:`~uah_jax.Problem` (its weights w1, w2, w3).
        terms: the :class:`~uah_jax.CostTerms` of a path.
        total: its total cost J.

    Returns:
        The table as text (no trailing newline).
    """
    w = [float(v) for v in problem.weights] + [1.0, 1.0, 1.0]
    rows = [("f1 length (km)", terms.f1), ("f2 threat", terms.f2), ("f3 altitude (m)", terms.f3),
            ("g1 yaw penalty", terms.g1), ("g2 pitch penalty", terms.g2),
            ("g3 collision penalty", terms.g3)]
    out = [f"{'term':<22}{'value':>14}{'weight':>9}{'weighted':>14}", "-" * 59]
    for (name, v), wi in zip(rows, w):
        out.append(f"{name:<22}{float(v):>14.2f}{wi:>9.2f}{wi * float(v):>14.2f}")
    out.append("-" * 59)
    out.append(f"{'total J (eq. 19)':<22}{'':>14}{'':>9}{float(total):>14.2f}")
    return "\n".join(out)


def add_forecast_option(parser, particles_flag: bool = True) -> None:
    """Adds the repeatable ``--forecast KEY=VALUE`` (read by :func:`forecast_options`)."""
    wins = (" A --forecast particles=N wins over --particles." if particles_flag else "")
    parser.add_argument(
        "--forecast", action="append", default=[], metavar="KEY=VALUE",
        help="a uah_jax.forecast option (repeatable), e.g. --forecast sigma=1.5 "
        "--forecast speed_model=paper; VALUE is read as JSON when it parses (numbers, "
        "true/false, null), else as a string. An unknown KEY is refused with the list "
        "of accepted ones (uah_jax.threats.forecast.config.split_options)." + wins)


def _option_value(text: str):
    try:
        return json.loads(text)
    except ValueError:
        return text


def forecast_options(pairs, base: dict | None = None) -> dict:
    """The forecast options of ``--forecast KEY=VALUE`` flags over ``base``, validated.

    Args:
        pairs: the ``KEY=VALUE`` strings, in command-line order (a later KEY wins).
        base: options they update (e.g. ``particles`` from ``--particles``).

    Returns:
        The merged options, a dict for :func:`uah_jax.forecast` or ``fly(...,
        forecast_options=...)``.

    Raises:
        CliError: a pair without ``=``, an unknown KEY (the message lists the accepted
            ones: :func:`~uah_jax.threats.forecast.config.split_options`) or a bad VALUE.

    Examples:
        >>> forecast_options(["sigma=1.5", "speed_model=paper"], {"particles": 64})
        {'particles': 64, 'sigma': 1.5, 'speed_model': 'paper'}
    """
    out = dict(base or {})
    for pair in pairs:
        key, sep, text = pair.partition("=")
        key = key.strip()
        if not sep or not key:
            raise CliError(f"--forecast {pair!r}: use KEY=VALUE, e.g. --forecast sigma=1.5")
        out[key] = _option_value(text.strip())
    try:
        split_options(out)
    except (ValueError, TypeError) as e:
        raise CliError(f"--forecast: {one_line(e)}") from None
    return out


@contextlib.contextmanager
def collect_warnings(stream=None):
    """Collects the Python warnings raised inside the block and prints each distinct one
    once when the block ends, however it ends (success, error, Ctrl-C).

    Every :class:`UserWarning` is counted (``"always"``, so a warning repeated from one
    line is counted each time); other categories keep the active filters. Each message
    is printed as one line on ``stream`` (default ``sys.stderr``), in order of first
    appearance: ``warning: <message>``, with `` (<count> times)`` when it came more than
    once; a category other than ``UserWarning`` is named before the message.

    Yields:
        The ``{(category name, message): count}`` dict being filled.
    """
    counts: dict[tuple[str, str], int] = {}

    def record(message, category, filename, lineno, file=None, line=None):
        k = (category.__name__, one_line(message))
        counts[k] = counts.get(k, 0) + 1

    with warnings.catch_warnings():
        warnings.simplefilter("always", UserWarning)
        warnings.showwarning = record
        try:
            yield counts
        finally:
            out = sys.stderr if stream is None else stream
            for (category, msg), n in counts.items():
                what = msg if category == "UserWarning" else f"{category}: {msg}"
                out.write(f"warning: {what}" + (f" ({n} times)\n" if n > 1 else "\n"))
            out.flush()


# ---------------------------------------------------------------------------------------
# Mission files: the options of `plan --export` and `export`
# ---------------------------------------------------------------------------------------

def add_export_options(parser) -> None:
    """Adds the mission-file options (read by :func:`export_options`): ``--firmware``,
    ``--above-terrain``, ``--end``, ``--force [REASON]``, ``--start-time``, ``--geoid-m``.
    """
    from uah_jax.geo import ENDS

    parser.add_argument("--firmware", choices=("px4", "ardupilot", "generic"), default="px4",
                        help=".plan firmware type (default: px4)")
    parser.add_argument("--above-terrain", action="store_true", dest="above_terrain",
                        help=".plan items in QGroundControl's calculated-above-terrain mode "
                        "(default: absolute altitudes AMSL)")
    parser.add_argument("--end", choices=ENDS, default="land",
                        help="what the vehicle does at T, the mission's last item: land "
                        "there, return to launch, or loiter (default: land)")
    parser.add_argument("--force", nargs="?", const=True, default=False, metavar="REASON",
                        help="write the file even when the route fails its checks (under "
                        "the terrain, outside the DEM, through a zone, not a success by "
                        "assess); the failed checks and REASON, if given, are recorded in "
                        "the file's metadata. Put it last or give a REASON "
                        "(--force 'cleared with ATC'), so it does not take the next word")
    parser.add_argument("--start-time", default=None, dest="start_time", metavar="ISO",
                        help="take-off time for the KML TimeSpans and the GeoJSON times, "
                        "ISO 8601 with its time zone (2025-06-01T08:00:00Z; default: now, "
                        "UTC, recorded in the file)")
    parser.add_argument("--geoid-m", type=float, default=None, dest="geoid_m", metavar="M",
                        help="geoid undulation N at the site, m (EGM96/EGM2008 above the "
                        "WGS84 ellipsoid): GeoJSON positions then carry the ellipsoidal "
                        "height AMSL + N as their third value, as RFC 7946 reads it "
                        "(default: 2-D positions, AMSL heights in their properties)")


def _start_time(text: str | None):
    if text is None:
        return None
    from uah_jax.geo import start_time_utc

    try:
        return start_time_utc(text)
    except ValueError as e:  # the library names its keyword; the command, its flag
        raise CliError(one_line(e).replace(f"`start_time` (={text!r})",
                                           f"--start-time {text!r}")) from None


def export_options(args) -> dict:
    """The keyword arguments of :func:`uah_jax.geo.export` from :func:`add_export_options`'
    flags, each checked (a bad value is refused before any work).

    Returns:
        ``firmware``, ``above_terrain``, ``end``, ``force`` (``False``, ``True`` or the
        reason), ``start_time`` (a timezone-aware ``datetime`` or ``None``) and
        ``geoid_undulation_m``.

    Raises:
        CliError: a ``--start-time`` that is not ISO 8601 with a time zone, a
            ``--geoid-m`` that is not finite or not in [-150, 150] m (the geoid lies within
            about -107 / +86 m of the ellipsoid).
    """
    geoid = args.geoid_m
    if geoid is not None and not (math.isfinite(geoid) and abs(geoid) <= 150.0):
        raise CliError(f"--geoid-m must be a finite undulation in [-150, 150] m (the geoid "
                       f"lies within about -107 / +86 m of the ellipsoid), got {geoid:g}")
    force = args.force
    if isinstance(force, str) and not force.strip():
        force = True  # `--force ""`: forced, without a reason
    return dict(firmware=args.firmware, above_terrain=args.above_terrain, end=args.end,
                force=force, start_time=_start_time(args.start_time),
                geoid_undulation_m=geoid)


def check_export_destination(path: str, format: str | None = None,
                             flag: str = "--out", format_flag: str | None = "--format") -> str:
    """The format of the mission file ``path``, after checking it can be written there.

    Runs :func:`uah_jax.geo.check_destination` (a known suffix or ``format``, an existing
    writable folder; nothing else), so a bad destination fails before any reading,
    forecasting or flying.

    Args:
        path: the mission file.
        format: a name of :data:`uah_jax.geo.FORMATS`, or ``None`` for the suffix's.
        flag: the option that gave ``path``, named in the message.
        format_flag: the command's option that picks a format, or ``None`` when it has
            none (the message then offers only the suffixes).

    Returns:
        The format name.

    Raises:
        CliError: a folder (not a file), an unknown suffix, a missing or unwritable folder.
    """
    from uah_jax.geo import check_destination

    if os.path.isdir(path):
        raise CliError(f"{flag} {path!r} is an existing folder: give a file name, e.g. "
                       f"{os.path.join(path, 'mission.plan')!r}")
    try:
        return check_destination(path, format)
    except OSError as e:
        msg = one_line(e.strerror or e)
        raise CliError(msg if repr(path) in msg else f"{flag} {path!r}: {msg}") from None
    except ValueError as e:  # the library's wording names its keyword; the CLI's is a flag
        msg = one_line(e)
        if format_flag is None:  # a command without --format: only the suffix can say
            msg = re.sub(r" or pass `format=` \(.*?\)", "", msg)
        msg = msg.replace("pass `format=`", f"give {format_flag}")
        raise CliError(msg if repr(path) in msg else f"{flag} {path!r}: {msg}") from None


def written(path: str, format: str) -> str:
    """``path`` as a ``wrote ...`` line names it, with the metadata file a ``.waypoints``
    export writes beside it (``PATH.json``: QGC WPL 110 text has no room for it)."""
    side = path + ".json"
    return f"{path} and {side}" if format == "waypoints" and os.path.isfile(side) else path


def parse_latlon(text: str, flag: str) -> tuple[float, ...]:
    """``"LAT,LON"`` or ``"LAT,LON,AGL"`` as floats, read strictly.

    Exactly two or three comma-separated finite numbers (spaces around them allowed);
    ranges are the library's to check (:func:`uah_jax.geo.geo_scenario` says when a
    latitude out of range looks swapped with the longitude).

    Args:
        text: the option's value.
        flag: the option, named in the message.

    Returns:
        ``(lat, lon)`` or ``(lat, lon, agl_m)``.

    Raises:
        CliError: anything else (``"10.5"``, ``"10.5;105"``, ``"nan,1"``, ``"1,2,3,4"``).

    Examples:
        >>> parse_latlon("-10.49, 105.61", "--start")
        (-10.49, 105.61)
    """
    parts = [p.strip() for p in text.split(",")]
    form = (f"{flag} {text!r}: give LAT,LON or LAT,LON,AGL (WGS84 degrees, then metres "
            "above the ground), e.g. -10.49,105.61,50")
    if len(parts) not in (2, 3) or not all(parts):
        raise CliError(form)
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise CliError(form) from None
    if not all(math.isfinite(v) for v in values):
        raise CliError(f"{flag} {text!r}: LAT, LON and AGL must be finite numbers")
    return values
