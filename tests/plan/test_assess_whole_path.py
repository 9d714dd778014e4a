"""The whole-path verdict of ``assess`` against an independent dense NumPy check.

Hand-made paths cut a ridge, a threat's R_max, a polygon zone and a moving forecast zone
*between* two of the cost's sample points: the sampled verdict calls them safe, the
whole-path verdict does not, and the dense reference (every half cell, times
interpolated; ``tests/reference.py``) agrees. Then every plan of small planner batches on
Map 1, Map 2, both forecast problems and the mission's n = 16 that ``assess`` calls a
success must be safe by the dense reference too.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from reference import (
    bilinear_ref,
    ref_dense_check,
    ref_grid_distance,
    ref_point_polygon_distance,
    ref_waypoints,
)

import uah_jax
from uah_jax import NoFlyZone, Scenario, TerrainSpec, Threat
from uah_jax.segments import cubic_min, terrain_clearance
from uah_jax.terrain import Terrain
from uah_jax.threats.grid_field import GridField


def _flat(threats=(), zones=(), cell_km=1.0):
    return Scenario(name="flat", bounds=(0.0, 100.0, 0.0, 100.0, 0.0, 1000.0),
                    start=(0.0, 50.0, 100.0), target=(100.0, 50.0, 100.0), cell_km=cell_km,
                    terrain=TerrainSpec(style="flat"), threats=threats, zones=zones)


def _np_terrain(problem):
    t = problem.terrain
    return (np.asarray(t.heights, np.float64), float(t.cell_km), float(t.x_min),
            float(t.y_min))


def _dense(problem, scenario, E, distance=None, radius=()):
    h, cell, x0, y0 = _np_terrain(problem)
    wps = ref_waypoints(np.asarray(problem.start), np.asarray(problem.target), E,
                        problem.n_waypoints)
    return ref_dense_check(h, cell, x0, y0, wps, float(problem.h_safe),
                           float(problem.speed_kmh), float(problem.t0), distance, radius)


def test_cubic_min_is_the_minimum_of_the_cubic():
    """Catches a wrong derivative root or Newton coefficient: random cubics against a
    brute-force minimum over 20 001 points (NumPy polyfit through the four values)."""
    rng = np.random.default_rng(0)
    v = rng.normal(size=(500, 4)).astype(np.float32) * 10
    got, where = (np.asarray(a) for a in cubic_min(jnp.asarray(v)))
    r = np.linspace(0.0, 1.0, 20001)
    for i in range(v.shape[0]):
        c = np.polyfit([0, 1 / 3, 2 / 3, 1], v[i].astype(np.float64), 3)
        vals = np.polyval(c, r)
        assert got[i] == pytest.approx(vals.min(), abs=1e-3)
        assert np.polyval(c, where[i]) == pytest.approx(got[i], abs=1e-3)


def test_terrain_clearance_matches_a_dense_walk_in_every_direction():
    """Catches missed grid-line crossings (a cell skipped, a direction mishandled): random
    terrain and segments in all directions, due north and due east included, against a
    dense bilinear walk (2 000 points per segment) that can only be higher."""
    rng = np.random.default_rng(1)
    heights = rng.uniform(0.0, 400.0, size=(23, 31))
    cell, x0, y0 = 0.7, -3.0, 5.0
    terrain = Terrain(jnp.asarray(heights, jnp.float32), jnp.float32(x0), jnp.float32(y0),
                      jnp.float32(cell))
    m = 40
    a = np.stack([rng.uniform(x0, x0 + 30 * cell, m), rng.uniform(y0, y0 + 22 * cell, m),
                  rng.uniform(200, 600, m)], axis=1)
    b = np.stack([rng.uniform(x0, x0 + 30 * cell, m), rng.uniform(y0, y0 + 22 * cell, m),
                  rng.uniform(200, 600, m)], axis=1)
    b[0, 0] = a[0, 0]  # due north
    b[1, 1] = a[1, 1]  # due east
    got, _ = terrain_clearance(terrain, jnp.asarray(a, jnp.float32), jnp.asarray(b, jnp.float32))
    got = np.asarray(got)
    s = np.linspace(0.0, 1.0, 2001)
    for i in range(m):
        p = a[i][None, :] + s[:, None] * (b[i] - a[i])[None, :]
        ref = min(p[j, 2] - bilinear_ref(heights, cell, x0, y0, p[j, 0], p[j, 1])
                  for j in range(len(s)))
        # The exact minimum is never above a dense sample, and a 2 000-point walk is
        # within (slope <= 400 m / 0.7 km) x (segment / 2 000) of it.
        assert got[i] <= ref + 1e-2
        assert got[i] >= ref - 0.4 * 571.5 * np.hypot(*(b[i] - a[i])[:2]) / 2000 - 1e-2


def _ridge_problem():
    """Flat ground at 0 m with a 300 m ridge 2 km wide at x = 35 km, across the map."""
    s = _flat()
    p = uah_jax.make_problem(s, n_waypoints=1, segment_samples=4)
    h = np.zeros(np.asarray(p.terrain.heights).shape, np.float32)
    cols = np.arange(h.shape[1]) * float(p.terrain.cell_km) + float(p.terrain.x_min)
    h[:, np.abs(cols - 35.0) <= 1.0] = 300.0
    return s, p.replace(terrain=p.terrain._replace(heights=jnp.asarray(h)))


def test_a_ridge_between_two_samples_fails_the_whole_path_verdict():
    """Catches terrain checked at the sample points only: S -> p1 is sampled at x = 10,
    20, 30, 40 km; the ridge at 34–36 km lies between two samples."""
    s, p = _ridge_problem()
    E = jnp.asarray([50.0, 100.0])  # p1 = (50, 50, 100 m)
    a = uah_jax.assess(p, E)
    ref = _dense(p, s, E)
    assert bool(a.sampled_feasible) and bool(a.sampled_success)
    assert not bool(a.feasible) and not bool(a.success) and int(a.collisions) == 1
    assert not ref["safe"]
    # 100 m flown over a 300 m ridge with H_safe 30 m: 230 m short, by both.
    assert float(a.clearance[0]) == pytest.approx(-230.0, abs=0.5)
    assert float(a.clearance[0]) == pytest.approx(ref["clearance"][0], abs=0.5)


def test_lift_path_repairs_the_ridge_and_the_reference_agrees():
    """Catches a repair that stops short (S fixed: p1 must rise by deficit / s)."""
    s, p = _ridge_problem()
    E2 = uah_jax.plan.lift_path(p, jnp.asarray([50.0, 100.0]))
    a = uah_jax.assess(p, E2)
    ref = _dense(p, s, E2)
    assert bool(a.feasible) and ref["safe"]
    assert float(a.clearance.min()) >= 0.0 and ref["clearance"].min() >= 0.0
    # z(s) = 100 + s (z1 - 100) must reach 330 m at the ridge's near edge s = 34/50.
    assert float(E2[1]) == pytest.approx(100.0 + 231.0 * 50.0 / 34.0, abs=2.0)


def test_a_threat_clipped_between_two_samples_is_not_clear():
    """Catches R_max checked at the sample points only: the samples at x = 30 and 40 km
    are 7.8 km from the gun at (35, 56); the segment passes 6 km from it (R_max 6.5)."""
    s = _flat(threats=(Threat("gun", 35.0, 56.0, speed_kmh=0.0, radius_km=6.5),))
    p = uah_jax.make_problem(s, n_waypoints=1, segment_samples=4)
    E = jnp.asarray([50.0, 100.0])
    a = uah_jax.assess(p, E)
    ref = _dense(p, s, E, lambda x, y, t: np.array([np.hypot(x - 35.0, y - 56.0)]), [6.5])
    assert bool(a.sampled_clear) and not bool(a.clear) and not bool(a.success)
    assert not ref["safe"]
    assert float(a.closest[0]) == pytest.approx(-0.5, abs=1e-4)
    assert ref["closest"][0] == pytest.approx(-0.5, abs=1e-3)
    assert np.asarray(a.intrusions).tolist() == [1]


def test_a_polygon_clipped_between_two_samples_is_not_clear():
    """Catches zones checked at the sample points only: a 1 km square at x 34.5–35.5 km
    across the track (margin 0.2 km) lies between the samples at 30 and 40 km."""
    ring = ((34.5, 49.0), (35.5, 49.0), (35.5, 51.0), (34.5, 51.0), (34.5, 49.0))
    zone = NoFlyZone(polygons=((ring,),), name="box", margin_km=0.2)
    s = _flat(zones=(zone,))
    p = uah_jax.make_problem(s, n_waypoints=1, segment_samples=4)
    E = jnp.asarray([50.0, 100.0])
    a = uah_jax.assess(p, E)
    ref = _dense(p, s, E, lambda x, y, t: np.array([ref_point_polygon_distance([ring], x, y)]),
                 [0.2])
    assert bool(a.sampled_clear) and not bool(a.clear)
    assert not ref["safe"]
    assert float(a.closest[0]) == pytest.approx(-0.2, abs=1e-4)
    # Moved 1 km off the track's side (y 51.3–53.3): 1.3 km from it, clear by both.
    ring2 = tuple((x, y + 2.3) for x, y in ring)
    s2 = _flat(zones=(NoFlyZone(polygons=((ring2,),), margin_km=0.2),))
    p2 = uah_jax.make_problem(s2, n_waypoints=1, segment_samples=4)
    a2 = uah_jax.assess(p2, E)
    ref2 = _dense(p2, s2, E, lambda x, y, t: np.array([ref_point_polygon_distance([ring2], x, y)]),
                  [0.2])
    assert bool(a2.clear) and ref2["safe"]
    assert float(a2.closest[0]) == pytest.approx(ref2["closest"][0], abs=2e-3)


def _moving_zone_field(p):
    """A forecast table whose zone is a point moving north along x = 35 km: at y = 20 km
    at t = 0, y = 80 km at t = 0.4 h (slices every 0.05 h); the path crosses x = 35 km at
    t = 0.175 h, when the point is at y = 46.25 km, 3.75 km from the track."""
    h, cell, x0, y0 = _np_terrain(p)
    rows, cols = h.shape
    ts = np.arange(9) * 0.05
    xs = x0 + np.arange(cols) * cell
    ys = y0 + np.arange(rows) * cell
    table = np.zeros((rows, cols, len(ts), 1, 2), np.float32)
    for i, t in enumerate(ts):
        cy = 20.0 + 150.0 * t
        table[:, :, i, 0, 0] = np.hypot(xs[None, :] - 35.0, ys[:, None] - cy)
    f = GridField(jnp.asarray(table), jnp.float32(0.0), jnp.float32(20.0), jnp.float32(x0),
                  jnp.float32(y0), jnp.float32(1.0 / cell), jnp.asarray([5.0], jnp.float32),
                  jnp.asarray([1], jnp.int32), jnp.asarray([True]))
    return f, table


def test_a_moving_forecast_zone_between_two_samples_is_not_clear():
    """Catches a forecast checked at the sample points and times only: the samples at
    x = 30 and 40 km are flown at 0.15 and 0.2 h, when the zone is 7.1 and 5.3 km from
    them (R_max 5); in between it comes within ~3.9 km of the path."""
    s = _flat()
    p0 = uah_jax.make_problem(s, n_waypoints=1, segment_samples=4)
    f, table = _moving_zone_field(p0)
    p = p0.replace(field=f)
    E = jnp.asarray([50.0, 100.0])
    a = uah_jax.assess(p, E)
    h, cell, x0, y0 = _np_terrain(p)
    ref = _dense(p, s, E, lambda x, y, t: ref_grid_distance(table, 0.0, 0.05, x0, y0, cell,
                                                              x, y, t), [5.0])
    assert bool(a.sampled_clear) and not bool(a.clear)
    assert not ref["safe"]
    # The exact minimum is at most the dense one, and within its step's reach of it.
    assert float(a.closest[0]) <= ref["closest"][0] + 1e-3
    assert float(a.closest[0]) >= ref["closest"][0] - 0.05


# --- Every success of the planner, by the dense reference ---------------------------

def _distance_fn(problem, scenario):
    f = problem.field
    if isinstance(f, GridField):
        table = np.asarray(f.table, np.float64)
        x0, y0 = float(f.x_min), float(f.y_min)
        cell, dt, t0 = 1.0 / float(f.inv_cell), 1.0 / float(f.inv_dt), float(f.t0)
        return (lambda x, y, t: ref_grid_distance(table, t0, dt, x0, y0, cell, x, y, t),
                np.asarray(f.radius)[np.asarray(f.active)], np.asarray(f.active))
    xy = np.asarray(f.xy, np.float64)
    act = np.asarray(f.active)
    return (lambda x, y, t: np.hypot(x - xy[act, 0], y - xy[act, 1]),
            np.asarray(f.radius)[act], act)


def _forecast_problem(name, n):
    scenario = uah_jax.scenarios.get(name)
    field = uah_jax.forecast(jax.random.key(0), scenario).field()
    return scenario, uah_jax.make_problem(scenario, field=field, n_waypoints=n)


@pytest.mark.parametrize("name,forecast", [("map1", False), ("map2", False),
                                           ("map1", True), ("map2", True)])
def test_every_planner_success_is_safe_by_the_dense_reference(name, forecast):
    """Catches the planner returning plans that pass under the terrain or inside a zone
    between the sample points (the mission's n = 16; 4 seeds at a reduced budget)."""
    n = 16
    if forecast:
        s, p = _forecast_problem(name, n)
    else:
        s = uah_jax.scenarios.get(name)
        p = uah_jax.make_problem(s, n_waypoints=n)
    r = uah_jax.plan_paths(jax.random.split(jax.random.key(3), 4), p, max_evals=6000)
    dist, radius, active = _distance_fn(p, s)
    ok = np.asarray(r.assessment.success)
    assert ok.sum() >= 3, f"{name}: only {ok.sum()} of 4 plans succeed"
    for i in range(ok.size):
        E = np.asarray(r.E[i])
        ref = _dense(p, s, E, dist, radius)
        # assess's exact minima are never above the dense walk's.
        assert np.all(np.asarray(r.assessment.clearance[i]) <= ref["clearance"] + 1e-2)
        closest = np.asarray(r.assessment.closest[i])[active]
        assert np.all(closest <= ref["closest"] + 1e-3)
        if ok[i]:
            assert ref["safe"], (name, forecast, i, ref["clearance"].min(), ref["closest"])
