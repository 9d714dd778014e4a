"""Forecast options: static config vs traced numbers, padding slots, speed and width models."""

import os
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import uah_jax
from uah_jax.scenario import Scenario, TerrainSpec, Threat
from uah_jax.threats.diffusion import diffusion_kernel, slice_kernels
from uah_jax.threats.forecast import stages
from uah_jax.threats.slots import threat_slots

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # tests/


def flat(threats=(), size=60.0, cell=1.0):
    return Scenario(name="flat", bounds=(0.0, size, 0.0, size, 0.0, 1000.0),
                    start=(2.0, size / 2, 500.0), target=(size - 2, size / 2, 500.0),
                    cell_km=cell, terrain=TerrainSpec(style="flat"), threats=threats)


TWO = (Threat("radar", 20.0, 20.0, heading_deg=45, radius_km=10.0),
       Threat("gun", 40.0, 35.0, heading_deg=180, intention=2, radius_km=8.0))
SMALL = dict(particles=32, crop_cells=32, distance_rows=32)


# -- padding slots --------------------------------------------------------------------


def test_slots_pad_and_match_the_scenario():
    sc = flat(TWO)
    sl = threat_slots(sc, pad_to=4)
    assert sl.size == 4 and sl.n_active == 2
    assert sl.active.tolist() == [True, True, False, False]
    assert sl.kind.tolist() == [0, 2, 0, 0] and sl.intention.tolist() == [1, 2, 1, 1]
    assert sl.heading.tolist() == [1, 4, 0, 0]
    assert sl.speed.tolist() == [25.0, 35.0, 0.0, 0.0]  # type mean speed; padding at rest
    assert sl.radius.tolist() == [10.0, 8.0, 1.0, 1.0]
    with pytest.raises(ValueError, match="pad_to"):
        threat_slots(sc, pad_to=1)


@pytest.mark.parametrize("threats", [(), TWO], ids=["empty", "padded"])
def test_static_field_initial_states_and_forecast_share_padding(threats, key):
    sc = flat(threats)
    k = 3
    st = uah_jax.static_field(sc, pad_to=k)
    init = uah_jax.threats.initial_states(sc, pad_to=k)
    fc = uah_jax.forecast(key, sc, horizon_h=0.1, pad_to=k, **SMALL)
    n = len(threats)
    for a in (st.active, fc.active):
        assert np.asarray(a).tolist() == [True] * n + [False] * (k - n)
    assert init.x.shape == (k,) and fc.tau.shape[0] == k
    np.testing.assert_array_equal(np.asarray(st.kind), np.asarray(fc.kind))
    np.testing.assert_array_equal(np.asarray(st.radius), np.asarray(fc.radius))
    np.testing.assert_array_equal(np.asarray(st.xy[:, 0]), np.asarray(init.x))
    # padded slots hold no probability, never move and are far from everything
    assert float(jnp.sum(fc.occupancy_crop[n:])) == 0.0
    assert np.all(np.asarray(fc.tracks.speed)[n:] == 0.0)
    pb = uah_jax.make_problem(sc, field=fc.field(), n_waypoints=4)
    assert np.isfinite(float(uah_jax.path_cost(pb, 0.5 * (pb.lower + pb.upper))))
    if n == 0:
        with pytest.raises(ValueError, match="no threats"):
            uah_jax.forecast(key, sc, horizon_h=0.1, **SMALL)


# -- "paper" speed model and no width growth: bit-identical to the earlier code -------


def test_paper_reading_is_unchanged_bit_for_bit():
    ref = np.load(os.path.join(HERE, "data", "forecast_paper_ref.npz"))
    sc = uah_jax.scenarios.map1()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fc = uah_jax.forecast(jax.random.key(7), sc, horizon_h=1.0, particles=16,
                              speed_model="paper", sigma_growth="none", crop_cells=48,
                              distance_rows=16)
    tr = fc.tracks
    for name, got in (("x", tr.x), ("y", tr.y), ("heading", tr.heading),
                      ("speed", tr.speed), ("tau", fc.tau),
                      ("dist", fc.table[::10, ::10, :, :, 0])):
        np.testing.assert_array_equal(np.asarray(got), ref[name], err_msg=name)


# -- traced numbers: no recompilation, vmap ----------------------------------------------


def test_loop_over_coverage_and_sigma_compiles_once(key):
    sc = flat(TWO)
    opts = dict(horizon_h=0.2, max_sigma=3.0, particles=24, crop_cells=40, distance_rows=40)
    before = stages.zones_program._cache_size()
    taus = []
    for c in (0.8, 0.9, 0.95):
        for s in (1.0, 2.0, 3.0):
            taus.append(np.asarray(uah_jax.forecast(key, sc, coverage=c, sigma=s, **opts).tau))
    assert stages.zones_program._cache_size() - before == 1
    assert not np.array_equal(taus[0], taus[-1])
    # t0 and states reach the program as data too
    st = uah_jax.threats.initial_states(sc)._replace(x=jnp.asarray([25.0, 30.0]))
    uah_jax.forecast(key, sc, 0.5, states=st, coverage=0.7, sigma=0.5, obs_sigma_km=0.5,
                     flat_deg=1.0, lookahead_cells=2.0, mu=0.1, **opts)
    assert stages.zones_program._cache_size() - before == 1


def test_vmap_over_coverage_equals_loop(key):
    sc = flat(TWO)
    cs = jnp.array([0.8, 0.9, 0.95])
    got = jax.vmap(lambda c: uah_jax.forecast(key, sc, horizon_h=0.2, coverage=c,
                                              **SMALL).tau)(cs)
    ref = np.stack([np.asarray(uah_jax.forecast(key, sc, horizon_h=0.2, coverage=float(c),
                                                **SMALL).tau) for c in cs])
    np.testing.assert_allclose(np.asarray(got), ref, rtol=1e-6, atol=1e-9)


