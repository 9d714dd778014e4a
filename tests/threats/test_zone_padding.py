"""Padded no-fly zones and the disc field's half-cell correction, against independent
computations (``docs/model.md`` §10.5 and §5.9; the cost's d_b of eqs. 25–27).

:func:`uah_jax.threats.polygon_field` pads every zone to a common edge count
(``pad_edges``) and the zone axis to ``pad_to`` slots. Zones of *different* edge counts
— a slanted triangle whose first edge is not horizontal, a polygon with a hole (first
edges slanted too), a multipolygon and a rotated square — are padded together and the
field's inside test (d = 0) and distance are compared with shapely's ``contains`` and
``distance`` at random points of a non-square map. A padding edge that is not empty (a
copy of the zone's first edge) adds crossings to the even-odd count wherever the first
edge straddles the point's y, so an odd number of copies turns the outside left of a
slanted first edge into "inside"; the three ``pad_edges`` below give every zone an odd
padding count at least once.

:class:`~uah_jax.threats.DiscField` summarises a zone of n nodes as a disc of radius
``(sqrt(n / pi) - 1/2) cell`` (the equal-area radius less half a cell: the node grid's
zone reaches half a cell less far than the area it stands for). For one occupied node
the distance is known by hand: ``max(|p - node| - (1/sqrt(pi) - 1/2) cell, 0)``.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uah_jax.scenario import NoFlyZone, Scenario, TerrainSpec, Threat
from uah_jax.threats import (
    DiscField,
    Forecast,
    PolygonField,
    StackedField,
    disc_field,
    polygon_field,
    scenario_field,
)

shapely = pytest.importorskip("shapely")

BOUNDS = (0.0, 60.0, 0.0, 40.0, 0.0, 1000.0)  # non-square: 60 x 40 km

# First edge slanted (10, 5) -> (22, 12): not horizontal. 3 edges.
TRIANGLE = [[(10.0, 5.0), (22.0, 12.0), (8.0, 16.0), (10.0, 5.0)]]
# A pentagon with a quadrilateral hole, both first edges slanted: 5 + 4 = 9 edges.
HOLED = [[(30.0, 4.0), (52.0, 8.0), (50.0, 20.0), (33.0, 21.0), (29.0, 12.0), (30.0, 4.0)],
         [(36.0, 10.0), (45.0, 11.0), (44.0, 16.0), (35.0, 15.0), (36.0, 10.0)]]
# A multipolygon: a triangle and a quadrilateral, 3 + 4 = 7 edges.
MULTI = ([[(5.0, 25.0), (15.0, 24.0), (12.0, 35.0), (5.0, 25.0)]],
         [[(20.0, 26.0), (28.0, 30.0), (24.0, 37.0), (18.0, 33.0), (20.0, 26.0)]])
# A rotated square: 4 edges.
DIAMOND = [[(40.0, 28.0), (48.0, 25.0), (53.0, 32.0), (45.0, 36.0), (40.0, 28.0)]]

ZONES = (NoFlyZone(polygons=(TRIANGLE,), name="triangle", margin_km=1.0),
         NoFlyZone(polygons=(HOLED,), name="holed", kind="missile", margin_km=2.0),
         NoFlyZone(polygons=MULTI, name="multi", kind="radar"),
         NoFlyZone(polygons=(DIAMOND,), name="diamond", margin_km=0.5))
EDGES = (3, 9, 7, 4)  # edges per zone; the largest, 9, is the default pad_edges


@jax.jit
def _sample(field, x, y):
    """``field.sample`` at time 0, compiled once per shape (eager dispatch compiles every
    op for every new shape)."""
    return field.sample(x, y, jnp.zeros(x.shape, jnp.float32))


def _scenario(**kw):
    return Scenario("zones", bounds=BOUNDS, start=(2.0, 2.0, 300.0), target=(58.0, 38.0, 300.0),
                    cell_km=1.0, terrain=TerrainSpec(style="flat"), zones=ZONES, **kw)


def _shapes():
    """The zones as shapely geometries, built from the same rings (the reference)."""
    def poly(rings):
        return shapely.Polygon(rings[0], rings[1:])

    return [poly(TRIANGLE), poly(HOLED), shapely.MultiPolygon([poly(r) for r in MULTI]),
            poly(DIAMOND)]


def _points(n=4000, seed=0):
    """Random points on the map (float32, as the field sees them), plus points left of
    each slanted first edge within its y-range (where a wrong padding edge counts)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(BOUNDS[0], BOUNDS[1], n)
    y = rng.uniform(BOUNDS[2], BOUNDS[3], n)
    extra_y = np.concatenate([rng.uniform(5.5, 11.5, 50), rng.uniform(4.5, 7.5, 50),
                              rng.uniform(25.2, 27.8, 50), rng.uniform(24.2, 24.8, 20)])
    extra_x = np.concatenate([rng.uniform(0.0, 10.0, 50), rng.uniform(0.0, 30.0, 50),
                              rng.uniform(0.0, 40.0, 50), rng.uniform(0.0, 5.0, 20)])
    x = np.concatenate([x, extra_x]).astype(np.float32)
    y = np.concatenate([y, extra_y]).astype(np.float32)
    return x, y


