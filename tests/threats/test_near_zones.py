"""A forecast asked only about some timed points (``refresh_zones(..., near=...)``, the
replanning driver's collision check): it computes the zones of the (threat, slice) pairs
those points could be within R_max of, and answers the check as the full forecast does.
Checked against the full forecast and a brute-force NumPy distance to every zone node."""

import jax
import numpy as np
import pytest

from uah_jax.scenario import Scenario, TerrainSpec, Threat
from uah_jax.threats.forecast.api import refresh_zones
from uah_jax.threats.forecast.inputs import prepare_forecast
from uah_jax.threats.motion import initial_states

SC = Scenario(name="near", bounds=(0.0, 60.0, 0.0, 60.0, 0.0, 1000.0),
              start=(2.0, 30.0, 300.0), target=(58.0, 30.0, 300.0), cell_km=1.0,
              terrain=TerrainSpec(style="map1"),
              threats=(Threat("gun", 30.0, 20.0, heading_deg=90, radius_km=6.0),
                       Threat("radar", 15.0, 45.0, heading_deg=0, radius_km=5.0),
                       Threat("missile", 48.0, 40.0, speed_kmh=0.0, radius_km=4.0)))
OPTS = dict(particles=32, crop_cells=40, distance_rows=30, dt_h=2.0 / 60.0, sigma=2.0)
HORIZON = 0.4
KEY = jax.random.key(5)


@pytest.fixture(scope="module")
def prepared():
    return prepare_forecast(SC, HORIZON, **OPTS)


