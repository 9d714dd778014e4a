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
    """A context manager that sums JAX's compilation time while open, with timed sections.

    Examples:
        >>> with CompileClock() as clock:
        ...     with clock.section() as t:
        ...         jax.block_until_ready(f(x))
        >>> t.run_s, t.compile_s
    """

    def __init__(self):
        self.compile_s = 0.0

    def _listen(self, event, duration, **_):
        if event in COMPILE_EVENTS:
            self.compile_s += duration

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
        t0, c0 = time.perf_counter(), self.compile_s
        try:
            yield out
        finally:
            wall = time.perf_counter() - t0
            out.compile_s = min(self.compile_s - c0, wall)
            out.run_s = wall - out.compile_s


class _Section:
    run_s: float = 0.0
    compile_s: float = 0.0