@pytest.mark.parametrize("pad_edges", [None, 10, 13])
def test_padded_zones_of_different_edge_counts_equal_shapely(pad_edges):
    s = _scenario()
    f = polygon_field(s, pad_to=6, pad_edges=pad_edges)
    v = max(EDGES) if pad_edges is None else pad_edges
    assert f.a.shape == f.b.shape == (6, v, 2)
    np.testing.assert_array_equal(np.asarray(f.active), [True] * 4 + [False] * 2)
    np.testing.assert_array_equal(np.asarray(f.kind), [2, 1, 0, 2, 0, 0])
    np.testing.assert_array_equal(np.asarray(f.radius)[:4], [1.0, 2.0, 1.0, 0.5])
    x, y = _points()
    d2, _ = _sample(f, jnp.asarray(x), jnp.asarray(y))
    assert d2.shape == (6, x.shape[0])
    d = np.sqrt(np.asarray(d2, np.float64))
    pts = shapely.points(x.astype(np.float64), y.astype(np.float64))
    for k, geom in enumerate(_shapes()):
        inside = shapely.contains(geom, pts)
        # Points within float32 reach of the boundary may fall either way.
        firm = shapely.distance(geom.boundary, pts) > 1e-3
        assert 0 < inside[firm].sum() < firm.sum()
        np.testing.assert_array_equal(d[k][firm] == 0.0, inside[firm],
                                      err_msg=f"inside test, zone {ZONES[k].name}")
        np.testing.assert_allclose(d[k], shapely.distance(geom, pts), atol=1e-4,
                                   err_msg=f"distance, zone {ZONES[k].name}")
    # The padding itself: empty edges (a == b) after each zone's own edges.
    a, b = np.asarray(f.a), np.asarray(f.b)
    for k, e in enumerate(EDGES):
        np.testing.assert_array_equal(a[k, e:], b[k, e:])
        assert np.all(np.hypot(*(b[k, :e] - a[k, :e]).T) > 0)


def test_far_outside_a_slanted_triangle_reads_outside():
    """A point ~6.7 km west of the triangle, at its slanted first edge's mid height:
    outside for every padding (an odd number of copies of that edge would count it
    inside)."""
    x = np.array([2.5], np.float32)
    y = np.array([8.5], np.float32)
    ref = float(shapely.distance(_shapes()[0], shapely.points(2.5, 8.5)))
    assert ref == pytest.approx(6.75, abs=0.01)
    alone = _scenario().replace(zones=ZONES[:1])
    for s, pads in ((alone, (None, 4, 5, 6, 7)), (_scenario(), (None, 10, 13))):
        for pad in pads:
            f = polygon_field(s, pad_edges=pad)
            d2, _ = _sample(f, jnp.asarray(x), jnp.asarray(y))
            assert float(jnp.sqrt(d2[0, 0])) == pytest.approx(ref, abs=1e-4), pad
    with pytest.raises(ValueError, match=r"`pad_edges` \(=8\) must be >= .* \(9\)"):
        polygon_field(_scenario(), pad_edges=8)


def test_padded_segment_distance_equals_shapely():
    """The exact per-segment distance (the 'clear' verdict) on padded zones."""
    f = polygon_field(_scenario(), pad_edges=13)
    rng = np.random.default_rng(3)
    m = 600
    ax, ay = rng.uniform(0, 60, m), rng.uniform(0, 40, m)
    bx, by = ax + rng.normal(0, 4, m), ay + rng.normal(0, 4, m)
    f32 = [np.asarray(v, np.float32) for v in (ax, ay, bx, by)]
    seg = jax.jit(lambda f, ax, ay, bx, by: f.segment_min(ax, ay, ax * 0, bx, by, bx * 0))
    got = np.asarray(seg(f, *(jnp.asarray(v) for v in f32)), np.float64)
    assert got.shape == (4, m)
    lines = shapely.linestrings(np.stack([np.stack(f32[:2], -1), np.stack(f32[2:], -1)], 1)
                                .astype(np.float64))
    for k, geom in enumerate(_shapes()):
        np.testing.assert_allclose(got[k], shapely.distance(geom, lines), atol=1e-4,
                                   err_msg=ZONES[k].name)


