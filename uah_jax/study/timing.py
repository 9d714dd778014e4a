"""Timing, summary and JSON helpers shared by the study and every ``benchmarks/`` script.

One place for: median wall time after a warm-up (blocked on JAX's asynchronous
dispatch), quantile summaries, the machine description that goes with every figure,
and atomic JSON writing (a temporary file in the same folder, then ``os.replace``, so an
interrupted run never leaves a half-written file).
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from uah_jax._checks import check_int
from uah_jax._io import atomic_write, to_jsonable

__all__ = ["Timing", "timed", "quantiles", "machine", "write_json", "write_text"]


class Timing(NamedTuple):
    """Wall times of one function, s.

    Attributes:
        median: median over the timed runs (the figure to quote).
        runs: every timed run.
        first: the first call (compilation included), or ``nan`` without warm-up.
        value: the function's result from the last run.
    """

    median: float
    runs: list
    first: float
    value: Any


def timed(fn: Callable, *args, repeats: int = 5, warmup: int = 1, min_time: float = 0.0,
          **kwargs) -> Timing:
    """Median wall time of ``fn(*args, **kwargs)``, blocked until its arrays are ready.

    Args:
        fn: the function to time.
        *args, **kwargs: its arguments.
        repeats: timed runs (>= 1).
        warmup: untimed runs first (compilation); the first one's time is kept as
            :attr:`Timing.first`.
        min_time: each timed run repeats the call until this many seconds have passed
            and records the time per call (for calls too short to time one by one).

    Returns:
        :class:`Timing` (times per call).
    """
    import jax

    check_int("repeats", repeats, 1)
    first = float("nan")
    value = None
    for i in range(max(0, warmup)):
        t0 = time.perf_counter()
        value = jax.block_until_ready(fn(*args, **kwargs))
        if i == 0:
            first = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        calls, t0 = 0, time.perf_counter()
        while True:
            value = jax.block_until_ready(fn(*args, **kwargs))
            calls += 1
            dt = time.perf_counter() - t0
            if dt >= min_time:
                break
        runs.append(dt / calls)
    return Timing(statistics.median(runs), runs, first, value)


def quantiles(x) -> dict:
    """Median, quartiles, IQR, mean, std, min and max of ``x`` (NaNs ignored), as floats."""
    x = np.asarray(x, dtype=np.float64).ravel()
    x = x[~np.isnan(x)]
    if x.size == 0:
        nan = float("nan")
        return dict(median=nan, q25=nan, q75=nan, iqr=nan, mean=nan, std=nan, min=nan,
                    max=nan, n=0)
    q25, q50, q75 = np.percentile(x, [25, 50, 75])
    return dict(median=float(q50), q25=float(q25), q75=float(q75), iqr=float(q75 - q25),
                mean=float(x.mean()), std=float(x.std(ddof=1)) if x.size > 1 else 0.0,
                min=float(x.min()), max=float(x.max()), n=int(x.size))


def machine() -> dict:
    """The machine a figure was measured on: platform, CPU count, JAX version, devices."""
    import jax

    return dict(platform=platform.platform(), processor=platform.processor(),
                cpus=os.cpu_count(), python=platform.python_version(), jax=jax.__version__,
                devices=[str(d) for d in jax.devices()])


def write_text(path, text: str) -> Path:
    """Writes ``text`` to ``path`` atomically (:func:`uah_jax._io.atomic_write`), creating
    missing parent folders."""
    atomic_write(path, text, make_parents=True)
    return Path(path)


def write_json(path, obj) -> Path:
    """Writes ``obj`` as indented JSON to ``path`` atomically; NumPy values and paths
    become plain JSON values (:func:`uah_jax._io.to_jsonable`).

    Python floats keep JSON's ``NaN`` / ``Infinity``: a study reads its cells' summaries
    back as floats when it resumes.
    """
    return write_text(path, json.dumps(obj, indent=1, default=to_jsonable) + "\n")
