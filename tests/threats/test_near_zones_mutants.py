"""The check's near pairs (``refresh_zones(..., near=...)``, ``docs/model.md`` §7) at the
edge ``tools/mutate.py`` found unpinned: a point timed exactly at a slice reads that
slice and the next one (``distance_at``'s linear reading, weight 0 on the next), so both
must be computed, not only the slice within one of its time."""

import jax
import numpy as np

from uah_jax.scenario import Scenario, TerrainSpec, Threat
from uah_jax.threats.forecast.api import refresh_zones
from uah_jax.threats.forecast.inputs import prepare_forecast
from uah_jax.threats.motion import initial_states

SC = Scenario(name="near", bounds=(0.0, 60.0, 0.0, 60.0, 0.0, 1000.0),
              start=(2.0, 30.0, 300.0), target=(58.0, 30.0, 300.0), cell_km=1.0,
              terrain=TerrainSpec(style="flat"),
              threats=(Threat("gun", 30.0, 20.0, heading_deg=90, radius_km=6.0),))
OPTS = dict(particles=32, crop_cells=40, distance_rows=30, dt_h=2.0 / 60.0, sigma=2.0)
HORIZON = 0.4
KEY = jax.random.key(5)


def test_points_at_slice_times_answer_as_the_full_forecast():
    prepared = prepare_forecast(SC, HORIZON, **OPTS)
    states = initial_states(SC)
    full = refresh_zones(KEY, prepared, 0.1, states, live_h=HORIZON)
    times = np.asarray(full.times)  # float32 slice times
    # Each point on a slice's time (the float32 value itself), at the gun's start: the
    # zone is near it at every slice, and its fractional slice index is an integer.
    j = np.arange(1, len(times) - 1)
    t = times[j]
    ts = (t - times[0]) / (times[1] - times[0])
    assert np.any(ts == np.floor(ts))  # some points sit exactly on a slice
    q = np.tile([[30.0, 20.0, 300.0]], (len(t), 1))
    d_full = np.asarray(full.distance_at(q[:, 0], q[:, 1], t))
    assert np.all(np.isfinite(d_full))  # both slices around each point have zones
    # one point at a time: a neighbouring point must not supply the slice it needs
    for p in range(len(t)):
        lazy = refresh_zones(KEY, prepared, 0.1, states, live_h=HORIZON,
                             near=(q[p:p + 1], t[p:p + 1]))
        d = np.asarray(lazy.distance_at(q[p:p + 1, 0], q[p:p + 1, 1], t[p:p + 1]))
        np.testing.assert_array_equal(d, d_full[:, p:p + 1], err_msg=f"slice {j[p]}")
        np.testing.assert_array_equal(np.asarray(lazy.near_distance), d_full[:, p:p + 1])