def test_zones_stacked_after_point_threats_keep_their_padding():
    """``scenario_field``: the point threats first, then the padded zones; the zone rows
    of the stack are the zones' own field, equal to shapely."""
    s = _scenario(threats=(Threat("gun", 20.0, 20.0, radius_km=3.0),))
    f = scenario_field(s)
    assert isinstance(f, StackedField) and isinstance(f.fields[1], PolygonField)
    np.testing.assert_array_equal(np.asarray(f.active), [True] * 5)
    x, y = _points(1000, seed=5)
    d2, _ = _sample(f, jnp.asarray(x), jnp.asarray(y))
    d = np.sqrt(np.asarray(d2, np.float64))
    np.testing.assert_allclose(d[0], np.hypot(x - 20.0, y - 20.0), atol=1e-4)
    pts = shapely.points(x.astype(np.float64), y.astype(np.float64))
    for k, geom in enumerate(_shapes()):
        np.testing.assert_allclose(d[1 + k], shapely.distance(geom, pts), atol=1e-4)


# ---------------------------------------------------------------------------------------
# The disc field: one occupied node, by hand
# ---------------------------------------------------------------------------------------

CELL, X0, Y0 = 0.5, -3.0, 2.0  # the grid: node [i, j] at (X0 + j CELL, Y0 + i CELL)


def _one_node_forecast(i0=7, j0=5, h=20, w=16, c=6, s=4, height=123.0):
    """A forecast holding one threat whose zone is the single node ``[i0, j0]`` at every
    slice (a static threat), written by hand: only what ``disc_field`` reads."""
    zone = np.zeros((1, s, c, c), bool)
    origin = np.zeros((1, s, 2), np.int32)
    origin[..., 0], origin[..., 1] = i0 - 2, j0 - 3  # the crop's node (0, 0)
    zone[0, :, 2, 3] = True
    table = np.zeros((h, w, s, 1, 2), np.float32)
    table[..., 1] = -1.0
    table[i0, j0, :, 0, 1] = height
    times = np.linspace(0.0, 0.3, s)
    return Forecast(times=jnp.asarray(times, jnp.float32), origin=jnp.asarray(origin),
                    occupancy_crop=None, prob_crop=None, zone_crop=jnp.asarray(zone),
                    tau=None, fits=None, exact=None, table=jnp.asarray(table), tracks=None,
                    radius=jnp.asarray([4.0], jnp.float32), kind=jnp.asarray([2], jnp.int32),
                    active=jnp.asarray([True]), x_min=jnp.float32(X0),
                    y_min=jnp.float32(Y0), cell_km=jnp.float32(CELL))


def test_disc_field_of_one_node_is_known_by_hand():
    i0, j0 = 7, 5
    disc = disc_field(_one_node_forecast(i0, j0))
    assert isinstance(disc, DiscField)
    assert float(disc.fit_error_km) < 1e-5
    nx, ny = X0 + j0 * CELL, Y0 + i0 * CELL  # the node
    r = (1.0 / math.sqrt(math.pi) - 0.5) * CELL  # equal-area radius less half a cell
    assert r == pytest.approx(0.0321, abs=1e-4)
    # Points on a line through the node (slanted), in and beyond the disc, at times
    # inside and outside the fitted range (clamped: the zone does not move).
    u = np.linspace(-4.0, 4.0, 161)
    x = nx + 0.6 * u
    y = ny + 0.8 * u
    t = np.linspace(-0.2, 0.5, u.size)
    d2, hz = disc.sample(jnp.asarray(x, jnp.float32), jnp.asarray(y, jnp.float32),
                         jnp.asarray(t, jnp.float32))
    assert d2.shape == hz.shape == (1, u.size)
    want = np.maximum(np.abs(u) - r, 0.0)
    np.testing.assert_allclose(np.sqrt(np.asarray(d2[0], np.float64)), want, atol=1e-5)
    np.testing.assert_allclose(np.asarray(hz[0]), 123.0, atol=1e-3)
    # Inside the disc (|u| <= r) the distance is exactly 0.
    assert np.all(np.asarray(d2[0])[np.abs(u) < r - 1e-4] == 0.0)
    # A point off the line, by hand: 3-4-5 from the node.
    d2p, _ = disc.sample(jnp.asarray([nx + 3 * CELL], jnp.float32),
                         jnp.asarray([ny - 4 * CELL], jnp.float32), jnp.zeros(1))
    assert math.sqrt(float(d2p[0, 0])) == pytest.approx(5 * CELL - r, abs=1e-5)
