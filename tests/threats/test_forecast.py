"""The forecast pipeline end to end: its result, determinism and compilations, the gridded
field and the cost it feeds, validation, the package's layout. (The stages' own maths:
``test_diffusion.py``, ``test_zones.py``, ``test_distance.py``.)"""

import dataclasses
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import ndimage

import uah_jax
from uah_jax.scenario import MotionParams, MotionTable, Scenario, TerrainSpec, Threat
from uah_jax.threats.forecast import stages
from uah_jax.threats.grid_field import FAR_KM

# -- forecast --------------------------------------------------------------------------

OPTS = dict(particles=64)


@pytest.fixture(scope="module")
def fc1(map1):
    return uah_jax.forecast(jax.random.key(0), map1, horizon_h=0.5, **OPTS)


def test_forecast_shapes_and_probabilities(fc1, map1):
    k, s = len(map1.threats), 16  # 0.5 h / 2 min + 1
    h, w = map1.grid_shape
    assert fc1.times.shape == (s,)
    np.testing.assert_allclose(np.asarray(fc1.times), np.arange(s) / 30.0, atol=1e-6)
    for arr in (fc1.prob, fc1.occupancy, fc1.zones, fc1.distance, fc1.near_height):
        assert arr.shape == (k, s, h, w)
    occ, prob = np.asarray(fc1.occupancy), np.asarray(fc1.prob)
    assert occ.min() >= 0 and prob.min() >= 0
    np.testing.assert_allclose(occ.sum(axis=(2, 3)), 1.0, rtol=1e-5)
    np.testing.assert_allclose(prob.sum(axis=(2, 3)), 1.0, rtol=1e-5)
    zones = np.asarray(fc1.zones)
    mass = (prob * zones).sum(axis=(2, 3))
    assert np.all(mass >= 0.95 - 1e-5)
    assert bool(np.all(np.asarray(fc1.fits))) and bool(np.all(np.asarray(fc1.exact)))
    # slice 0: every particle at the observed position.
    t0 = map1.threats[0]
    j, i = round(t0.x / map1.cell_km), round(t0.y / map1.cell_km)
    assert occ[0, 0, i, j] == pytest.approx(1.0)
    # distance 0 inside the zone, > 0 outside, and equal to scipy's up to float16.
    d = np.asarray(fc1.distance)
    assert np.all(d[zones] == 0) and np.all(d[~zones] > 0)
    ref = ndimage.distance_transform_edt(~zones[1, -1]) * map1.cell_km
    np.testing.assert_allclose(d[1, -1], ref, rtol=2e-3, atol=1e-3)


def test_forecast_deterministic_and_no_recompilation(fc1, map1):
    before = stages.zones_program._cache_size()
    again = uah_jax.forecast(jax.random.key(0), map1, horizon_h=0.5, **OPTS)
    other = uah_jax.forecast(jax.random.key(1), map1, horizon_h=0.5, coverage=0.9,
                                     sigma=2.1, **OPTS)
    states = uah_jax.threats.initial_states(map1)._replace(
        x=jnp.asarray([30.0, 90.0, 150.0, 170.0]))
    moved = uah_jax.forecast(jax.random.key(2), map1, t0=0.25, horizon_h=0.5,
                                     states=states, **OPTS)
    assert stages.zones_program._cache_size() == before  # same shapes: one program
    for a, b in zip(jax.tree.leaves(fc1), jax.tree.leaves(again)):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    assert not np.array_equal(np.asarray(fc1.tracks.x), np.asarray(other.tracks.x))
    np.testing.assert_allclose(np.asarray(moved.tracks.x[:, 0, 0]), [30, 90, 150, 170])
    assert float(moved.times[0]) == pytest.approx(0.25)


DEFAULT_MOTION = MotionTable()


def flat_scenario(threats, motion=DEFAULT_MOTION, size=100.0, cell=1.0):
    return Scenario(name="flat", bounds=(0.0, size, 0.0, size, 0.0, 1000.0),
                    start=(2.0, size / 2, 500.0), target=(size - 2, size / 2, 500.0),
                    cell_km=cell, terrain=TerrainSpec(style="flat"), threats=threats,
                    motion=motion)