def _points(n, seed):
    """Timed points over the map and the horizon, denser near the threats."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 60, (n, 2))
    th = np.array([[t.x, t.y] for t in SC.threats])
    near = th[rng.integers(0, len(th), n // 2)] + rng.normal(0, 6, (n // 2, 2))
    xy[: n // 2] = np.clip(near, 0, 60)
    t = 0.1 + rng.uniform(0, HORIZON - 0.02, n)
    return np.concatenate([xy, np.full((n, 1), 300.0)], axis=1), t


def _node_distance(fc, x, y, si):
    """Brute force: ``[K, P]`` km from each point to the nearest zone node of slice
    ``si [P]`` (+inf for an empty zone)."""
    z = np.asarray(fc.zone_crop)
    o = np.asarray(fc.origin)
    cell, x0, y0 = float(fc.cell_km), float(fc.x_min), float(fc.y_min)
    k = z.shape[0]
    out = np.full((k, len(x)), np.inf)
    for kk in range(k):
        for p in range(len(x)):
            r, c = np.nonzero(z[kk, si[p]])
            if len(r):
                gx = x0 + (o[kk, si[p], 1] + c) * cell
                gy = y0 + (o[kk, si[p], 0] + r) * cell
                out[kk, p] = np.sqrt(np.min((x[p] - gx) ** 2 + (y[p] - gy) ** 2))
    return out


@pytest.mark.parametrize("seed", [0, 1])
def test_near_forecast_answers_the_check_as_the_full_one(prepared, seed):
    q, t = _points(120, seed)
    states = initial_states(SC)
    full = refresh_zones(KEY, prepared, 0.1, states, live_h=HORIZON)
    lazy = refresh_zones(KEY, prepared, 0.1, states, live_h=HORIZON, near=(q, t))
    radius = np.asarray(full.radius)[:, None]
    d_full = np.asarray(full.distance_at(q[:, 0], q[:, 1], t))
    d_lazy = np.asarray(lazy.distance_at(q[:, 0], q[:, 1], t))
    conflict = d_full - radius <= 0
    assert conflict.sum() >= 5 and (~conflict).sum() >= 50  # both answers occur
    np.testing.assert_array_equal(d_lazy - radius <= 0, conflict)
    finite = np.isfinite(d_lazy)
    np.testing.assert_array_equal(d_lazy[finite], d_full[finite])
    assert np.all(d_full[~finite] > radius.repeat(len(t), 1)[~finite])
    # the computed zones are the full forecast's, bit for bit
    zf, zl = np.asarray(full.zone_crop), np.asarray(lazy.zone_crop)
    done = zl.any(axis=(-2, -1))
    np.testing.assert_array_equal(zl[done], zf[done])
    np.testing.assert_array_equal(np.asarray(lazy.tau)[done], np.asarray(full.tau)[done])
    np.testing.assert_array_equal(np.asarray(lazy.fits), np.asarray(full.fits))
    # the forecast's own distances of the points: distance_at's wherever it is near
    nd = np.asarray(lazy.near_distance)
    np.testing.assert_array_equal(nd - radius <= 0, conflict)
    close = np.isfinite(nd)
    np.testing.assert_allclose(nd[close], d_full[close], rtol=1e-6, atol=1e-6)
    assert np.all(d_full[~close] > radius.repeat(len(t), 1)[~close])


def test_every_pair_within_reach_is_computed(prepared):
    """Soundness against brute force: wherever a point is within R_max of a zone node
    of the full forecast at one of the two slices around its time, that pair (threat,
    slice) was computed."""
    q, t = _points(80, 2)
    states = initial_states(SC)
    full = refresh_zones(KEY, prepared, 0.1, states, live_h=HORIZON)
    lazy = refresh_zones(KEY, prepared, 0.1, states, live_h=HORIZON, near=(q, t))
    done = np.asarray(lazy.zone_crop).any(axis=(-2, -1))
    times = np.asarray(full.times)
    dt = times[1] - times[0]
    s_max = len(times) - 1
    s0 = np.clip(np.floor((t - times[0]) / dt).astype(int), 0, s_max - 1)
    radius = np.asarray(full.radius)
    hits = 0
    for si in (s0, s0 + 1):
        d = _node_distance(full, q[:, 0], q[:, 1], si)
        for k in range(d.shape[0]):
            for p in np.nonzero(d[k] <= radius[k])[0]:
                hits += 1
                assert done[k, s0[p]] and done[k, s0[p] + 1], (k, p)
    assert hits >= 5


def test_far_points_compute_nothing(prepared):
    """Points in a corner far from every threat and cloud: no zone is computed (only
    the particles), and the answer is "no conflict" everywhere."""
    q = np.array([[1.0, 59.0, 300.0], [2.0, 58.0, 300.0]])
    t = np.array([0.12, 0.13])
    lazy = refresh_zones(KEY, prepared, 0.1, initial_states(SC), live_h=0.05, near=(q, t))
    assert not np.asarray(lazy.zone_crop).any()
    assert np.all(np.isinf(np.asarray(lazy.distance_at(q[:, 0], q[:, 1], t))))
    # invalid points (beyond a look-ahead) are not asked about either
    q2 = np.array([[30.0, 20.0, 300.0]])
    t2 = np.array([0.12])
    none = refresh_zones(KEY, prepared, 0.1, initial_states(SC), live_h=0.05,
                         near=(q2, t2, np.array([False])))
    assert not np.asarray(none.zone_crop).any()
    some = refresh_zones(KEY, prepared, 0.1, initial_states(SC), live_h=0.05,
                         near=(q2, t2, np.array([True])))
    assert np.asarray(some.zone_crop)[0].any()  # the gun's own position


def test_picture_near_margins_are_the_margins_where_they_matter():
    """``ThreatPicture.near_margins`` of a view made for some points against
    ``margins`` of the same points (threats, then the scenario's polygon zones)."""
    from uah_jax.scenario import NoFlyZone
    from uah_jax.threats.picture import threat_picture

    ring = ((25.0, 25.0), (35.0, 25.0), (35.0, 35.0), (25.0, 35.0), (25.0, 25.0))
    sc = SC.replace(zones=(NoFlyZone(((ring,),)),))
    pic = threat_picture(sc, forecast_options=OPTS, horizon_h=HORIZON)
    q, t = _points(60, 3)
    valid = np.ones(len(t), bool)
    view = pic.observe(KEY, 0.1, initial_states(sc), 0.3, live_h=HORIZON,
                       near=(q, t, valid))
    full = pic.observe(KEY, 0.1, initial_states(sc), 0.3, live_h=HORIZON)
    m_near = pic.near_margins(view)
    m = pic.margins(full, q, t)
    assert m_near.shape == m.shape == (len(SC.threats) + 1, len(t))
    np.testing.assert_array_equal(m_near <= 0, m <= 0)
    assert (m <= 0).sum() >= 5
    np.testing.assert_array_equal(m_near[-1], m[-1])  # the polygon: exact everywhere
    assert pic.near_margins(full) is None
