"""The frames of the waypoint planes (eq. 1; docs/model.md §2.2): the paper's x-planes and
the planes perpendicular to the S→T line, against hand-worked NumPy geometry; ``"auto"``
keeps the presets bit-identical; missions in any direction are planned and pass the dense
whole-path verdict."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import uah_jax
from uah_jax.cost import PLANES, path_to_e
from uah_jax.plan import Encoding, encode, plan_path
from uah_jax.scenario import NoFlyZone, Scenario, TerrainSpec, Threat

N, M = 8, 2
SMALL = dict(colony_size=20, max_evals=3000)
WORLD = dict(bounds=(0.0, 60.0, 0.0, 60.0, 0.0, 1000.0), cell_km=0.5,
             terrain=TerrainSpec(style="map1", seed=3))
Z = 500.0  # above the world's highest ground (433 m)


def _world(start, target, obstacles=True):
    """60 x 60 km, 0.5 km cells; a radar on the S-T line's midpoint and a square no-fly
    zone beside the line a third of the way along (only when ``obstacles``)."""
    s, t = np.asarray(start[:2], float), np.asarray(target[:2], float)
    d = t - s
    u = d / np.hypot(*d)
    nrm = np.array([-u[1], u[0]])
    mid = 0.5 * (s + t)
    c = s + 0.3 * d + 5.0 * nrm
    ring = tuple((float(c[0] + dx), float(c[1] + dy))
                 for dx, dy in ((-2.5, -2.5), (2.5, -2.5), (2.5, 2.5), (-2.5, 2.5), (-2.5, -2.5)))
    extra = {}
    if obstacles:
        extra = dict(threats=(Threat("radar", float(mid[0]), float(mid[1]), radius_km=7.0),),
                     zones=(NoFlyZone(polygons=((ring,),), name="box", margin_km=0.5),))
    return Scenario(name="world", start=tuple(start), target=tuple(target), **WORLD, **extra)


def _rotation_waypoints(start, target, n, E):
    """Hand-worked: the plane frame is the map frame turned by the S→T heading theta, so
    p_k = S + R(theta) (a_k, v_k), a_k = k |ST| / (n+1)."""
    s, t = np.asarray(start, np.float64), np.asarray(target, np.float64)
    theta = math.atan2(t[1] - s[1], t[0] - s[0])
    rot = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    a = math.hypot(t[0] - s[0], t[1] - s[1]) * np.arange(1, n + 1) / (n + 1)
    xy = s[None, :2] + (rot @ np.stack([a, E[:n]]))[:, :].T
    mid = np.concatenate([xy, E[n:, None]], axis=1)
    return np.concatenate([s[None], mid, t[None]])


def _random_E(p, rng, count):
    lo, hi = np.asarray(p.lower, np.float64), np.asarray(p.upper, np.float64)
    return lo + (hi - lo) * rng.uniform(size=(count, lo.shape[0]))


@pytest.mark.parametrize("start, target", [((30.0, 4.0, Z), (30.0, 56.0, Z)),
                                           ((56.0, 30.0, Z), (4.0, 34.0, Z)),
                                           ((15.0, 5.0, Z), (40.0, 48.3, Z))])
def test_decode_st_is_a_rotation(start, target):
    p = uah_jax.make_problem(_world(start, target, False), n_waypoints=5, planes="st")
    assert p.planes == "st" and p.columns is None and uah_jax.cost.point_x(p) is None
    rng = np.random.default_rng(0)
    for E in _random_E(p, rng, 4):
        got = np.asarray(uah_jax.decode(p, jnp.asarray(E, jnp.float32)), np.float64)
        ref = _rotation_waypoints(start, target, 5, E)
        np.testing.assert_allclose(got, ref, atol=2e-5 * 60, rtol=1e-6)
        # sample_path's waypoints are the same map points (the cost reads them)
        q = uah_jax.cost.sample_path(p, jnp.asarray(E, jnp.float32))
        np.testing.assert_allclose(np.stack([q.wx, q.wy, q.wz], axis=1), got, rtol=1e-6,
                                   atol=1e-5)
    # the straight line: v = 0, on the segment S-T
    line = np.asarray(uah_jax.decode(p, uah_jax.straight_line(p)), np.float64)
    np.testing.assert_allclose(line, _rotation_waypoints(start, target, 5, np.concatenate(
        [np.zeros(5), np.asarray(uah_jax.straight_line(p))[5:]])), atol=1e-4)
    np.testing.assert_array_equal(np.asarray(uah_jax.plan.straight_e(p)),
                                  np.asarray(uah_jax.straight_line(p)))


def _interval_by_bisection(c, nrm, rect, sign):
    """The largest |v| (with the sign ``sign``) keeping ``c + v nrm`` in ``rect``."""
    inside = lambda v: (rect[0] - 1e-12 <= c[0] + v * nrm[0] <= rect[1] + 1e-12  # noqa: E731
                        and rect[2] - 1e-12 <= c[1] + v * nrm[1] <= rect[3] + 1e-12)
    lo, hi = 0.0, 200.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if inside(sign * mid) else (lo, mid)
    return sign * lo


@pytest.mark.parametrize("start, target", [((30.0, 4.0, Z), (30.0, 56.0, Z)),
                                           ((15.0, 5.0, Z), (40.0, 48.3, Z)),
                                           ((58.0, 2.0, Z), (3.0, 59.0, Z))])
def test_st_box_per_plane(start, target):
    sc = _world(start, target, False)
    p = uah_jax.make_problem(sc, n_waypoints=7, planes="st")
    s, t = np.asarray(start[:2]), np.asarray(target[:2])
    u = (t - s) / np.hypot(*(t - s))
    nrm = np.array([-u[1], u[0]])
    rect = sc.bounds[:4]
    lo, hi = np.asarray(p.lower), np.asarray(p.upper)
    for k in range(7):
        c = s + (k + 1) / 8 * (t - s)
        np.testing.assert_allclose(lo[k], _interval_by_bisection(c, nrm, rect, -1.0), atol=1e-4)
        np.testing.assert_allclose(hi[k], _interval_by_bisection(c, nrm, rect, 1.0), atol=1e-4)
    np.testing.assert_array_equal(lo[7:], 0.0)
    np.testing.assert_array_equal(hi[7:], 1000.0)
    # the box's corners decode onto the map edge (within float32 rounding)
    for E in (lo, hi):
        w = np.asarray(uah_jax.decode(p, jnp.asarray(E)))
        assert np.all(w[:, 0] >= -1e-4) and np.all(w[:, 0] <= 60 + 1e-4)
        assert np.all(w[:, 1] >= -1e-4) and np.all(w[:, 1] <= 60 + 1e-4)
        edge = np.minimum.reduce([w[1:-1, 0], 60 - w[1:-1, 0], w[1:-1, 1], 60 - w[1:-1, 1]])
        np.testing.assert_allclose(edge, 0.0, atol=1e-4)
    # the sine encoding's amplitude A is the widest plane's width
    enc = encode(p, Encoding(3, "terrain"), whole_path=False)
    np.testing.assert_allclose(float(enc.upper[0]), float(np.max(hi[:7] - lo[:7])), rtol=1e-6)


@pytest.mark.parametrize("planes, start, target", [
    ("x", (2.0, 10.0, Z), (58.0, 40.0, Z)),
    ("st", (2.0, 10.0, Z), (58.0, 40.0, Z)),
    ("st", (30.0, 4.0, Z), (30.0, 56.0, Z)),
    ("st", (56.0, 30.0, Z), (4.0, 34.0, Z)),
])
def test_path_to_e_round_trip(planes, start, target):
    p = uah_jax.make_problem(_world(start, target, False), n_waypoints=6, planes=planes)
    for E in _random_E(p, np.random.default_rng(1), 5):
        E32 = jnp.asarray(E, jnp.float32)
        w = np.asarray(uah_jax.decode(p, E32), np.float64)
        # a denser polyline of the same path (midpoints added) crosses the planes there too
        dense = np.concatenate([w[:-1, None], 0.5 * (w[:-1] + w[1:])[:, None]], axis=1)
        dense = np.concatenate([dense.reshape(-1, 3), w[-1:]])
        for poly in (w, dense):
            back = path_to_e(p, poly)
            # float32 waypoints: ~1e-5 km off their plane, times a climb of up to ~0.1 m/m
            np.testing.assert_allclose(back[:6], np.asarray(E32[:6]), atol=2e-4)
            np.testing.assert_allclose(back[6:], np.asarray(E32[6:]), atol=1e-2)


def test_path_to_e_hand_worked_and_clipped(map1):
    p = uah_jax.make_problem(map1, n_waypoints=3)  # planes at x = 62, 108, 154
    # A polyline that doubles back in x (16 -> 100 -> 40 -> 200): each plane takes its
    # first crossing. x = 62 on the first leg (f = 46/84); x = 108 and 154 on the last
    # leg (f = 68/160, 114/160), where y runs 60 -> 400 and leaves the map (y <= 200).
    pts = np.array([[16.0, 17.0, 100.0], [100.0, 101.0, 300.0], [40.0, 60.0, 200.0],
                    [200.0, 400.0, 900.0]])
    E = path_to_e(p, pts)
    want = [17.0 + 46.0, 200.0, 200.0,  # 60 + 340 f = 204.5, 302.25: clipped to 200
            100.0 + 46.0 / 84.0 * 200.0, 200.0 + 0.425 * 700.0, 200.0 + 0.7125 * 700.0]
    np.testing.assert_allclose(E, want, rtol=1e-6)
    # rising x: np.interp, as the mission driver did
    line = np.array([[16.0, 17.0, 100.0], [100.0, 101.0, 300.0], [200.0, 150.0, 400.0]])
    np.testing.assert_allclose(path_to_e(p, line),
                               [63.0, 101.0 + 0.08 * 49.0, 101.0 + 0.54 * 49.0,
                                100.0 + 46.0 / 84.0 * 200.0, 308.0, 354.0], rtol=1e-6)
    with pytest.raises(ValueError, match=r"`points` must be a finite \[m, 3\] array"):
        path_to_e(p, pts[:1])


def _leaves_equal(a, b):
    la, ta = jax.tree_util.tree_flatten(a)
    lb, tb = jax.tree_util.tree_flatten(b)
    assert ta == tb
    for x, y in zip(la, lb):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


@pytest.mark.parametrize("name", ["map1", "map2"])
def test_auto_is_the_papers_frame_on_the_presets(presets, name):
    sc = presets[name]
    auto = uah_jax.make_problem(sc, n_waypoints=N, segment_samples=M)
    x = uah_jax.make_problem(sc, n_waypoints=N, segment_samples=M, planes="x")
    assert auto.planes == x.planes == "x" and auto.axis is None
    _leaves_equal(auto, x)
    # the planes are the paper's x-planes, the box the map's y range (eqs. 1, 20)
    s, t = sc.start, sc.target
    planes = s[0] + (t[0] - s[0]) * np.arange(1, N + 1) / (N + 1)
    np.testing.assert_allclose(np.asarray(x.xs), planes, rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(x.lower[:N]), sc.bounds[2])
    Es = jnp.asarray(_random_E(x, np.random.default_rng(2), 16), jnp.float32)
    cost = jax.jit(jax.vmap(uah_jax.path_cost, in_axes=(None, 0)))
    np.testing.assert_array_equal(np.asarray(cost(auto, Es)), np.asarray(cost(x, Es)))
    np.testing.assert_array_equal(np.asarray(uah_jax.decode(auto, Es[0])),
                                  np.asarray(uah_jax.decode(x, Es[0])))
    # a replan from a point of the mission keeps the scenario's frame
    assert uah_jax.make_problem(sc, start=(100.0, 150.0, 300.0)).planes == "x"


def test_planes_option_and_refusals(map1):
    with pytest.raises(ValueError, match=r"`planes` \(='y'\) must be one of"):
        uah_jax.make_problem(map1, planes="y")
    assert PLANES == ("auto", "x", "st")
    north = _world((30.0, 4.0, Z), (30.0, 56.0, Z), False)
    assert uah_jax.make_problem(north).planes == "st"
    with pytest.raises(ValueError, match="must differ from the target in x for planes='x'"):
        uah_jax.make_problem(north, planes="x")
    with pytest.raises(ValueError, match=r"must differ from the target in \(x, y\)"):
        uah_jax.make_problem(north, start=(30.0, 56.0, 700.0))
    # auto: within 45 degrees of +x is "x" (the boundary included), the rest "st"
    for target, mode in (((50.0, 40.0, Z), "x"), ((46.0, 40.0, Z), "x"),
                         ((40.0, 44.0, Z), "st"), ((1.0, 5.0, Z), "st")):
        assert uah_jax.make_problem(_world((10.0, 4.0, Z), target, False)).planes == mode
    # replace keeps the frame and its geometry
    p = uah_jax.make_problem(north, n_waypoints=4)
    q = p.replace(t0=jnp.float32(0.5))
    assert q.planes == "st" and q.columns is None
    np.testing.assert_array_equal(np.asarray(q.axis), np.asarray(p.axis))


def test_st_cost_equals_x_cost_along_plus_x():
    """S→T exactly along +x: the st frame's planes are the x-planes and v = y − S.y, so
    the same physical path costs the same in both frames (up to float32 rounding)."""
    sc = _world((2.0, 30.0, Z), (58.0, 30.0, Z))
    px = uah_jax.make_problem(sc, n_waypoints=N, segment_samples=M, planes="x")
    ps = uah_jax.make_problem(sc, n_waypoints=N, segment_samples=M, planes="st")
    np.testing.assert_allclose(np.asarray(ps.axis), [1.0, 0.0])
    np.testing.assert_allclose(np.asarray(ps.lower[:N]), np.asarray(px.lower[:N]) - 30.0)
    np.testing.assert_allclose(np.asarray(ps.upper[:N]), np.asarray(px.upper[:N]) - 30.0)
    rng = np.random.default_rng(3)
    line = np.asarray(uah_jax.straight_line(px), np.float64)
    Ex = line + np.concatenate([rng.normal(0.0, 6.0, (32, N)), rng.normal(0.0, 60.0, (32, N))],
                               axis=1)
    Ex = np.clip(Ex, np.asarray(px.lower), np.asarray(px.upper)).astype(np.float32)
    Es = Ex.copy()
    Es[:, :N] -= 30.0
    np.testing.assert_allclose(np.asarray(jax.vmap(uah_jax.decode, in_axes=(None, 0))(ps, Es)),
                               np.asarray(jax.vmap(uah_jax.decode, in_axes=(None, 0))(px, Ex)),
                               atol=1e-4)
    terms = jax.jit(jax.vmap(uah_jax.cost_terms, in_axes=(None, 0)))
    tx, ts = terms(px, jnp.asarray(Ex)), terms(ps, jnp.asarray(Es))
    for name in tx._fields:
        np.testing.assert_allclose(np.asarray(getattr(ts, name)), np.asarray(getattr(tx, name)),
                                   rtol=2e-4, atol=1e-3, err_msg=name)
    assert float(jnp.max(tx.f2)) > 0  # the paths do meet the threats
    ax = uah_jax.assess_many(px, jnp.asarray(Ex))
    as_ = uah_jax.assess_many(ps, jnp.asarray(Es))
    np.testing.assert_array_equal(np.asarray(ax.success), np.asarray(as_.success))
    np.testing.assert_allclose(np.asarray(as_.clearance), np.asarray(ax.clearance), atol=0.05)


def test_st_end_altitudes_clear_the_end_segments():
    """The terrain rule's end tables in the st frame: p_1 (p_n) at the tabulated altitude
    clears the whole first (last) segment per the dense verdict."""
    sc = _world((15.0, 5.0, 300.0), (40.0, 48.3, 300.0), False)
    p = uah_jax.make_problem(sc, n_waypoints=N, segment_samples=M)
    ends = uah_jax.plan.lift.end_altitudes(p)
    assert ends.y0_last is not None
    lo, hi = np.asarray(p.lower), np.asarray(p.upper)
    v = np.linspace(0.05, 0.95, 7)
    for f in v:
        E = np.concatenate([np.zeros(N), np.full(N, 900.0)]).astype(np.float32)
        E[0] = lo[0] + f * (hi[0] - lo[0])
        E[N - 1] = lo[N - 1] + f * (hi[N - 1] - lo[N - 1])
        z1, zn = (float(z) for z in ends.required(jnp.float32(E[0]), jnp.float32(E[N - 1])))
        E[N], E[2 * N - 1] = min(z1 + 1.0, 1000.0), min(zn + 1.0, 1000.0)
        a = uah_jax.assess(p, jnp.asarray(E))
        clear = np.asarray(a.clearance)
        assert clear[0] >= -0.5 and clear[-1] >= -0.5, (f, clear[[0, -1]])


@pytest.mark.parametrize("start, target", [
    ((30.0, 4.0, Z), (30.0, 56.0, Z)),  # north-south: start.x == target.x
    ((56.0, 30.0, Z), (4.0, 34.0, Z)),  # westward
    ((15.0, 5.0, Z), (15.0 + 50.0 * math.cos(math.radians(60)),
                      5.0 + 50.0 * math.sin(math.radians(60)), Z)),  # 60 degrees from +x
], ids=["north-south", "west", "diagonal-60"])
def test_missions_in_any_direction_succeed(start, target):
    p = uah_jax.make_problem(_world(start, target), n_waypoints=N, segment_samples=M)
    assert p.planes == "st"
    straight = uah_jax.assess(p, uah_jax.straight_line(p))
    assert not bool(straight.clear)
    r = plan_path(jax.random.key(0), p, **SMALL)
    assert bool(r.assessment.success), (r.assessment.closest, r.assessment.clearance)
    w = np.asarray(r.waypoints)
    np.testing.assert_allclose(w[0], start, atol=1e-4)
    np.testing.assert_allclose(w[-1], target, atol=1e-4)
    assert np.all((w[:, :2] >= -1e-4) & (w[:, :2] <= 60 + 1e-4))
    np.testing.assert_allclose(float(r.cost), float(uah_jax.path_cost(p, r.E)), rtol=1e-6)