def test_stationary_threat_reproduces_static_field(key):
    sc = flat_scenario((Threat("missile", 40.0, 55.0, speed_kmh=0.0, radius_km=20.0),
                        Threat("radar", 70.0, 30.0, speed_kmh=0.0, radius_km=15.0)))
    fc = uah_jax.forecast(key, sc, horizon_h=0.2, sigma=0.0, particles=16,
                                  field_dtype="float32")
    assert np.asarray(fc.zones)[0, -1].sum() == 1
    grid, static = fc.field(), uah_jax.static_field(sc)
    rng = np.random.default_rng(0)
    x = jnp.asarray(rng.uniform(0, 100, 500), jnp.float32)
    y = jnp.asarray(rng.uniform(0, 100, 500), jnp.float32)
    t = jnp.asarray(rng.uniform(-0.1, 0.3, 500), jnp.float32)
    dg, hg = grid.sample(x, y, t)
    ds, hs = static.sample(x, y, t)
    assert dg.shape == ds.shape == (2, 500)
    assert float(jnp.max(jnp.abs(jnp.sqrt(dg) - jnp.sqrt(ds)))) <= sc.cell_km
    np.testing.assert_allclose(np.asarray(hg), np.asarray(hs), atol=0.1)
    # With a 2 km diffusion the zone is a disc of a few km around the threat (the
    # derived sigma of stopped threats is 0: their position is known).
    fcd = uah_jax.forecast(key, sc, horizon_h=0.2, particles=16, sigma=2.0)
    dd, _ = fcd.field().sample(x, y, t)
    gap = np.sqrt(np.asarray(ds)) - np.sqrt(np.asarray(dd))
    assert gap.min() >= -0.05 and gap.max() <= 3 * 2.0 + sc.cell_km


FAST = MotionTable(gun=MotionParams(0.98, 0.97, 0.99, 0.45, 0.99, 50.0, 60.0))


@pytest.fixture(scope="module")
def crossing():
    """A fast, nearly straight gun heading north across the S->T line y = 50."""
    sc = flat_scenario((Threat("gun", 40.0, 30.0, heading_deg=90, speed_kmh=60.0,
                               radius_km=8.0),), motion=FAST)
    fc = uah_jax.forecast(jax.random.key(3), sc, horizon_h=0.6, particles=128,
                                  crop_cells=101, distance_rows=80)
    return sc, fc


def test_predicted_zone_moves_with_the_threat(crossing):
    sc, fc = crossing
    fld = fc.field()
    x = jnp.asarray([40.0, 40.0, 40.0])
    y = jnp.asarray([30.0, 50.0, 50.0])
    t = jnp.asarray([0.0, 0.0, 20.0 / 60.0])
    d2, _ = fld.sample(x, y, t)
    d = np.sqrt(np.asarray(d2[0]))
    assert d[0] == 0.0  # at t = 0 the zone is the observed position
    assert d[1] >= 15.0  # ... 20 km south of the line
    assert d[2] <= 3.0  # 20 min later (20 km at 60 km/h) it is on the line


def test_cost_rises_where_and_when_the_zone_is(crossing):
    sc, fc = crossing
    n = 10
    ys_line = np.full(n, 50.0)
    zs = np.full(n, 500.0)
    e_line = jnp.asarray(np.concatenate([ys_line, zs]), jnp.float32)
    e_far = jnp.asarray(np.concatenate([np.full(n, 95.0), zs]), jnp.float32)

    def inside_and_f2(t0, e):
        pb = uah_jax.make_problem(sc, field=fc.field(), n_waypoints=n, t0=t0)
        pts = uah_jax.cost.path_points(pb, e)
        d2, _ = pb.field.sample(pts[0][:, 0], pts[0][:, 1], pts[1])
        inside = int(jnp.sum(d2 <= pb.field.radius[:, None] ** 2))
        return inside, float(uah_jax.cost_terms(pb, e).f2)

    # The UAH (200 km/h from x = 2) reaches x = 40 after 0.19 h; the threat reaches
    # y = 50 after ~0.33 h. Starting 0.14 h late, the path meets the predicted zone.
    in_late, f2_late = inside_and_f2(0.14, e_line)
    in_now, f2_now = inside_and_f2(0.0, e_line)
    in_far_late, f2_far_late = inside_and_f2(0.14, e_far)
    in_far_now, f2_far_now = inside_and_f2(0.0, e_far)
    assert in_late > 0 and in_late > in_now
    assert f2_late > 1.5 * f2_now
    assert in_far_late == in_far_now == 0
    assert f2_far_late == pytest.approx(f2_far_now, rel=0.5)
    assert f2_far_late < f2_late / 3


