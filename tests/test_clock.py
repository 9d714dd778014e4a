"""`CompileClock`: compilation time is the union of JAX's (nested) compile-event intervals."""

import jax
import jax.numpy as jnp
import pytest

from uah_jax import _clock
from uah_jax._clock import COMPILE_EVENTS, CompileClock

TRACE, LOWER, BACKEND = COMPILE_EVENTS


def _feed(clock, monkeypatch, events):
    """events: (end_time, event, duration), delivered in end-time order."""
    for end, name, dur in events:
        monkeypatch.setattr(_clock.time, "perf_counter", lambda end=end: end)
        clock._listen(name, dur)


def test_nested_and_overlapping_events_count_once(monkeypatch):
    clock = CompileClock()
    # inner trace [1, 2], inner trace [2.5, 3], outer trace [0.5, 4] (contains both),
    # lowering [4, 5] (adjacent), backend compile [6, 8], an unrelated event ignored
    _feed(clock, monkeypatch, [(2.0, TRACE, 1.0), (3.0, TRACE, 0.5), (4.0, TRACE, 3.5),
                               (5.0, LOWER, 1.0), (8.0, BACKEND, 2.0),
                               (9.0, "/jax/other", 5.0)])
    # union: [0.5, 5] + [6, 8] = 4.5 + 2 = 6.5 (the plain sum would be 8.0)
    assert clock.compile_s == pytest.approx(6.5)
    assert clock.compile_between(0.0, 10.0) == pytest.approx(6.5)
    assert clock.compile_between(4.5, 7.0) == pytest.approx(0.5 + 1.0)
    assert clock.compile_between(8.5, 10.0) == 0.0


def test_section_splits_a_first_call_into_compile_and_run():
    inner = jax.jit(lambda x: jnp.sin(x) * 2.0)
    outer = jax.jit(lambda x: inner(x) + inner(x + 1.0))
    with CompileClock() as clock, clock.section() as t:
        jax.block_until_ready(outer(jnp.arange(8.0)))
    assert t.compile_s > 0.0 and t.run_s >= 0.0
    with clock.section() as warm:
        jax.block_until_ready(outer(jnp.arange(8.0)))
    assert warm.compile_s == 0.0
