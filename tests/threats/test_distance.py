"""The distance transforms against SciPy (whole grids, batched and windowed, the zone
distance table), their exactness flag at its boundary (a zone spanning exactly the window,
and one row more), and the forecast's warning for it."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import ndimage

import uah_jax
from uah_jax.scenario import Scenario, TerrainSpec, Threat
from uah_jax.threats.distance import (
    distance_transform,
    distance_transform_full,
    zone_distance_table,
)


def _band(h, w, r0, span):
    """Mask with a single True cell at the two ends of rows r0 .. r0 + span - 1 (column
    0 at the top, column w - 1 at the bottom), so every row in between matters."""
    m = np.zeros((h, w), bool)
    m[r0, 0] = True
    m[r0 + span - 1, w - 1] = True
    return m


@pytest.mark.parametrize("window", [4, 5])
@pytest.mark.parametrize("r0", [0, 3, 9])
def test_window_exactness_flag_at_its_boundary(window, r0):
    """Catches an off-by-one in the windowed pass's test "every True row is in the window"."""
    h, w = 20, 9
    fits = _band(h, w, r0, window)
    over = _band(h, w, r0, window + 1)
    got = distance_transform_full(np.stack([fits, over]), 1.0, window=window)
    exact = np.asarray(got.exact)
    assert exact.tolist() == [True, False]
    ref = ndimage.distance_transform_edt(~fits)
    np.testing.assert_allclose(np.asarray(got.distance[0]), ref, rtol=1e-6, atol=1e-6)
    # One row more: the window misses one end, so some distances are too large.
    ref = ndimage.distance_transform_edt(~over)
    d = np.asarray(got.distance[1])
    assert np.all(d >= ref - 1e-6) and np.any(d > ref + 0.5)


@pytest.mark.parametrize("rows", [4, 5])
@pytest.mark.parametrize("r0", [0, 3, 7])
def test_zone_table_exactness_flag_at_its_boundary(rows, r0):
    """Catches the same off-by-one in the forecast's cropped distance table."""
    c, h, w = 14, 30, 25
    zones = np.stack([_band(c, c, r0, rows), _band(c, c, r0, rows + 1)])
    origin = jnp.asarray([[5, 4], [5, 4]], jnp.int32)
    heights = np.zeros((h, w), np.float32)
    dist, _, exact = zone_distance_table(jnp.asarray(zones), origin, (h, w), 1.0, heights,
                                         rows=rows)
    assert np.asarray(exact).tolist() == [True, False]
    full = np.zeros((h, w), bool)
    full[5:5 + c, 4:4 + c] = zones[0]
    np.testing.assert_allclose(np.asarray(dist[:, :, 0]), ndimage.distance_transform_edt(~full),
                               rtol=1e-6, atol=1e-5)


def _static_scenario():
    return Scenario(name="disc", bounds=(0.0, 40.0, 0.0, 40.0, 0.0, 1000.0),
                    start=(1.0, 20.0, 100.0), target=(39.0, 20.0, 100.0), cell_km=1.0,
                    terrain=TerrainSpec(style="flat"),
                    threats=(Threat("gun", 20.0, 20.0, speed_kmh=0.0, radius_km=5.0),))


