"""The forecast's own grid on a fine terrain (``grid_cell_km``, docs/model.md §11) and the
options derived from the scenario (``resolve_options``), against hand-worked values."""

import jax
import numpy as np
import pytest

import uah_jax
from uah_jax.scenario import Scenario, TerrainSpec, Threat
from uah_jax.threats.forecast import forecast_grid, resolve_options


def _fine():
    # 10.4 x 6.2 km at 0.2 km cells: 53 x 32 nodes; every 4th node -> 14 x 9 nodes whose
    # last column (x = 10.4 + 0.4) and row (y = 6.4) lie past the edge.
    return Scenario("fine", bounds=(0, 10.4, 0, 6.2, 0, 1000), start=(0.5, 3.0, 900),
                    target=(10.0, 3.0, 900), cell_km=0.2,
                    terrain=TerrainSpec(style="map1", seed=2),
                    threats=(Threat("gun", 5.0, 3.0, heading_deg=90, radius_km=1.0),))


def test_grid_takes_every_fth_node_and_covers_the_map():
    s = _fine()
    h = s.heights()
    g = forecast_grid(s, 0.8)
    assert float(g.cell_km) == pytest.approx(0.8)
    gh = np.asarray(g.heights)
    assert gh.shape == (9, 14)  # ceil(31 / 4) + 1 rows, ceil(52 / 4) + 1 columns
    np.testing.assert_array_equal(gh[:8, :13], h[0:29:4, 0:49:4])
    np.testing.assert_array_equal(gh[:8, 13], h[0:29:4, 52])  # past the edge: the edge
    np.testing.assert_array_equal(gh[8, :13], h[31, 0:49:4])
    own = forecast_grid(s, None)  # the terrain's own grid
    np.testing.assert_array_equal(np.asarray(own.heights), h)
    np.testing.assert_array_equal(np.asarray(forecast_grid(s, 0.2).heights), h)
    with pytest.raises(ValueError, match="whole multiple"):
        forecast_grid(s, 0.3)


def test_a_grid_first_built_while_tracing_does_not_leak_tracers():
    # The subsampled grid is cached per scenario; a first call under jit must not leave
    # tracers in the cache for the next, untraced call (a ConcretizationTypeError or an
    # UnexpectedTracerError when it did).
    s = _fine().replace(name="fine-traced")  # a scenario no other test has cached
    f = jax.jit(lambda z: forecast_grid(s, 0.8).heights + z)
    inside = np.asarray(f(0.0))
    outside = forecast_grid(s, 0.8)
    assert float(outside.cell_km) == pytest.approx(0.8)
    np.testing.assert_array_equal(np.asarray(outside.heights), inside)


def test_unset_options_are_derived_and_given_ones_kept():
    s = _fine()
    opts = resolve_options(s, 0.1, {"particles": 32, "sigma": 1.0, "dt_h": None})
    d = uah_jax.defaults_for(s, horizon_h=0.1, sigma=1.0)
    assert opts["particles"] == 32 and opts["sigma"] == 1.0
    for name in ("dt_h", "grid_cell_km", "max_sigma", "crop_cells", "distance_rows"):
        assert opts[name] == getattr(d, name)
    # the widest slice of sigma = 1 km over 0.1 h of sqrt growth
    n = int(np.ceil(0.1 / d.dt_h - 1e-9))
    assert opts["max_sigma"] == pytest.approx(np.sqrt(n * d.dt_h))
    # a traced sigma leaves max_sigma to the caller (it sets a static shape)
    out = jax.jit(lambda sg: resolve_options(s, 0.1, {"sigma": sg})["sigma"] * 1.0)(1.0)
    assert float(out) == 1.0
    traced = {}
    jax.jit(lambda sg: traced.update(resolve_options(s, 0.1, {"sigma": sg})) or sg)(1.0)
    assert "max_sigma" not in traced or traced["max_sigma"] is None


def test_a_forecast_on_the_coarse_grid_reads_as_the_cost_expects():
    s = _fine()
    fc = uah_jax.forecast(jax.random.key(0), s, horizon_h=0.05, particles=64,
                          grid_cell_km=0.8)
    assert fc.grid_shape == (9, 14) and float(fc.cell_km) == pytest.approx(0.8)
    assert fc.extent == pytest.approx((0.0, 10.4, 0.0, 6.4), abs=1e-5)
    # the cost's field reads the table with the grid's own spacing: at a zone node the
    # distance is 0, and the node lies where the zone is
    zones = np.asarray(fc.zones)[0, -1]
    i, j = np.argwhere(zones)[0]
    f32 = lambda v: np.asarray([v], np.float32)  # noqa: E731
    d2, _ = fc.field().sample(f32(j * 0.8), f32(i * 0.8), f32(fc.times[-1]))
    assert float(np.sqrt(d2[0, 0])) == pytest.approx(0.0, abs=1e-5)
