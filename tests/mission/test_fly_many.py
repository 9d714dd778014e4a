"""The many-world driver (``uah_jax.mission.fly_many``): every world's record is what
``fly`` records for it, the per-world arrays are those records' measures, and batching,
chunking, devices and interrupts keep that."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import CROSS_WITH_RADAR

from uah_jax.mission import (
    ManyMissions,
    exposure_of,
    fly,
    fly_many,
    paired_comparison,
    recommended_planner,
    world_keys,
)

FOPTS = dict(particles=16, crop_cells=40, distance_rows=40)
CROSS = CROSS_WITH_RADAR  # most worlds replan, some at the same step
PLANNER = dict(colony_size=10, max_evals=300)
OPTS = dict(n_waypoints=5, forecast_options=FOPTS, warn_confirm=1)
KEY = jax.random.key(3)
N = 5


def _planner():
    return recommended_planner(**PLANNER)


@pytest.fixture(scope="module")
def wk():
    return world_keys(7, N)


@pytest.fixture(scope="module")
def one_by_one(wk):
    """``fly`` in each world, one after the other."""
    return [fly(KEY, CROSS, world_key=wk[i], planner=_planner(), **OPTS) for i in range(N)]


@pytest.fixture(scope="module")
def many(wk):
    return fly_many(KEY, CROSS, wk, planner=_planner(), records=True, **OPTS)


def _same_mission(a, b):
    assert a.status == b.status
    assert a.n_replans == b.n_replans
    np.testing.assert_array_equal(a.track_t, b.track_t)
    np.testing.assert_array_equal(a.track_xyz, b.track_xyz)
    np.testing.assert_array_equal(a.threat_xy, b.threat_xy)
    np.testing.assert_array_equal(a.observed_xy, b.observed_xy)
    for pa, pb in zip(a.plans, b.plans):
        assert pa.t0_h == pb.t0_h and pa.kept_previous == pb.kept_previous
        np.testing.assert_array_equal(pa.E, pb.E)
        np.testing.assert_array_equal(pa.start, pb.start)
    assert a.exposure["time_h"] == b.exposure["time_h"]
    np.testing.assert_array_equal(a.exposure["closest_km"], b.exposure["closest_km"])


def test_every_world_is_what_fly_flies(one_by_one, many):
    """Bit for bit, world by world: plans (the shared pre-plan and every replan), track,
    threats, observations, exposure."""
    assert many.n_worlds == N and len(many.missions) == N
    assert sum(m.n_replans for m in one_by_one) >= 2  # the comparison covers replans
    for a, b in zip(one_by_one, many.missions):
        _same_mission(a, b)


def test_per_world_arrays_are_the_records_measures(one_by_one, many):
    """Each per-world array against the record ``fly`` returns, measured independently:
    exposure, length (the track's own 3-D polyline length), replans, steps, success."""
    for i, m in enumerate(one_by_one):
        d = np.diff(m.track_xyz, axis=0) * np.array([1.0, 1.0, 1e-3])
        assert many.length_km[i] == pytest.approx(np.sqrt((d**2).sum(-1)).sum(), rel=1e-12)
        assert many.time_h[i] == m.exposure["time_h"]
        assert many.distance_km[i] == m.exposure["distance_km"]
        assert many.replans[i] == len(m.plans) - 1
        assert many.steps[i] == len(m.threat_t) - 1
        assert many.arrived[i] == (m.status == "complete")
        assert many.plans_ok[i] == all(p.success for p in m.plans)
        np.testing.assert_array_equal(many.margin_km[i], m.exposure["margin_km"])
    pw = many.per_world()
    np.testing.assert_array_equal(pw["exposure_min"], many.time_h * 60)
    assert set(pw) == {"exposure_min", "exposure_km", "length_km", "replans", "compute_s"}
    assert np.all(many.compute_s > 0)
    # the exposure recomputed from a record equals the one reported
    assert exposure_of(many.missions[0])["time_h"] == many.time_h[0]


def test_a_world_does_not_depend_on_the_others(wk, many):
    """World 3 alone, and the worlds in chunks of 2 in reverse order, give the same
    results bit for bit."""
    alone = fly_many(KEY, CROSS, wk[3:4], planner=_planner(), **OPTS)
    assert alone.time_h[0] == many.time_h[3] and alone.length_km[0] == many.length_km[3]
    rev = fly_many(KEY, CROSS, wk[::-1], planner=_planner(), chunk_worlds=2, **OPTS)
    np.testing.assert_array_equal(rev.length_km[::-1], many.length_km)
    np.testing.assert_array_equal(rev.time_h[::-1], many.time_h)
    np.testing.assert_array_equal(rev.replans[::-1], many.replans)


def test_batched_replans_equal_lone_ones_to_rounding(wk, many):
    """``replan_batch > 1`` solves a step's replans together; each batched plan is the
    lone plan of the same problem to float32 rounding (checked on the planner's batch
    form directly), and the run still gives one consistent record per world."""
    calls = []
    pl = _planner()
    inner = pl.many

    def counting(keys, problems):
        calls.append(keys.shape[0])
        return inner(keys, problems)

    pl = type(pl)(pl.algo, pl.options, pl.fn, counting)
    r = fly_many(KEY, CROSS, wk, planner=pl, replan_batch=4, records=True, **OPTS)
    assert calls and all(c in (2, 4) for c in calls)
    for m, t in zip(r.missions, r.time_h):
        assert exposure_of(m)["time_h"] == t
    # the batch form against the lone planner, on the problems of one step
    from uah_jax.cost.problem import make_problem

    field = r.missions[0].plans[0]  # any record: we only need two distinct problems
    del field
    probs = [make_problem(CROSS, n_waypoints=5, t0=0.1 * i,
                          start=np.array([2.0 + 4 * i, 30.0 - i, 300.0])) for i in range(2)]
    keys = [jax.random.fold_in(KEY, i) for i in range(2)]
    lone = [np.asarray(_planner()(k, p).E) for k, p in zip(keys, probs)]
    stacked = jax.tree.map(lambda *a: jnp.stack(a), *probs)
    both = np.asarray(_planner().many(jnp.stack(keys), stacked).E)
    span = np.asarray(probs[0].upper - probs[0].lower)
    for i in range(2):
        assert np.max(np.abs(both[i] - lone[i]) / span) < 1e-3


def test_paired_table_of_two_strategies(wk, many):
    """The per-world measures of two strategies flown in the same worlds feed the paired
    comparison."""
    static = fly_many(KEY, CROSS, wk, strategy="static", planner=_planner(), **OPTS)
    assert np.all(static.replans == 0)
    cmp = paired_comparison({"static": static.per_world(), "replan": many.per_world()})
    text = cmp.table()
    assert "static" in text and "replan" in text and f"{N} worlds" in text


def test_round_trip_and_summary(many, tmp_path):
    d = many.to_dict()
    json.dumps(d, allow_nan=False)
    back = ManyMissions.from_dict(json.loads(json.dumps(d)))
    for name in ("time_h", "length_km", "replans", "closest_km", "margin_km", "arrived"):
        np.testing.assert_array_equal(getattr(back, name), getattr(many, name))
    assert back.missions is None and back.status == many.status
    s = many.summary()
    assert s["worlds"] == N and s["length_km"] == pytest.approx(np.mean(many.length_km))
    assert "worlds" in many.table()
    p = many.save(tmp_path / "r.json")
    assert ManyMissions.from_dict(json.loads(open(p).read())).n_worlds == N


def test_devices_one_and_all(wk, many):
    r = fly_many(KEY, CROSS, wk[:2], planner=_planner(), devices="all", **OPTS)
    np.testing.assert_array_equal(r.length_km, many.length_km[:2])
    r1 = fly_many(KEY, CROSS, wk[:2], planner=_planner(), devices=1, **OPTS)
    np.testing.assert_array_equal(r1.time_h, many.time_h[:2])


def test_an_interrupt_keeps_what_was_flown(wk):
    """A Ctrl-C during the run (here from the progress callback after 3 steps) ends it
    with every world's record so far, marked interrupted."""
    seen = []

    def progress(step, max_steps, done, n):
        seen.append(step)
        if step == 3:
            raise KeyboardInterrupt

    r = fly_many(KEY, CROSS, wk[:2], planner=_planner(), progress=progress, records=True,
                 **OPTS)
    assert seen == [1, 2, 3]
    assert r.status == ["interrupted", "interrupted"]
    assert all(len(m.threat_t) == 4 for m in r.missions)  # t = 0 and 3 steps


@pytest.mark.parametrize("bad, err, match", [
    (lambda wk: wk[:0], ValueError, "empty"),
    (lambda wk: jnp.zeros((2, 2)), TypeError, "typed PRNG keys"),
    (lambda wk: wk.reshape((1, -1)), ValueError, "1-D"),
])
def test_bad_world_keys(wk, bad, err, match):
    with pytest.raises(err, match=match):
        fly_many(KEY, CROSS, bad(wk), **OPTS)


def test_bad_options(wk):
    with pytest.raises(ValueError, match="replan_batch"):
        fly_many(KEY, CROSS, wk, replan_batch=0, **OPTS)
    with pytest.raises(ValueError, match="strategy"):
        fly_many(KEY, CROSS, wk, strategy="guess", **OPTS)
    with pytest.raises(ValueError, match="devices"):
        fly_many(KEY, CROSS, wk, devices=99, **OPTS)


TWO_DEVICES = '''
import json, jax, numpy as np
import test_fly_many as t
from uah_jax.mission import fly_many, world_keys
assert len(jax.devices()) == 2
wk = world_keys(7, 4)
one = fly_many(t.KEY, t.CROSS, wk, planner=t._planner(), chunk_worlds=1, **t.OPTS)
two = fly_many(t.KEY, t.CROSS, wk, planner=t._planner(), chunk_worlds=1, devices=2, **t.OPTS)
print("RESULT" + json.dumps(dict(
    same=bool(np.array_equal(one.length_km, two.length_km)
              and np.array_equal(one.time_h, two.time_h)
              and np.array_equal(one.replans, two.replans)),
    replans=int(one.replans.sum()))))
'''


def test_two_devices_split_the_worlds():
    """Chunks of one world each over two CPU devices (a thread per device): the same
    per-world results as on one device."""
    import os

    from helpers import run_with_cpu_devices

    here = os.path.dirname(__file__)
    out = run_with_cpu_devices(f"import sys; sys.path[:0] = [{here!r}, "
                               f"{os.path.dirname(here)!r}]\n" + TWO_DEVICES)
    assert out["same"] and out["replans"] >= 1


def test_compare_worlds_flies_each_strategy_in_the_same_worlds(wk, many):
    """Two strategies through compare_worlds: its replan results are fly_many's, and its
    paired table compares them (predict is the baseline present)."""
    from uah_jax.mission import compare_worlds

    cmp = compare_worlds(KEY, CROSS, wk, strategies=("predict", "replan"),
                         planner=_planner(), **OPTS)
    np.testing.assert_array_equal(cmp.results["replan"].length_km, many.length_km)
    assert cmp.n_worlds == N and set(cmp.means()) == {"predict", "replan"}
    assert cmp.paired.baselines == ("predict",)
    json.dumps(cmp.to_dict(), allow_nan=False)
    assert "replan" in cmp.table() and "arrived" in cmp.table()
    with pytest.raises(ValueError, match="unknown strategy"):
        compare_worlds(KEY, CROSS, wk, strategies=("guess",))
    with pytest.raises(ValueError, match="empty"):
        compare_worlds(KEY, CROSS, wk, strategies=())