def test_padded_slots_are_inactive_and_far(map1):
    fc = uah_jax.forecast(jax.random.key(0), map1, horizon_h=0.1, pad_to=6, **OPTS)
    assert fc.table.shape[3] == 6
    assert np.asarray(fc.active).tolist() == [True] * 4 + [False] * 2
    d = np.asarray(fc.table[..., 4:, 0], np.float32)
    assert np.all(d == FAR_KM)
    assert np.all(np.isinf(np.asarray(fc.distance)[4:]))
    pb = uah_jax.make_problem(map1, field=fc.field())
    e = 0.5 * (pb.lower + pb.upper)
    assert np.isfinite(float(uah_jax.path_cost(pb, e)))


@pytest.mark.parametrize("kw, match", [
    (dict(particles=0), "particles"),
    (dict(coverage=1.5), "coverage"),
    (dict(sigma=-1.0), "sigma"),
    (dict(nonsense=1), "unknown forecast option"),
    (dict(horizon_h=-1.0), "horizon_h"),
    (dict(distance_rows=64, crop_cells=32), "distance_rows"),
    (dict(crop_cells=5), "crop_cells"),
    (dict(field_dtype="int8"), "field_dtype"),
])
def test_forecast_validation(map1, kw, match):
    with pytest.raises(ValueError, match=match):
        uah_jax.forecast(jax.random.key(0), map1, **kw)


def test_states_validation(map1):
    st = uah_jax.threats.initial_states(map1)
    with pytest.raises(ValueError, match="states"):
        uah_jax.forecast(jax.random.key(0), map1,
                                 states=st._replace(x=jnp.zeros(3)))
    with pytest.raises(ValueError, match="inside the map"):
        uah_jax.forecast(jax.random.key(0), map1,
                                 states=st._replace(x=jnp.full(4, 500.0)))


def test_overflowing_crop_warns(map1):
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        uah_jax.forecast(jax.random.key(0), map1, horizon_h=0.3, crop_cells=13,
                                 distance_rows=13, particles=64)
    assert any("crop" in str(r.message) for r in rec)


@pytest.mark.slow
def test_forecast_defaults_map2():
    sc = uah_jax.scenarios.map2()
    fc = uah_jax.forecast(jax.random.key(0), sc)
    assert fc.table.shape == (201, 201, 106, 6, 2)
    assert bool(np.all(np.asarray(fc.fits))) and bool(np.all(np.asarray(fc.exact)))
    prob = np.asarray(fc.prob)
    np.testing.assert_allclose(prob.sum(axis=(2, 3)), 1.0, rtol=1e-5)


