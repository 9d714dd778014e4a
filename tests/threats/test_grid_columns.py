"""The column form of a gridded field (``Problem.columns``): the table interpolated once
at the cost's fixed-x evaluation points must give the field's samples."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import uah_jax
from uah_jax.cost import path_cost, path_points, point_x
from uah_jax.threats.grid_field import GridColumns, GridField, field_columns, sample_field
from uah_jax.threats.polygons import polygon_field, stack_fields


def _trilinear_np(table, x_min, y_min, cell, t0, dt, x, y, t):
    """Independent NumPy reading of a [H, W, S, K, 2] table (float64)."""
    tab = np.asarray(table, np.float64)
    h, w, s, k, _ = tab.shape
    u = np.clip((x - x_min) / cell, 0, w - 1)
    v = np.clip((y - y_min) / cell, 0, h - 1)
    ts = np.clip((t - t0) / dt, 0, s - 1)
    out = np.zeros((len(x), k, 2))
    for p in range(len(x)):
        j0, i0, s0 = min(int(u[p]), w - 2), min(int(v[p]), h - 2), min(int(ts[p]), s - 2)
        fu, fv, fs = u[p] - j0, v[p] - i0, ts[p] - s0
        acc = 0.0
        for di, wi in ((0, 1 - fv), (1, fv)):
            for dj, wj in ((0, 1 - fu), (1, fu)):
                for ds, ws in ((0, 1 - fs), (1, fs)):
                    acc = acc + wi * wj * ws * tab[i0 + di, j0 + dj, s0 + ds]
        out[p] = acc
    return out  # [P, K, 2]


#: J of a batch of paths, jitted: each problem's cost compiles as one program (~1 s)
#: instead of running op by op (a small compilation per primitive, ~4 s per problem);
#: the same function of the same inputs, so the comparisons below read the same values.
_batched_cost = jax.jit(jax.vmap(path_cost, in_axes=(None, 0)))


@pytest.fixture(scope="module")
def scene():
    sc = uah_jax.scenarios.map1()
    fc = uah_jax.forecast(jax.random.key(0), sc, particles=32, horizon_h=1.0)
    return sc, fc.field()


def test_columns_equal_an_independent_trilinear_reading(scene):
    sc, field = scene
    problem = uah_jax.make_problem(sc, field=field, n_waypoints=6, segment_samples=3, t0=0.2)
    assert isinstance(problem.columns, GridColumns)
    rng = np.random.default_rng(0)
    E = jnp.asarray(rng.uniform(np.asarray(problem.lower), np.asarray(problem.upper)),
                    jnp.float32)
    pts, times, _, _, _ = path_points(problem, E)
    x, y, t = (np.asarray(a, np.float64) for a in (pts[:, 0], pts[:, 1], times))
    np.testing.assert_allclose(np.asarray(point_x(problem)), x, rtol=1e-6)
    d2, hgt = sample_field(field, problem.columns, pts[:, 0], pts[:, 1], times)
    ref = _trilinear_np(field.table, float(field.x_min), float(field.y_min),
                        1.0 / float(field.inv_cell), float(field.t0),
                        1.0 / float(field.inv_dt), x, y, t)
    np.testing.assert_allclose(np.sqrt(np.asarray(d2)).T, ref[..., 0], rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(np.asarray(hgt).T, ref[..., 1], rtol=1e-5, atol=1e-3)


def test_cost_and_gradient_with_and_without_columns_agree(scene):
    sc, field = scene
    # n = 6 as in the tests around it: building the columns for these points is then
    # one compiled program (the agreement does not depend on n)
    on = uah_jax.make_problem(sc, field=field, n_waypoints=6)
    off = uah_jax.make_problem(sc, field=field, n_waypoints=6, columns=False)
    assert off.columns is None
    E = jax.random.uniform(jax.random.key(1), (64, 12), minval=on.lower, maxval=on.upper)
    f = _batched_cost
    np.testing.assert_allclose(np.asarray(f(on, E)), np.asarray(f(off, E)), rtol=2e-6)
    g = jax.jit(jax.vmap(jax.grad(lambda e, p: uah_jax.cost.smooth_path_cost(p, e, 10.0)),
                         in_axes=(0, None)))
    ga, gb = np.asarray(g(E, on)), np.asarray(g(E, off))
    np.testing.assert_allclose(ga, gb, rtol=1e-4, atol=1e-6 * np.abs(gb).max())


def test_stacked_fields_and_analytic_fields(scene):
    sc, field = scene
    box = ((90.0, 90.0), (110.0, 90.0), (110.0, 110.0), (90.0, 110.0), (90.0, 90.0))
    zoned = sc.replace(zones=(uah_jax.scenario.NoFlyZone(polygons=((box,),), name="box"),))
    stacked = stack_fields(field, polygon_field(zoned))
    problem = uah_jax.make_problem(zoned, field=stacked, n_waypoints=6)
    assert isinstance(problem.columns, tuple) and problem.columns[1] is None
    off = problem.replace(columns=None)
    E = jax.random.uniform(jax.random.key(2), (32, 12), minval=problem.lower,
                           maxval=problem.upper)
    f = _batched_cost
    np.testing.assert_allclose(np.asarray(f(problem, E)), np.asarray(f(off, E)), rtol=2e-6)
    assert uah_jax.make_problem(sc, n_waypoints=6).columns is None  # static: no table


def test_replace_rebuilds_columns_for_a_new_field(scene):
    sc, field = scene
    problem = uah_jax.make_problem(sc, field=field, n_waypoints=6)
    other = GridField(field.table * 0.5, *field[1:])
    new = problem.replace(field=other)
    want = field_columns(other, point_x(problem))
    np.testing.assert_array_equal(np.asarray(new.columns.table), np.asarray(want.table))
    assert problem.replace(weights=problem.weights * 2).columns is problem.columns


def test_columns_skip_when_too_big(scene, monkeypatch):
    from uah_jax.threats import grid_field

    sc, field = scene
    monkeypatch.setattr(grid_field, "COLUMNS_MAX_BYTES", 1000)
    assert field_columns(field, jnp.zeros(10)) is None
