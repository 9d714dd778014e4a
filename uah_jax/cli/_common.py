"""Pieces every ``uah-jax`` command shares: loading a scenario, checking the output
folder, writing pictures, the cost table, and :class:`CliError` for user errors.

A command raises :class:`CliError` for anything the user can fix (a missing or invalid
scenario file, a bad option value, an output folder that cannot be written);
:func:`uah_jax.cli.main` prints it as one line, ``uah-jax: error: <message>``, and exits
with status 2. Any other exception is a bug and keeps its traceback.
"""

from __future__ import annotations

import os
import tempfile

from uah_jax import scenarios
from uah_jax.scenario import Scenario

__all__ = ["CliError", "command_parser", "add_out_option", "load_scenario", "check_out_dir",
           "write_png", "format_terms", "one_line"]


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
        if scenario.terrain.kind == "file":
            scenario.heights()  # read and check its DEM now, so its errors are the user's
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
        fd, probe = tempfile.mkstemp(dir=out, prefix=".uah-jax-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise CliError(f"cannot write to output folder {out!r}: {e.strerror or e}") from None
    return out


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
