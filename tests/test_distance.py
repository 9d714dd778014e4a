"""The distance transforms' exactness flag at its boundary (a zone spanning exactly the
window, and one row more), against SciPy; and the forecast's warning for it."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import ndimage

import uah_jax
from uah_jax.scenario import Scenario, TerrainSpec, Threat
from uah_jax.threats.distance import distance_transform_full, zone_distance_table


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
