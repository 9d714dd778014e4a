"""The on-disk cache of compiled programs (JAX's persistent compilation cache).

On a CPU most of a short run's time is compilation: each optimiser, planner and cost
is an XLA program of a few seconds, compiled again in every new process. With the cache
on, a program compiled once (same code, shapes, options, JAX version and machine) is
loaded from disk the next time: a second ``uah-jax plan map1`` or a re-executed notebook
skips its compilations. Results are unchanged: a loaded program is the very executable
that compiling would give.

The ``uah-jax`` command line turns it on by default (``--no-cache`` or
``UAH_JAX_CACHE=off`` turn it off); library code never does it by itself: call
:func:`enable_compilation_cache` (the notebooks do, in their first cell).

Only point the cache at a folder that only you can write to: JAX runs what it loads
from there (https://docs.jax.dev/en/latest/persistent_compilation_cache.html).
"""

from __future__ import annotations

import os
import pathlib

import jax
from jax.experimental.compilation_cache import compilation_cache

__all__ = ["enable_compilation_cache", "default_cache_dir", "CACHE_ENV"]

#: Environment variable: a folder for the cache, or ``off`` (also ``0``, ``false``,
#: ``no``, ``none``) to keep it off.
CACHE_ENV = "UAH_JAX_CACHE"
_OFF = {"off", "0", "false", "no", "none"}


def default_cache_dir() -> pathlib.Path:
    """``$XDG_CACHE_HOME/uah_jax/xla`` (``~/.cache/uah_jax/xla`` when unset)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return pathlib.Path(base) / "uah_jax" / "xla"


def enable_compilation_cache(path: str | os.PathLike | None = None, *,
                             min_compile_seconds: float = 0.5) -> pathlib.Path | None:
    """Turns on JAX's persistent compilation cache for this process.

    Call it early (at the top of a script or notebook): programs compiled before it are
    not stored. The folder grows by about 0.5 MB per program (a full ``uah-jax bench``
    stores ~60); delete it to clear it.

    Args:
        path: the cache folder. ``None``: ``$UAH_JAX_CACHE`` if set (``off`` there
            keeps the cache off), else a folder JAX was already given
            (``JAX_COMPILATION_CACHE_DIR``), else :func:`default_cache_dir`.
        min_compile_seconds: programs that compile faster are not stored.

    Returns:
        The cache folder, or ``None`` when ``$UAH_JAX_CACHE`` turned it off.

    Raises:
        ValueError: ``min_compile_seconds`` < 0.
    """
    if not min_compile_seconds >= 0:
        raise ValueError(f"`min_compile_seconds` (={min_compile_seconds!r}) must be >= 0")
    if path is None:
        env = os.environ.get(CACHE_ENV, "").strip()
        if env.lower() in _OFF and env:
            return None
        path = env or jax.config.jax_compilation_cache_dir or default_cache_dir()
    folder = pathlib.Path(path).expanduser().resolve()
    folder.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_seconds))
    compilation_cache.reset_cache()  # JAX reads the folder at its next compilation
    return folder