def test_forecast_pictures(tmp_path, fc1, map1):
    """The three pictures of a forecast (here, where the forecast is already made)."""
    from uah_jax.plot import forecast_figures

    paths = forecast_figures(map1, fc1, str(tmp_path / "a"), n_times=3, n_tracks=5)
    assert [p.rsplit("_", 1)[1] for p in paths] == ["diffusion.png", "zones.png", "tracks.png"]
    for p in paths:
        with open(p, "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"


def test_disc_field_approximates_grid_field(fc1, map1, key):
    disc = fc1.disc_field()
    assert float(disc.fit_error_km) < 2 * map1.cell_km
    rng = np.random.default_rng(1)
    x = jnp.asarray(rng.uniform(0, 200, 3000), jnp.float32)
    y = jnp.asarray(rng.uniform(0, 200, 3000), jnp.float32)
    t = jnp.asarray(rng.uniform(-0.1, 0.6, 3000), jnp.float32)
    dg, _ = fc1.field().sample(x, y, t)
    dd, hd = disc.sample(x, y, t)
    assert dd.shape == hd.shape == (4, 3000)
    err = np.abs(np.sqrt(np.asarray(dg)) - np.sqrt(np.asarray(dd)))
    # The clouds of the default speed model ("recover") spread ~20 km in 0.5 h and are
    # not round: the disc is a looser fit there than for compact zones.
    assert err.max() <= 5 * map1.cell_km and err.mean() <= map1.cell_km
    pb = uah_jax.make_problem(map1, field=disc)
    assert np.isfinite(float(uah_jax.path_cost(pb, 0.5 * (pb.lower + pb.upper))))
    # A static threat: its disc collapses on the threat's node.
    sc = flat_scenario((Threat("gun", 40.0, 55.0, speed_kmh=0.0, radius_km=20.0),))
    fc = uah_jax.forecast(key, sc, horizon_h=0.2, sigma=0.0, particles=16)
    d2, _ = fc.disc_field().sample(x * 0.5, y * 0.5, t)
    ds, _ = uah_jax.static_field(sc).sample(x * 0.5, y * 0.5, t)
    assert float(jnp.max(jnp.abs(jnp.sqrt(d2) - jnp.sqrt(ds)))) <= sc.cell_km
    with pytest.raises(ValueError, match="degree"):
        fc.disc_field(degree=-1)


# -- zones without the table; point queries -------------------------------------------

def test_forecast_zones_then_add_table_equals_forecast(fc1, map1):
    fz = uah_jax.threats.forecast_zones(jax.random.key(0), map1, horizon_h=0.5, **OPTS)
    assert fz.table is None and fz.exact is None
    with pytest.raises(ValueError, match="add_table"):
        fz.field()
    for name in ("zone_crop", "origin", "prob_crop", "tau", "fits", "times"):
        assert np.array_equal(np.asarray(getattr(fz, name)), np.asarray(getattr(fc1, name)))
    full = uah_jax.threats.add_table(fz, map1)
    assert np.array_equal(np.asarray(full.table), np.asarray(fc1.table))
    assert np.array_equal(np.asarray(full.exact), np.asarray(fc1.exact))


def test_distance_at_matches_brute_force_on_dense_zones(fc1, map1):
    rng = np.random.default_rng(3)
    p = 40
    x, y = rng.uniform(0, 200, p), rng.uniform(0, 200, p)
    t = rng.uniform(-0.1, 0.6, p)  # includes times outside the slices (clamped)
    got = np.asarray(fc1.distance_at(x, y, t))
    zones, ts = np.asarray(fc1.zones), np.asarray(fc1.times, np.float64)
    s = len(ts)
    gx = np.arange(zones.shape[3]) * map1.cell_km
    gy = np.arange(zones.shape[2]) * map1.cell_km
    ref = np.empty_like(got)
    for q in range(p):
        u = np.clip((t[q] - ts[0]) / (ts[1] - ts[0]), 0, s - 1)
        s0 = min(int(u), s - 2)
        for k in range(zones.shape[0]):
            d = []
            for si in (s0, s0 + 1):
                ii, jj = np.nonzero(zones[k, si])
                d.append(np.sqrt(((x[q] - gx[jj]) ** 2 + (y[q] - gy[ii]) ** 2).min()))
            ref[k, q] = d[0] + (u - s0) * (d[1] - d[0])
    np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-4)
    # The table's bilinear node distances agree within a cell's diagonal.
    grid = np.sqrt(np.asarray(fc1.field().sample(jnp.asarray(x, jnp.float32),
                                                 jnp.asarray(y, jnp.float32),
                                                 jnp.asarray(t, jnp.float32))[0]))
    assert np.max(np.abs(grid - got)) <= np.sqrt(2) * map1.cell_km


# -- the package's layout and its public names ----------------------------------------

