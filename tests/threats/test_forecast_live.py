"""`forecast_zones(live_h=...)`: a forecast computed only up to a time, for the replanning
driver's check refreshes; the computed slices must be those of the full forecast."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import uah_jax
from uah_jax.threats.diffusion import diffuse, kernel_radius, slice_kernels
from uah_jax.threats.forecast import stages
from uah_jax.threats.zones import no_fly_zones

OPTS = dict(particles=48, obs_sigma_km=0.5)


@pytest.fixture(scope="module")
def full(map1):
    return uah_jax.threats.forecast_zones(jax.random.key(4), map1, t0=0.1, horizon_h=0.6, **OPTS)


def test_full_zones_equal_the_plain_stage_composition(full, map1):
    # Independent of the chunked loop: the public stages run once over all K x S grids.
    terrain = map1.terrain_model()
    kernel = slice_kernels(map1.cell_km, 0.0, 2.0, full.times.shape[0], 1 / 30,
                           radius=kernel_radius(map1.cell_km, 2.0, 3.0))
    crop = full.zone_crop.shape[-1]
    row, col, origin, _ = stages.crop_origins(full.tracks, terrain, crop, kernel.shape[-1] // 2)
    occ = stages.occupancy_crops(row, col, origin, full.active, crop)
    prob = diffuse(occ, kernel)
    zones, tau = no_fly_zones(prob, 0.95)
    np.testing.assert_array_equal(np.asarray(origin), np.asarray(full.origin))
    np.testing.assert_allclose(np.asarray(full.occupancy_crop), np.asarray(occ), atol=1e-7)
    np.testing.assert_allclose(np.asarray(full.prob_crop), np.asarray(prob), rtol=1e-5,
                               atol=1e-9)
    # zones agree except possibly at cells tied with the threshold within float rounding
    diff = np.asarray(full.zone_crop) != np.asarray(zones)
    assert diff.mean() < 1e-4
    np.testing.assert_allclose(np.asarray(full.tau), np.asarray(tau), rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize("live_h", [0.0, 0.05, 0.3, 0.6, 5.0])
def test_live_slices_equal_the_full_forecast_and_the_rest_is_empty(full, map1, live_h):
    fc = uah_jax.threats.forecast_zones(jax.random.key(4), map1, t0=0.1, horizon_h=0.6,
                                live_h=live_h, **OPTS)
    s = full.times.shape[0]
    n = min(s, int(np.ceil(live_h * 30 - 1e-9)) + 1)  # slices at t0 + j/30 h, j < n
    for name in ("occupancy_crop", "prob_crop", "zone_crop", "tau", "origin", "fits"):
        a, b = np.asarray(getattr(fc, name)), np.asarray(getattr(full, name))
        np.testing.assert_array_equal(a[:, :n], b[:, :n], err_msg=name)
    for a, b in zip(fc.tracks, full.tracks):
        np.testing.assert_array_equal(np.asarray(a)[:, :n], np.asarray(b)[:, :n])
        # dead slices hold the last computed state
        np.testing.assert_array_equal(np.asarray(a)[:, n:],
                                      np.repeat(np.asarray(b)[:, n - 1:n], s - n, axis=1))
    assert not np.asarray(fc.zone_crop)[:, n:].any()
    assert float(np.abs(np.asarray(fc.prob_crop)[:, n:]).sum()) == 0.0
    assert float(np.abs(np.asarray(fc.tau)[:, n:]).sum()) == 0.0
    np.testing.assert_array_equal(np.asarray(fc.times), np.asarray(full.times))
    # a point query inside the computed window reads the same zones
    t = 0.1 + np.linspace(0.0, max(0.0, (n - 2) / 30), 7)
    x, y = np.full(7, 60.0), np.full(7, 40.0)
    if n >= 2:
        np.testing.assert_array_equal(np.asarray(fc.distance_at(x, y, t)),
                                      np.asarray(full.distance_at(x, y, t)))


def test_live_h_reuses_one_program_and_traces(map1, full):
    before = stages.zones_program._cache_size()
    for live_h in (0.1, 0.2, 0.45):
        uah_jax.threats.forecast_zones(jax.random.key(4), map1, t0=0.1, horizon_h=0.6,
                               live_h=live_h, **OPTS)
    assert stages.zones_program._cache_size() == before
    taus = jax.jit(lambda h: uah_jax.threats.forecast_zones(
        jax.random.key(4), map1, t0=0.1, horizon_h=0.6, live_h=h, check=False,
        **OPTS).tau)(jnp.float32(0.2))
    np.testing.assert_array_equal(np.asarray(taus)[:, :7], np.asarray(full.tau)[:, :7])
    assert float(np.abs(np.asarray(taus)[:, 7:]).sum()) == 0.0


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf"), True])
def test_bad_live_h_raises(map1, bad):
    with pytest.raises(ValueError, match="live_h"):
        uah_jax.threats.forecast_zones(jax.random.key(0), map1, horizon_h=0.2, live_h=bad, **OPTS)


def test_refresh_zones_from_prepared_inputs_equals_forecast_zones(map1):
    """The driver's refresh (inputs prepared once, observation added per call) gives the
    zones of ``forecast_zones`` with the same arguments, bit for bit, and does not
    recompile for a new time, new states or a new observation noise."""
    from uah_jax.threats.forecast.api import refresh_zones
    from uah_jax.threats.forecast.inputs import prepare_forecast
    from uah_jax.threats.motion import initial_states

    opts = dict(particles=48)
    prepared = prepare_forecast(map1, 0.6, **opts)
    st = initial_states(map1)
    moved = st._replace(x=st.x + 3.0, y=st.y - 2.0)
    for t0, states, noise, live in ((0.1, moved, 0.5, 0.2), (0.3, st, 0.0, None)):
        p = prepared._replace(options=prepared.options._replace(
            params=prepared.options.params._replace(obs_sigma_km=noise)))
        got = refresh_zones(jax.random.key(9), p, t0, states, live_h=live)
        want = uah_jax.threats.forecast_zones(jax.random.key(9), map1, t0=t0, horizon_h=0.6,
                                              states=states, obs_sigma_km=noise, live_h=live,
                                              **opts)
        for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    size = stages.zones_program._cache_size()
    refresh_zones(jax.random.key(1), prepared, 0.2, moved, live_h=0.4)
    assert stages.zones_program._cache_size() == size
