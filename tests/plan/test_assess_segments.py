"""assess on a hand-made path that crosses a threat only between two waypoints."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import uah_jax
from uah_jax import Scenario, TerrainSpec, Threat


def test_a_segment_through_a_zone_is_not_clear():
    """Catches 'clear' (and intrusions) judged at the waypoints only, not inside segments."""
    s = Scenario(name="flat", bounds=(0.0, 100.0, 0.0, 100.0, 0.0, 1000.0),
                 start=(0.0, 50.0, 100.0), target=(100.0, 50.0, 100.0), cell_km=1.0,
                 terrain=TerrainSpec(style="flat"),
                 threats=(Threat("gun", 25.0, 50.0, speed_kmh=0.0, radius_km=6.0),))
    p = uah_jax.make_problem(s, n_waypoints=1, segment_samples=4)
    # The only waypoint, p1 = (50, 50), is 25 km from the threat; the S -> p1 samples at
    # x = 10, 20, 30, 40 km are 15, 5, 5, 15 km from it (two inside R_max = 6 km), and the
    # segment itself runs through the threat's position: one segment intrudes, closest
    # approach 0 km.
    # Jitted: one program (~1 s to compile) instead of the op-by-op run of every
    # primitive (~7 s of small compilations); the same function of the same inputs.
    a = jax.jit(uah_jax.assess)(p, jnp.asarray([50.0, 100.0]))
    assert np.asarray(a.intrusions).tolist() == [1]
    assert float(a.closest[0]) == pytest.approx(0.0 - 6.0, abs=1e-5)
    assert bool(a.feasible) and not bool(a.clear) and not bool(a.success)
    assert not bool(a.sampled_clear)
