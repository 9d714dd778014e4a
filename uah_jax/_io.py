"""The library's one atomic file writer and one JSON conversion.

Every file the library writes (mission records, exports, study tables, timing JSON)
goes through :func:`atomic_write`: the bytes go to a fresh temporary file in the target's
folder, are flushed to disk, and replace the target in one ``os.replace``, so a crash or
a Ctrl-C never leaves a half-written file at ``path`` (the previous file, if any,
survives), and a failed write leaves neither a partial file nor the temporary one.

Permissions: the temporary file is private (``0o600``) while it is written, and is given
``0o666 & ~umask`` just before the rename: the mode an ordinary ``open(path, "w")``
gives, so an exported mission or a picture is as readable as any other file the user
makes (a rename keeps the temporary file's mode, which is how exports ended up
``0o600``). The umask is read from ``/proc/self/status`` where the kernel reports it
(Linux >= 4.7): reading it with ``os.umask`` means setting it, and between the two calls
every other thread of the process would create its files with the temporary value; the
two-call read is the fallback elsewhere (:func:`current_umask`).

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

__all__ = ["atomic_write", "to_jsonable", "write_json", "current_umask"]


def current_umask() -> int:
    """The process's file-mode creation mask, read without changing it where possible.

    ``/proc/self/status`` has a ``Umask:`` line on Linux >= 4.7; elsewhere the mask is
    read by setting it and putting it back at once (``os.umask`` has no read-only form),
    which is process-wide for that instant.
    """
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write(path, data: str | bytes | Callable[[IO[bytes]], Any], *,
                 make_parents: bool = False) -> str:
    """Writes ``data`` to ``path`` atomically, with the user's default file mode.

    Args:
        path: the file to write (str or path-like).
        data: text (written as UTF-8 with ``\\n`` line ends), bytes, or a callable
            ``write(fh)`` given the open binary file (e.g. ``np.savez`` or ``savefig``).
        make_parents: create missing parent folders; otherwise a missing folder is an
            error that names ``path``.

    Returns:
        ``path`` as a string. The file has mode ``0o666 & ~umask`` (module docstring).

    Raises:
        OSError: the folder is missing or not writable (the message names ``path``,
            not the temporary file); nothing is left behind. Whatever ``data`` raises
            (nothing is left behind either).
    """
    path = os.fspath(path)
    folder, name = os.path.split(os.path.abspath(path))
    if make_parents:
        os.makedirs(folder, exist_ok=True)
    elif not os.path.isdir(folder):
        raise FileNotFoundError(f"cannot write {path!r}: the folder {folder!r} does not exist")
    tmp = os.path.join(folder, f".{name}.{os.getpid()}.{secrets.token_hex(4)}.part")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0),
                     0o600)
    except OSError as e:
        raise type(e)(e.errno, f"cannot write {path!r}: {e.strerror}") from e
    try:
        with os.fdopen(fd, "wb") as fh:
            if callable(data):
                data(fh)
            else:
                fh.write(data.encode("utf-8") if isinstance(data, str) else bytes(data))
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~current_umask())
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