def test_vmap_over_sigma_with_a_static_bound(key):
    sc = flat(TWO)
    ss = jnp.array([0.5, 2.0])
    f = jax.jit(jax.vmap(lambda s: uah_jax.forecast(key, sc, horizon_h=0.2, sigma=s,
                                                    max_sigma=2.0, **SMALL).prob_crop))
    got = np.asarray(f(ss))
    for i, s in enumerate((0.5, 2.0)):
        ref = uah_jax.forecast(key, sc, horizon_h=0.2, sigma=s, max_sigma=2.0, **SMALL)
        np.testing.assert_allclose(got[i], np.asarray(ref.prob_crop), atol=2e-6)
    with pytest.raises(ValueError, match="max_sigma"):
        jax.vmap(lambda s: uah_jax.forecast(key, sc, horizon_h=0.2, sigma=s, **SMALL).tau)(ss)


@pytest.mark.parametrize("kw, match", [
    (dict(colour=1), "accepted: .*coverage"),
    (dict(coverage=1.5), "coverage"),
    (dict(sigma=-1.0), "sigma"),
    (dict(sigma=3.0, max_sigma=0.5), "max_sigma"),  # widest slice 3 sqrt(0.1) = 0.95 km
    (dict(obs_sigma_km=-0.1), "obs_sigma_km"),
    (dict(flat_deg=80.0), "flat_deg"),
    (dict(sigma_growth="log"), "sigma_growth"),
    (dict(speed_model="x"), "speed_model"),
])
def test_option_validation(kw, match, key):
    with pytest.raises(ValueError, match=match):
        uah_jax.forecast(key, flat(TWO), horizon_h=0.1, **kw)


def test_max_sigma_bounds_the_widest_slice(key):
    """``max_sigma`` bounds the widest slice's width, not ``sigma``: over 0.1 h with the
    square-root growth, sigma = 3 km is at most 3 sqrt(0.1) = 0.95 km wide."""
    fc = uah_jax.forecast(key, flat(TWO), horizon_h=0.1, sigma=3.0, max_sigma=1.0, **SMALL)
    assert np.all(np.isfinite(np.asarray(fc.tau)))
    with pytest.raises(ValueError, match="its widest slice is 0.9"):
        uah_jax.forecast(key, flat(TWO), horizon_h=0.1, sigma=3.0, max_sigma=0.9, **SMALL)


# -- kernel width over time ---------------------------------------------------------------


def test_slice_kernels_grow_with_sqrt_time():
    ks = np.asarray(slice_kernels(1.0, 0.0, 2.0, 31, 1 / 30, radius=6))
    assert ks.shape == (31, 13, 13)
    assert ks[0, 6, 6] == 1.0 and ks[0].sum() == 1.0  # no diffusion at t0
    np.testing.assert_array_equal(ks[30], diffusion_kernel(1.0, sigma=2.0))  # 1 h: full sigma
    s_t = 2.0 * np.sqrt(10 / 30)
    ref = diffusion_kernel(1.0, sigma=s_t)
    r = ref.shape[0] // 2
    np.testing.assert_allclose(ks[10, 6 - r:7 + r, 6 - r:7 + r], ref, rtol=1e-6)
    none = np.asarray(slice_kernels(1.0, 0.0, 2.0, 31, 1 / 30, radius=6, growth="none"))
    np.testing.assert_array_equal(none, diffusion_kernel(1.0, sigma=2.0))


def test_stationary_threat_matches_static_field_at_t0_with_default_sigma(key):
    sc = flat((Threat("missile", 25.0, 30.0, speed_kmh=0.0, radius_km=10.0),))
    rng = np.random.default_rng(0)
    x = jnp.asarray(rng.uniform(0, 60, 400), jnp.float32)
    y = jnp.asarray(rng.uniform(0, 60, 400), jnp.float32)
    t = jnp.zeros(400, jnp.float32)
    ds = np.sqrt(np.asarray(uah_jax.static_field(sc).sample(x, y, t)[0]))
    # sigma given: derived from the threats' speed it would be 0 for this stopped one.
    assert uah_jax.defaults_for(sc).sigma == 0.0
    fc = uah_jax.forecast(key, sc, horizon_h=0.2, sigma=2.0, **SMALL)  # sigma_growth="sqrt"
    dg = np.sqrt(np.asarray(fc.field().sample(x, y, t)[0]))
    assert np.abs(dg - ds).max() <= sc.cell_km
    old = uah_jax.forecast(key, sc, horizon_h=0.2, sigma=2.0, sigma_growth="none", **SMALL)
    do = np.sqrt(np.asarray(old.field().sample(x, y, t)[0]))
    assert (ds - do).max() >= 3.0  # a fixed 2 km kernel makes the threat a ~5 km disc


def test_observation_noise_spreads_the_first_slice(key):
    sc = flat(TWO)
    fc = uah_jax.forecast(key, sc, horizon_h=0.1, obs_sigma_km=1.5, particles=512,
                          crop_cells=32, distance_rows=32)
    x0 = np.asarray(fc.tracks.x[:, 0])
    assert abs(x0[0].std() - 1.5) < 0.15 and abs(x0[0].mean() - 20.0) < 0.2


def test_check_is_skipped_under_jit(key):
    sc = flat(TWO)
    f = jax.jit(lambda c: uah_jax.forecast(key, sc, horizon_h=0.1, coverage=c, **SMALL).tau)
    assert f(0.9).shape[0] == 2
