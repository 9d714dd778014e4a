"""Worlds the forecast gets wrong (``truth=``) in the drivers: ``fly``, ``fly_many`` and
``evaluate_plans`` realise the same mismatched worlds, and the model's worlds are
unchanged."""

import jax
import numpy as np
import pytest
from helpers import SMALL_FORECAST, jittered_line_planner

from uah_jax.mission import evaluate_plans, fly, fly_many, world_keys
from uah_jax.scenario import Scenario, TerrainSpec, Threat

FOPTS = SMALL_FORECAST
_planner = jax.jit(jittered_line_planner({"n": 0}))
SC = Scenario(name="tiny", bounds=(0.0, 60.0, 0.0, 60.0, 0.0, 1000.0),
              start=(2.0, 30.0, 300.0), target=(58.0, 30.0, 300.0), cell_km=1.0,
              terrain=TerrainSpec(style="flat"),
              threats=(Threat("gun", 30.0, 20.0, heading_deg=90, radius_km=8.0),
                       Threat("radar", 20.0, 45.0, heading_deg=270, radius_km=10.0)))
WK = world_keys(0, 4)
OPTS = dict(planner=_planner, n_waypoints=5, forecast_options=FOPTS)


@pytest.mark.parametrize("truth", ["pursuit", {"speed_factor": 1.6, "turn_factor": 0.2}])
def test_evaluate_plans_sees_the_mismatched_worlds_fly_sees(truth):
    """A fixed plan flown by ``fly`` (strategy static) in a pursuing or faster world has
    the exposure ``evaluate_plans`` computes for it: the UAH's position at every motion
    step's start, and the scaled speeds, reach both the same way."""
    ms = [fly(jax.random.key(0), SC, strategy="static", world_key=WK[i], truth=truth,
              **OPTS) for i in (0, 2)]
    e = evaluate_plans(WK, SC, [ms[0].plans[0].waypoints], dt_h=FOPTS["dt_h"],
                       truth=truth)[0]
    model = evaluate_plans(WK, SC, [ms[0].plans[0].waypoints], dt_h=FOPTS["dt_h"])[0]
    for m, i in zip(ms, (0, 2)):
        assert e["time_h"][i] == pytest.approx(m.exposure["time_h"], abs=1e-6)
        np.testing.assert_allclose(e["margin_km"][i], m.exposure["margin_km"], atol=1e-4)
    assert m.options["truth"] is not None
    # the mismatch changes the worlds
    assert not np.allclose(e["margin_km"], model["margin_km"])


def test_pursuers_come_closer():
    """Threats that always turn toward the helicopter come closer to a fixed plan, on
    average over worlds, than the model's threats; with ``pursue=1`` the roulette is
    never drawn, so every world is the same."""
    wps = fly(jax.random.key(0), SC, strategy="static", world_key=WK[0],
              **OPTS).plans[0].waypoints
    wk = world_keys(1, 64)
    near = evaluate_plans(wk, SC, [wps], dt_h=FOPTS["dt_h"], truth={"pursue": 1.0})[0]
    far = evaluate_plans(wk, SC, [wps], dt_h=FOPTS["dt_h"])[0]
    assert np.mean(near["margin_km"][:, 0]) < np.mean(far["margin_km"][:, 0])
    assert np.all(near["margin_km"] == near["margin_km"][0])
    assert np.std(far["margin_km"][:, 0]) > 0.5


def test_model_truth_is_todays_world():
    a = fly(jax.random.key(0), SC, strategy="static", world_key=WK[1], **OPTS)
    b = fly(jax.random.key(0), SC, strategy="static", world_key=WK[1], truth="model", **OPTS)
    np.testing.assert_array_equal(a.threat_xy, b.threat_xy)
    assert a.options["truth"] is None


def test_fly_many_flies_the_mismatched_worlds_fly_flies():
    r = fly_many(jax.random.key(0), SC, WK[:2], strategy="replan", truth="pursuit",
                 records=True, **OPTS)
    for i in range(2):
        m = fly(jax.random.key(0), SC, strategy="replan", world_key=WK[i], truth="pursuit",
                **OPTS)
        np.testing.assert_array_equal(m.threat_xy, r.missions[i].threat_xy)
        assert m.exposure["time_h"] == r.time_h[i]


def test_bad_truth_is_refused():
    with pytest.raises(ValueError, match="truth"):
        fly(jax.random.key(0), SC, truth="psychic", **OPTS)
