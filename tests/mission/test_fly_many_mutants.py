"""The many-world driver's behaviours that ``tools/mutate.py`` found unpinned
(``docs/model.md`` §7, "Many worlds at once"): a world that runs out of control steps
before T (``max_steps``) is recorded as ``fly`` records it, ``"step-limit"``, not
arrived; the per-world exposure is in minutes (the fly_many tests' worlds are never
exposed, so 0 × 60 = 0 there)."""

import jax
import numpy as np
import pytest

from uah_jax.mission import ManyMissions, fly, fly_many, recommended_planner, world_keys
from uah_jax.scenario import Scenario, TerrainSpec, Threat

# 56 km at 200 km/h: 30 control steps to T (docs/model.md §11), so 2 steps stop short.
LINE = Scenario(name="line", bounds=(0.0, 60.0, 0.0, 60.0, 0.0, 1000.0),
                start=(2.0, 30.0, 300.0), target=(58.0, 30.0, 300.0), cell_km=1.0,
                terrain=TerrainSpec(style="flat"),
                threats=(Threat("radar", 20.0, 50.0, speed_kmh=0.0, radius_km=6.0),))
OPTS = dict(n_waypoints=5, forecast_options=dict(particles=16, crop_cells=40,
                                                 distance_rows=40), max_steps=2)
KEY = jax.random.key(3)


def test_a_world_stopped_by_the_step_limit_is_step_limit():
    planner = recommended_planner(colony_size=10, max_evals=300)
    wk = world_keys(7, 2)
    lone = fly(KEY, LINE, world_key=wk[0], planner=planner, **OPTS)
    assert lone.status == "step-limit"
    r = fly_many(KEY, LINE, wk, planner=planner, records=True, **OPTS)
    assert r.status == ["step-limit", "step-limit"]
    assert [m.status for m in r.missions] == ["step-limit", "step-limit"]
    np.testing.assert_array_equal(r.arrived, [False, False])
    np.testing.assert_array_equal(r.steps, [2, 2])
    assert r.summary()["arrived"] == 0.0
    # the flown track is fly's, and it stops short of T (by 28 of the 30 steps, ~52 km)
    np.testing.assert_array_equal(r.missions[0].track_xyz, lone.track_xyz)
    np.testing.assert_array_equal(r.missions[0].track_t, lone.track_t)
    assert np.hypot(*(lone.track_xyz[-1, :2] - np.asarray(LINE.target[:2]))) > 40.0


def test_per_world_exposure_is_in_minutes():
    """``per_world`` (the paired table's input) and ``summary`` give the exposure time
    in minutes: 0.05 h = 3 min (the test flights above are never exposed)."""
    w = 3
    r = ManyMissions(
        strategy="replan", options={}, time_h=np.array([0.05, 0.0, 0.25]),
        distance_km=np.array([10.0, 0.0, 50.0]), length_km=np.array([60.0, 58.0, 70.0]),
        replans=np.array([1, 0, 2]), steps=np.array([9, 9, 10]),
        arrived=np.ones(w, bool), status=["complete"] * w, plans_ok=np.ones(w, bool),
        compute_s=np.array([1.0, 0.5, 2.0]), time_per_threat_h=np.zeros((w, 1)),
        closest_km=np.zeros((w, 1)), margin_km=np.zeros((w, 1)), kinds=["gun"],
        radius=np.array([6.0]), timings={"total": 3.0})
    pw = r.per_world()
    np.testing.assert_allclose(pw["exposure_min"], [3.0, 0.0, 15.0], rtol=1e-12)
    np.testing.assert_array_equal(pw["exposure_km"], [10.0, 0.0, 50.0])
    assert r.summary()["exposure_min"] == pytest.approx(6.0, rel=1e-12)
    assert r.summary()["frac_exposed"] == pytest.approx(2 / 3)
