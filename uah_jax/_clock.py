"""Wall-clock timing that separates JAX's compilation from the run (used by the mission
driver's timers and the study's cells).

JAX reports the time it spends tracing, lowering and compiling through
``jax.monitoring`` duration events; :class:`CompileClock` listens to them while it is
open, so a timed section's wall time splits into *run* and *compile* parts without
running anything twice.
"""

from __future__ import annotations

import contextlib
import time

import jax

__all__ = ["COMPILE_EVENTS", "CompileClock"]

#: The ``jax.monitoring`` duration events counted as compilation.
COMPILE_EVENTS = ("/jax/core/compile/jaxpr_trace_duration",
                  "/jax/core/compile/jaxpr_to_mlir_module_duration",
                  "/jax/core/compile/backend_compile_duration")


class CompileClock:
    """A context manager that measures JAX's compilation time while open, with timed
    sections.

    Each event is the interval ``[now - duration, now]`` (listeners run when the phase
    ends). Traces nest — tracing an outer ``jit`` traces the inner ones, each reporting
    its own duration inside the outer's — so compilation time is the length of the
    *union* of the intervals, not their sum (the sum counted nested traces twice and
    could exceed the wall time of a first call).

    Examples:
        >>> with CompileClock() as clock:
        ...     with clock.section() as t:
        ...         jax.block_until_ready(f(x))
        >>> t.run_s, t.compile_s
    """

    def __init__(self):
        self.compile_s = 0.0
        self._spans: list[list[float]] = []  # disjoint [start, end], in time order

    def _listen(self, event, duration, **_):
        if event not in COMPILE_EVENTS:
            return
        end = time.perf_counter()
        start = end - float(duration)
        spans = self._spans
        while spans and spans[-1][1] >= start:  # overlaps (nested or adjacent): merge
            s0, e0 = spans.pop()
            self.compile_s -= e0 - s0
            start, end = min(start, s0), max(end, e0)
        spans.append([start, end])
        self.compile_s += end - start

    def compile_between(self, t0: float, t1: float) -> float:
        """Compilation time (s) inside the wall-clock window ``[t0, t1]``
        (``time.perf_counter`` values)."""
        total = 0.0
        for s0, e0 in reversed(self._spans):
            if e0 < t0:
                break
            total += max(0.0, min(e0, t1) - max(s0, t0))
        return total

    def __enter__(self):
        jax.monitoring.register_event_duration_secs_listener(self._listen)
        return self

    def __exit__(self, *exc):
        jax.monitoring.unregister_event_duration_listener(self._listen)
        return False

    @contextlib.contextmanager
    def section(self):
        """Times the block: the yielded object gets ``run_s`` (wall minus compilation)
        and ``compile_s`` when the block ends."""
        out = _Section()
        t0 = time.perf_counter()
        try:
            yield out
        finally:
            t1 = time.perf_counter()
            out.compile_s = min(self.compile_between(t0, t1), t1 - t0)
            out.run_s = (t1 - t0) - out.compile_s


class _Section:
    run_s: float = 0.0
    compile_s: float = 0.0
