"""The library's one atomic file writer and one JSON conversion.

Every file the library writes (mission records, exports, study tables, timing JSON)
goes through :func:`atomic_write`: the bytes go to a fresh temporary file in the target's
folder, are flushed to disk, and replace the target in one ``os.replace``, so a crash or
a Ctrl-C never leaves a half-written file at ``path`` (the previous file, if any,
survives). The temporary file is created with the same permissions an ordinary
``open(path, "w")`` would give (``0o666`` less the umask), so the result does not
inherit ``mkstemp``'s private ``0o600``.

:func:`to_jsonable` turns the values the library records (dataclasses, NumPy arrays and
scalars, tuples, paths, non-finite floats) into plain JSON values: strict JSON, with
``NaN`` as ``null`` and infinities as the strings ``"inf"`` / ``"-inf"``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import secrets
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

__all__ = ["atomic_write", "to_jsonable", "write_json"]


def atomic_write(path, data: str | bytes | Callable[[IO[bytes]], Any], *,
                 make_parents: bool = False) -> str:
    """Writes ``data`` to ``path`` atomically.

    Args:
        path: the file to write (str or path-like).
        data: text (written as UTF-8 with ``\\n`` line ends), bytes, or a callable
            ``write(fh)`` given the open binary file (e.g. ``np.savez`` or ``savefig``).
        make_parents: create missing parent folders; otherwise a missing folder is an
            error that names ``path``.

    Returns:
        ``path`` as a string.

    Raises:
        OSError: the folder is missing or not writable (the message names ``path``,
            not the temporary file); nothing is left behind.
    """
    path = os.fspath(path)
    folder, name = os.path.split(os.path.abspath(path))
    if make_parents:
        os.makedirs(folder, exist_ok=True)
    elif not os.path.isdir(folder):
        raise FileNotFoundError(f"cannot write {path!r}: the folder {folder!r} does not exist")
    tmp = os.path.join(folder, f".{name}.{os.getpid()}.{secrets.token_hex(4)}.part")
    try:
        fh = open(tmp, "xb")  # noqa: SIM115  (closed below; opened before the try's body)
    except OSError as e:
        raise type(e)(e.errno, f"cannot write {path!r}: {e.strerror}") from e
    try:
        with fh:
            if callable(data):
                data(fh)
            else:
                fh.write(data.encode("utf-8") if isinstance(data, str) else bytes(data))
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def to_jsonable(value: Any) -> Any:
    """``value`` as plain JSON values (see the module docstring)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if hasattr(value, "__array__") and not isinstance(value, (str, bytes)):
        import numpy as np

        a = np.asarray(value)
        return to_jsonable(a.tolist()) if a.ndim else to_jsonable(a.item())
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        if math.isfinite(value):
            return value
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, Path):
        return str(value)
    try:  # NumPy scalars and the like
        return to_jsonable(value.item())
    except AttributeError:
        raise TypeError(f"not JSON serialisable: {type(value).__name__}") from None


def write_json(path, obj: Any, *, indent: int = 1, make_parents: bool = False) -> str:
    """Writes ``to_jsonable(obj)`` as indented strict JSON to ``path`` atomically."""
    text = json.dumps(to_jsonable(obj), indent=indent, allow_nan=False) + "\n"
    return atomic_write(path, text, make_parents=make_parents)