@pytest.mark.slow  # end to end through forecasts; the flag itself is pinned above, fast
def test_forecast_warns_exactly_when_a_zone_spans_more_rows_than_distance_rows():
    """Catches the forecast's exactness flag or its warning off by one row."""
    s = _static_scenario()
    opts = dict(particles=8, horizon_h=0.1, sigma=2.0, sigma_growth="none", crop_cells=24)
    fc = uah_jax.forecast(jax.random.key(0), s, distance_rows=24, **opts)
    z = np.asarray(fc.zones)[0]  # [S, H, W]; a held threat: the same disc every slice
    spans = [int(np.ptp(np.nonzero(zs.any(axis=1))[0])) + 1 for zs in z]
    assert len(set(spans)) == 1 and spans[0] >= 3
    span = spans[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fc = uah_jax.forecast(jax.random.key(0), s, distance_rows=span, **opts)
    assert bool(np.all(np.asarray(fc.exact)))
    with pytest.warns(UserWarning, match="distance_rows"):
        fc = uah_jax.forecast(jax.random.key(0), s, distance_rows=span - 1, **opts)
    assert not bool(np.any(np.asarray(fc.exact)))


# -- distance transform --------------------------------------------------------------


@pytest.mark.parametrize("shape", [(1, 1), (5, 7), (31, 17), (3, 40), (64, 64)])
@pytest.mark.parametrize("density", [0.0, 0.01, 0.2, 1.0])
def test_distance_transform_matches_scipy(shape, density):
    rng = np.random.default_rng(hash((shape, density)) % 2**32)
    mask = rng.random(shape) < density
    got = np.asarray(distance_transform(mask, 2.0))
    if not mask.any():
        assert np.all(np.isinf(got))  # empty zone: nothing to be near
        return
    ref = ndimage.distance_transform_edt(~mask) * 2.0
    np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-5)


def test_distance_transform_batched_and_windowed():
    rng = np.random.default_rng(3)
    masks = np.zeros((4, 40, 30), bool)
    for m in masks:
        r0 = rng.integers(0, 30)
        m[r0:r0 + 10] = rng.random((10, 30)) < 0.05  # rows span <= 10
    got = distance_transform_full(masks, 1.0, window=12)
    ref = np.stack([ndimage.distance_transform_edt(~m) if m.any() else np.full(m.shape, np.inf)
                    for m in masks])
    assert bool(np.all(np.asarray(got.exact)))
    np.testing.assert_allclose(np.asarray(got.distance), ref, rtol=1e-6, atol=1e-5)
    with pytest.raises(ValueError, match="window"):
        distance_transform(masks, 1.0, window=0)


def test_zone_distance_table_matches_scipy_on_full_grid():
    rng = np.random.default_rng(5)
    h, w, c, n = 57, 63, 20, 6
    heights = rng.uniform(0, 900, (h, w)).astype(np.float32)
    zones = np.zeros((n, c, c), bool)
    yy, xx = np.mgrid[:c, :c]
    for z in zones[:-1]:
        cy, cx, r = rng.integers(6, 14), rng.integers(6, 14), rng.integers(1, 6)
        z[:] = ((yy - cy) / 1.5) ** 2 + (xx - cx) ** 2 <= r * r
    origin = np.stack([rng.integers(0, h - c, n), rng.integers(0, w - c, n)], -1)
    dist, hgt, exact = zone_distance_table(jnp.asarray(zones), jnp.asarray(origin, jnp.int32),
                                           (h, w), 2.0, heights, rows=16)
    dist, hgt = np.asarray(dist), np.asarray(hgt)
    assert bool(np.all(np.asarray(exact)))
    for i in range(n - 1):
        full = np.zeros((h, w), bool)
        full[origin[i, 0]:origin[i, 0] + c, origin[i, 1]:origin[i, 1] + c] = zones[i]
        ref = ndimage.distance_transform_edt(~full) * 2.0
        np.testing.assert_allclose(dist[:, :, i], ref, rtol=1e-6, atol=1e-5)
        # The height is that of *a* nearest zone node (ties may pick another one).
        zi, zj = np.nonzero(full)
        for (a, b) in rng.integers(0, [h, w], (25, 2)):
            d2 = (zi - a) ** 2 + (zj - b) ** 2
            cand = heights[zi[d2 == d2.min()], zj[d2 == d2.min()]]
            assert np.min(np.abs(cand - hgt[a, b, i])) <= 0.051
    assert np.all(np.isinf(dist[:, :, -1]))  # empty crop
    assert np.all(hgt[:, :, -1] == 0)