def test_threats_forecast_is_the_package_and_uah_jax_forecast_the_function():
    import importlib
    import types

    from uah_jax.threats.forecast.api import forecast
    from uah_jax.threats.forecast.config import ForecastConfig
    from uah_jax.threats.forecast.result import Forecast

    assert isinstance(uah_jax.threats.forecast, types.ModuleType)
    assert uah_jax.forecast is forecast and uah_jax.threats.forecast.forecast is forecast
    import uah_jax.threats.forecast.config as cfg_module  # resolves: a module, not a function

    assert cfg_module is importlib.import_module("uah_jax.threats.forecast.config")
    assert uah_jax.threats.ForecastConfig is ForecastConfig
    assert uah_jax.threats.Forecast is Forecast


def test_split_options_sorts_every_option_into_one_group():
    from uah_jax.threats.forecast.config import (
        OPTION_NAMES,
        ForecastConfig,
        ForecastParams,
        HostOptions,
        split_options,
    )

    opts = split_options(dict(particles=64, crop_cells=50, dt_h=0.05, speed_model="paper",
                              check=False, coverage=0.9, sigma=1.0))
    assert opts.config == ForecastConfig(particles=64, crop_cells=50)
    assert opts.host == HostOptions(dt_h=0.05, speed_model="paper", check=False)
    assert opts.params == ForecastParams(coverage=0.9, sigma=1.0)
    groups = [f.name for f in dataclasses.fields(ForecastConfig)]
    groups += [f.name for f in dataclasses.fields(HostOptions)] + list(ForecastParams._fields)
    assert sorted(groups) == sorted(OPTION_NAMES) and len(set(groups)) == len(groups)
    # the static argument of the zones program holds only what shapes it
    assert {f.name for f in dataclasses.fields(ForecastConfig)} == {
        "particles", "normalize_kernel", "crop_cells", "distance_rows", "field_dtype"}
    with pytest.raises(ValueError, match="unknown forecast option"):
        split_options({"colour": 1})
    with pytest.raises(ValueError, match="coverage"):
        split_options({"coverage": 0.0})
    with pytest.raises(ValueError, match="check"):
        split_options({"check": "yes"})


def test_host_options_do_not_recompile_the_zones_program(map1):
    # Settled shapes (same slice count and kernel size): dt_h, slope_block, hold_stopped,
    # check and truncate reach the program as data.
    kw = dict(horizon_h=0.2, particles=16)
    uah_jax.threats.forecast_zones(jax.random.key(0), map1, **kw)
    before = stages.zones_program._cache_size()
    for host in (dict(slope_block=False), dict(hold_stopped=False), dict(check=False),
                 dict(dt_h=0.2 / 6), dict(truncate=3.2), dict(speed_model="paper")):
        uah_jax.threats.forecast_zones(jax.random.key(0), map1, **kw, **host)
    assert stages.zones_program._cache_size() == before


def test_forecast_inputs_are_what_the_programs_receive(fc1, map1):
    from uah_jax.threats.forecast.inputs import forecast_inputs

    inp = forecast_inputs(map1, 0.0, 0.5, **OPTS)
    assert inp.n_slices == fc1.times.shape[0]
    assert inp.options.config.particles == OPTS["particles"]
    assert inp.kernel.shape[0] == inp.n_slices  # sigma_growth="sqrt": one per slice
    np.testing.assert_array_equal(np.asarray(inp.active), np.asarray(fc1.active))
    np.testing.assert_array_equal(np.asarray(inp.init.x), np.asarray(fc1.tracks.x[:, 0, 0]))


def test_zone_discs_hold_the_zones_centroid_and_area(fc1, map1):
    d = fc1.zone_discs()
    zones = np.asarray(fc1.zones)
    assert d.shape == zones.shape[:2] + (3,) and d.dtype == np.float64
    k, s = 1, -1
    ii, jj = np.nonzero(zones[k, s])
    np.testing.assert_allclose(d[k, s, 0], jj.mean() * map1.cell_km, rtol=1e-12)
    np.testing.assert_allclose(d[k, s, 1], ii.mean() * map1.cell_km, rtol=1e-12)
    np.testing.assert_allclose(d[k, s, 2], np.sqrt(ii.size / np.pi) * map1.cell_km,
                               rtol=1e-12)
