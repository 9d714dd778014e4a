"""The path-planning problem as a pytree, and the decoding of E into waypoints (eq. 1).

A :class:`Problem` holds everything the cost needs as arrays (so optimisers receive it as
*data* and a new forecast or a new start point reuses the compiled program) plus a few
static, shape-setting options (``n_waypoints``, ``segment_samples``, ``kappa2``,
``planes``).

Two frames for the planes of eq. 1 (``make_problem(planes=...)``, docs/model.md §2.2):

* ``"x"`` — the paper: planes x = const between S and T, E = [y_1..y_n, z_1..z_n];
* ``"st"`` — eq. 1 rotated onto the S→T line: with ``u = (T − P)/|T − P|`` (P the plan's
  start) and ``n = (−u_y, u_x)``, waypoint k sits at ``P + a_k u + v_k n``, ``a_k = k
  |T − P| / (n+1)``, and E = [v_1..v_n, z_1..z_n] (v the signed offset, km). Missions in
  any direction then get planes |T − P| / (n+1) apart.

``"auto"`` (default) keeps the paper's frame for missions within 45° of +x and rotates
the others. The x frame's speed tricks (the evaluation points' x fixed, so terrain and
forecast tables are read column-wise) apply to it only; the st frame reads the general
bilinear lookups.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from uah_jax._checks import check_int
from uah_jax.scenario import CostParams, Scenario, UAHParams
from uah_jax.terrain import Terrain, height_by_columns
from uah_jax.threats.polygons import scenario_field

__all__ = ["Problem", "make_problem", "decode", "PathSamples", "sample_path", "straight_line",
           "point_x", "G_ACCEL", "PLANES", "path_to_e", "resolve_planes", "waypoint_xy",
           "frame_xy", "point_heights"]

#: Gravitational acceleration, m/s² (eq. 32).
G_ACCEL = 9.81

#: Frames of the waypoint planes (``make_problem(planes=...)``): ``"auto"`` picks ``"x"``
#: (the paper's planes x = const) for a scenario whose S→T is within 45° of +x, else
#: ``"st"`` (planes perpendicular to the S→T line).
PLANES = ("auto", "x", "st")

_DATA_FIELDS = (
    "start", "target", "xs", "lower", "upper", "terrain", "field", "t0", "weights", "cv",
    "kappa1", "inv_rcs", "lambdas", "h_safe", "h_con", "speed_kmh", "turn_coef",
    "max_turn_rad", "tan_pitch", "d_min", "columns", "axis",
)
_META_FIELDS = ("n_waypoints", "segment_samples", "kappa2", "planes")


@dataclasses.dataclass(frozen=True)
class Problem:
    """Everything :func:`~uah_jax.path_cost` needs (a pytree; four static fields).

    Attributes:
        start, target: ``[3]`` S and T (km, km, m). ``start`` may be a replanning point.
        xs: ``[n]`` where the planes P_1..P_n are along the path's axis (eq. 1): their x
            (km) in the ``"x"`` frame; in the ``"st"`` frame their along-track distance
            ``a_k = k |T − start| / (n+1)`` (km) from ``start`` along ``axis``.
        lower, upper: ``[2n]`` box of E (eq. 20): E = [y_1..y_n, z_1..z_n] in the ``"x"``
            frame (y in the map's y range); E = [v_1..v_n, z_1..z_n] in the ``"st"``
            frame, v per plane in the interval where the plane's line stays inside the
            map rectangle (so every waypoint, and by convexity every segment, does).
        terrain: the :class:`~uah_jax.Terrain`.
        field: a threat field (see :mod:`uah_jax.threats.field`).
        t0: time (h) at ``start``; waypoint arrival times count from it.
        weights: ``[3]`` w1, w2, w3. cv: ``[3]`` cv per type (radar, missile, gun).
        kappa1, inv_rcs: radar constants (eq. 25), ``inv_rcs = 1 / RCS``.
        lambdas: ``[3]`` penalties for yaw, pitch and collision violations.
        h_safe, h_con: m (eqs. 29, 37). speed_kmh: UAH speed, km/h.
        turn_coef: ``g n_max / v^2`` in 1/km (so ``phi_max = turn_coef * L_km``, eq. 32).
        max_turn_rad: cap on phi_max (pi when uncapped). tan_pitch: tan(max pitch).
        d_min: lower clamp of threat distances, km.
        columns: ``field``'s table pre-interpolated at the evaluation points' fixed x
            (:func:`~uah_jax.threats.grid_field.field_columns`; ``None`` for analytic
            fields or when disabled): the cost then reads two table rows per point
            instead of four corners (same values up to float32 rounding). Always
            ``None`` in the ``"st"`` frame (the points' x moves with the path).
        axis: ``[2]`` the unit S→T direction ``u`` (from ``start``) of the ``"st"`` frame;
            a waypoint is ``start + a_k u + v_k n`` with ``n = (−u_y, u_x)``. ``None`` in
            the ``"x"`` frame.
        n_waypoints: n (static). segment_samples: samples inside each segment (static;
            0 = the paper, waypoints only). kappa2: radar exponent (static, so integer
            exponents compile to multiplications). planes: ``"x"`` or ``"st"`` (static;
            the frame of the planes, :data:`PLANES`; ``"auto"`` is resolved by
            :func:`make_problem`).
    """

    start: Any
    target: Any
    xs: Any
    lower: Any
    upper: Any
    terrain: Terrain
    field: Any
    t0: Any
    weights: Any
    cv: Any
    kappa1: Any
    inv_rcs: Any
    lambdas: Any
    h_safe: Any
    h_con: Any
    speed_kmh: Any
    turn_coef: Any
    max_turn_rad: Any
    tan_pitch: Any
    d_min: Any
    columns: Any = None
    axis: Any = None
    n_waypoints: int = 20
    segment_samples: int = 4
    kappa2: float = 1.0
    planes: str = "x"

    def replace(self, **changes) -> Problem:
        """A copy with some data fields changed (e.g. ``field=``, ``t0=``, ``weights=``).

        To plan from a new start point use ``make_problem(scenario, start=..., t0=...)``:
        the planes ``xs``, the ``"st"`` frame's ``axis`` and the box depend on the start and
        are rebuilt there. A new ``field`` (or ``start``, ``target``, ``xs``) rebuilds
        ``columns`` when the problem had them (``"x"`` frame only; the ``"st"`` frame has
        none).
        """
        new = dataclasses.replace(self, **changes)
        if (self.columns is not None and "columns" not in changes
                and {"field", "start", "target", "xs"} & set(changes)):
            from uah_jax.threats.grid_field import field_columns

            new = dataclasses.replace(new, columns=field_columns(new.field, point_x(new)))
        return new


jax.tree_util.register_dataclass(Problem, data_fields=list(_DATA_FIELDS),
                                 meta_fields=list(_META_FIELDS))

_COST_NAMES = {f.name for f in dataclasses.fields(CostParams)}
_UAH_NAMES = {f.name for f in dataclasses.fields(UAHParams)}


def point_x(problem: Problem):
    """``[P]`` x (km) of the cost's evaluation points (fixed by the problem: the planes
    and fixed fractions of the segments between them; see
    :func:`~uah_jax.cost.path_points`). ``None`` in the ``"st"`` frame, where the points'
    x depends on the path."""
    if problem.planes != "x":
        return None
    interp = _interp_matrices(problem.n_waypoints, problem.segment_samples)[0]
    wx = jnp.concatenate([problem.start[:1], problem.xs, problem.target[:1]])
    return wx @ jnp.asarray(interp, wx.dtype)


def make_problem(scenario: Scenario, field=None, n_waypoints: int = 20, *,
                 segment_samples: int = 4, t0: float = 0.0, start=None,
                 columns: bool = True, planes: str = "auto", **cost_options) -> Problem:
    """Builds the :class:`Problem` of a scenario.

    Args:
        scenario: a :class:`~uah_jax.Scenario`.
        field: a threat field; default the scenario's static threats and no-fly zones
            (:func:`~uah_jax.scenario_field`: :func:`~uah_jax.static_field` when it has
            no zones).
        n_waypoints: n, the number of free waypoints (E has 2n entries).
        segment_samples: points sampled inside each of the n+1 segments for the threat
            and collision terms, each weighted ``1/segment_samples`` (docs/model.md §5.2);
            0 = the paper (waypoints only).
        t0: time (h) at the start point.
        start: ``(x, y, z)`` to plan from instead of the scenario's S (replanning). The
            planes are spaced from it to T, so it must differ from T in x (``"x"``
            frame) or in (x, y) (``"st"`` frame).
        columns: pre-interpolate a gridded field (a forecast's) at the evaluation
            points' fixed x (``Problem.columns``: the cost then reads two table rows per
            point instead of four corners; up to
            :data:`~uah_jax.threats.grid_field.COLUMNS_MAX_BYTES` of memory); ``False``
            reads the field's table directly. Ignored in the ``"st"`` frame (the points'
            x is not fixed there).
        planes: the frame of the planes, one of :data:`PLANES` (docs/model.md §2.2):
            ``"x"`` the paper's planes x = const (E holds y); ``"st"`` planes
            perpendicular to the line from ``start`` to T (E holds the signed offset v
            from it, km); ``"auto"`` is ``"x"`` when the *scenario's* S→T points within
            45° of +x (``T.x − S.x > 0`` and ``|T.y − S.y| <= T.x − S.x``), else
            ``"st"``, so that every replan of a mission keeps one frame (the paper's Map 1
            and Map 2 are ``"x"``).
        **cost_options: overrides of any :class:`~uah_jax.scenario.CostParams` or
            :class:`~uah_jax.scenario.UAHParams` field (e.g. ``w2=2.0``,
            ``max_turn_deg=None``, ``h_safe=50``), validated like the scenario.

    Raises:
        ValueError: for a bad ``n_waypoints``, ``segment_samples``, ``start`` or
            ``planes``, or an unknown or invalid cost option.
    """
    check_int("n_waypoints", n_waypoints, 1)
    if planes not in PLANES:
        raise ValueError(f"`planes` (={planes!r}) must be one of {PLANES}")
    check_int("segment_samples", segment_samples, 0)
    unknown = sorted(set(cost_options) - _COST_NAMES - _UAH_NAMES)
    if unknown:
        raise ValueError(f"unknown cost option(s) {unknown}; known: "
                         f"{sorted(_COST_NAMES | _UAH_NAMES | {'segment_samples', 't0', 'start'})}")
    cost = dataclasses.replace(scenario.cost,
                               **{k: v for k, v in cost_options.items() if k in _COST_NAMES})
    uah = dataclasses.replace(scenario.uah,
                              **{k: v for k, v in cost_options.items() if k in _UAH_NAMES})
    if not math.isfinite(t0):
        raise ValueError(f"`t0` (={t0!r}) must be finite")

    x0, x1, y0, y1, z0, z1 = scenario.bounds
    s = np.asarray(scenario.start if start is None else start, np.float64)
    if s.shape != (3,) or not np.all(np.isfinite(s)):
        raise ValueError(f"`start` (={start!r}) must be three finite numbers (x km, y km, z m)")
    if not (x0 <= s[0] <= x1 and y0 <= s[1] <= y1):
        raise ValueError(f"`start` (={tuple(s.tolist())}) lies outside the map")
    tgt = np.asarray(scenario.target, np.float64)
    mode = resolve_planes(scenario, planes)
    n = int(n_waypoints)
    axis = None
    if mode == "x":
        if s[0] == tgt[0]:
            raise ValueError(f"`start` (={tuple(s.tolist())}) must differ from the target in "
                             f"x for planes='x' (planes='st' takes any direction)")
        xs = s[0] + (tgt[0] - s[0]) * np.arange(1, n + 1) / (n + 1)
        lower = np.concatenate([np.full(n, y0), np.full(n, z0)])
        upper = np.concatenate([np.full(n, y1), np.full(n, z1)])
    else:
        length = math.hypot(tgt[0] - s[0], tgt[1] - s[1])
        if length == 0.0:
            raise ValueError(f"`start` (={tuple(s.tolist())}) must differ from the target "
                             f"in (x, y)")
        u = (tgt[:2] - s[:2]) / length
        xs = length * np.arange(1, n + 1) / (n + 1)
        v_lo, v_hi = _plane_intervals(s[:2] + xs[:, None] * u[None, :],
                                      np.array([-u[1], u[0]]), (x0, x1, y0, y1))
        lower = np.concatenate([v_lo, np.full(n, z0)])
        upper = np.concatenate([v_hi, np.full(n, z1)])
        axis = u

    terrain = scenario.terrain_model()
    if field is None:
        field = scenario_field(scenario)
    v_ms = uah.speed_kmh / 3.6
    max_turn = math.pi if uah.max_turn_deg is None else math.radians(uah.max_turn_deg)
    d_min = 0.5 * scenario.cell_km if cost.d_min_km is None else cost.d_min_km
    f32 = lambda v: jnp.asarray(v, jnp.float32)  # noqa: E731
    problem = Problem(
        start=f32(s), target=f32(tgt), xs=f32(xs), lower=f32(lower), upper=f32(upper),
        terrain=terrain, field=field, t0=f32(t0),
        weights=f32([cost.w1, cost.w2, cost.w3]),
        cv=f32([cost.cv_radar, cost.cv_missile, cost.cv_gun]),
        kappa1=f32(cost.kappa1), inv_rcs=f32(1.0 / cost.rcs),
        lambdas=f32([cost.lambda_yaw, cost.lambda_pitch, cost.lambda_collision]),
        h_safe=f32(uah.h_safe), h_con=f32(uah.h_con), speed_kmh=f32(uah.speed_kmh),
        turn_coef=f32(G_ACCEL * uah.n_max / v_ms**2 * 1000.0),
        max_turn_rad=f32(max_turn), tan_pitch=f32(math.tan(math.radians(uah.max_pitch_deg))),
        d_min=f32(d_min), axis=None if axis is None else f32(axis), n_waypoints=n,
        segment_samples=int(segment_samples), kappa2=float(cost.kappa2), planes=mode,
    )
    if columns and mode == "x":
        from uah_jax.threats.grid_field import field_columns

        problem = dataclasses.replace(problem,
                                      columns=field_columns(field, point_x(problem)))
    return problem


def resolve_planes(scenario: Scenario, planes: str = "auto") -> str:
    """The frame ``planes`` names, ``"auto"`` resolved from the scenario's S→T (not a
    replanning start's, so that a mission keeps one frame)."""
    if planes != "auto":
        return planes
    dx = float(scenario.target[0]) - float(scenario.start[0])
    dy = float(scenario.target[1]) - float(scenario.start[1])
    return "x" if dx > 0 and abs(dy) <= dx else "st"


def _plane_intervals(centres, normal, rect):
    """``(v_lo, v_hi)`` ``[n]`` km: the offsets along ``normal [2]`` (a unit vector) for
    which ``centres [n, 2] + v normal`` lies in ``rect = (x_min, x_max, y_min, y_max)``
    (float64; each centre is on the map, so every interval holds 0)."""
    lo = np.full(centres.shape[0], -np.inf)
    hi = np.full(centres.shape[0], np.inf)
    for i, (a, b) in enumerate((rect[:2], rect[2:])):
        if normal[i] == 0.0:
            continue  # the plane's line runs along this axis: no bound from it
        t1, t2 = (a - centres[:, i]) / normal[i], (b - centres[:, i]) / normal[i]
        lo = np.maximum(lo, np.minimum(t1, t2))
        hi = np.minimum(hi, np.maximum(t1, t2))
    return np.minimum(lo, 0.0), np.maximum(hi, 0.0)


def frame_xy(problem: Problem, a, v):
    """Map ``(x, y)`` km of along-track ``a`` and offset ``v`` (km, broadcastable) in the
    ``"st"`` frame: ``start + a u + v n`` with ``u = problem.axis``, ``n = (−u_y, u_x)``
    (eq. 1 rotated onto the S→T line; docs/model.md §2.2)."""
    ux, uy = problem.axis[0], problem.axis[1]
    return problem.start[0] + a * ux - v * uy, problem.start[1] + a * uy + v * ux


def waypoint_xy(problem: Problem, h):
    """``(wx, wy)`` ``[n+2]`` km: map x and y of S, p_1..p_n, T for the horizontal half
    ``h = E[:n]`` of a path (y in the ``"x"`` frame, v in the ``"st"`` frame; eq. 1)."""
    s, g = problem.start, problem.target
    if problem.planes == "x":
        return (jnp.concatenate([s[:1], problem.xs, g[:1]]),
                jnp.concatenate([s[1:2], h, g[1:2]]))
    px, py = frame_xy(problem, problem.xs, h)
    return jnp.concatenate([s[:1], px, g[:1]]), jnp.concatenate([s[1:2], py, g[1:2]])


def point_heights(problem: Problem, x, y):
    """Bilinear terrain height (m) at points ``x, y [P]`` (km) of the cost.

    In the ``"x"`` frame the points' x is fixed by the planes, so the column-wise
    sampler :func:`~uah_jax.terrain.height_by_columns` applies (two gathers per point,
    the column interpolation unbatched under ``vmap``); in the ``"st"`` frame the general
    :meth:`~uah_jax.Terrain.height`. The cost and the planners' terrain rule both read
    it, so they agree to the last bit.
    """
    if problem.planes == "x":
        return height_by_columns(problem.terrain, x, y)
    return problem.terrain.height(x, y)


def path_to_e(problem: Problem, points) -> np.ndarray:
    """The E ``[2n]`` (float64, NumPy) whose waypoints are where the polyline ``points
    [m, 3]`` (x km, y km, z m) crosses the problem's planes, clipped to the box (eq. 20).

    ``"x"`` frame: y and z interpolated on x at the planes' x. ``"st"`` frame: each point's
    along-track coordinate ``(p − start)·u`` and offset ``(p − start)·n``, then v and z
    interpolated on it at the planes' ``a_k``. When the polyline's coordinate along the
    planes' axis never decreases (every decoded path of a problem, and the rest of a
    previous plan on the planes of a replan from a point on it) this is ``np.interp``
    (planes beyond the polyline's ends take its end values); otherwise each plane takes
    the polyline's first crossing of it (a plane it never crosses: its nearest point).
    Host code (NumPy), e.g. to carry a previous plan onto a replan's planes
    (docs/model.md §7).

    Args:
        problem: the :class:`Problem`.
        points: ``[m, 3]``, m >= 2, the polyline (e.g. ``decode(other_problem, E)``).

    Returns:
        ``[2n]`` float64 E (``[y.., z..]`` or ``[v.., z..]``).

    Raises:
        ValueError: if ``points`` is not ``[m, 3]`` with m >= 2 finite numbers.
    """
    pts = np.asarray(points, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2 or not np.all(np.isfinite(pts)):
        raise ValueError(f"`points` must be a finite [m, 3] array with m >= 2, got shape "
                         f"{pts.shape}")
    xs = np.asarray(problem.xs, np.float64)
    if problem.planes == "x":
        along, h = pts[:, 0], pts[:, 1]
    else:
        u = np.asarray(problem.axis, np.float64)
        rel = pts[:, :2] - np.asarray(problem.start, np.float64)[None, :2]
        along, h = rel @ u, rel @ np.array([-u[1], u[0]])
    if np.all(np.diff(along) >= 0):
        E = np.concatenate([np.interp(xs, along, h), np.interp(xs, along, pts[:, 2])])
    else:
        E = np.concatenate(_first_crossings(xs, along, np.stack([h, pts[:, 2]], axis=1)).T)
    return np.clip(E, np.asarray(problem.lower), np.asarray(problem.upper))


def _first_crossings(at, along, values):
    """``[len(at), C]``: ``values [m, C]`` linearly interpolated where the polyline's
    coordinate ``along [m]`` first reaches each of ``at`` (nearest vertex if never)."""
    out = np.empty((at.shape[0], values.shape[1]))
    for k, a in enumerate(at):
        d = along - a
        hit = np.nonzero(d[:-1] * d[1:] <= 0)[0]
        if hit.size == 0:
            out[k] = values[np.argmin(np.abs(d))]
            continue
        i = hit[0]
        span = along[i + 1] - along[i]
        f = 0.0 if span == 0 else (a - along[i]) / span
        out[k] = values[i] + f * (values[i + 1] - values[i])
    return out


def decode(problem: Problem, E) -> jnp.ndarray:
    """Waypoints ``[n+2, 3]`` (x km, y km, z m): S, p_1..p_n, T (eq. 1; in the ``"st"``
    frame p_k = start + a_k u + v_k n, see :class:`Problem`).

    Raises:
        ValueError: if ``E`` does not have shape ``[2n]``.
    """
    n = problem.n_waypoints
    E = jnp.asarray(E)
    if E.shape != (2 * n,):
        raise ValueError(f"`E` must have shape ({2 * n},) for n_waypoints={n}, got {E.shape}")
    if problem.planes != "x":
        px, py = frame_xy(problem, problem.xs, E[:n])
        mid = jnp.stack([px, py, E[n:]], axis=-1)
        return jnp.concatenate([problem.start[None], mid, problem.target[None]], axis=0)
    mid = jnp.stack([problem.xs, E[:n], E[n:]], axis=-1)
    return jnp.concatenate([problem.start[None], mid, problem.target[None]], axis=0)


class PathSamples(NamedTuple):
    """The evaluation points of one path (structure of arrays), as :func:`sample_path`
    gives them: the cost's threat and collision terms are read there.

    In the ``"x"`` frame ``x`` depends only on the problem (the planes are fixed), so
    under ``vmap`` it and everything computed from it alone (terrain columns,
    x-distances to threats) stay unbatched and are computed once per call, not once per
    path. In the ``"st"`` frame ``x`` and ``wx`` move with the path (batched).

    Attributes:
        x: ``[P]`` km (unbatched in the ``"x"`` frame). y: ``[P]`` km. z: ``[P]`` m.
        t: ``[P]`` arrival time, h, at the UAH's speed from ``problem.t0`` at the start.
        w: ``[P]`` cost weights (unbatched): 1 at p_1..p_n, ``1/segment_samples``
            inside the segments.
        wx: ``[n+2]`` waypoint x (unbatched in the ``"x"`` frame). wy, wz: ``[n+2]``
            waypoint y (km), z (m).
        seg: ``[n+1]`` 3-D segment lengths, km (z converted to km; eqs. 21–23).
    """

    x: jnp.ndarray
    y: jnp.ndarray
    z: jnp.ndarray
    t: jnp.ndarray
    w: jnp.ndarray
    wx: jnp.ndarray
    wy: jnp.ndarray
    wz: jnp.ndarray
    seg: jnp.ndarray


def sample_path(problem: Problem, E) -> PathSamples:
    """The waypoints of ``E [2n]`` (as :func:`decode`) and the points sampled along its
    segments: p_1..p_n, then ``segment_samples`` points inside each of the n+1 segments
    at the fractions ``s / (segment_samples + 1)`` (docs/model.md §5.2).

    Raises:
        ValueError: if ``E`` does not have shape ``[2n]``.
    """
    n, m = problem.n_waypoints, problem.segment_samples
    E = jnp.asarray(E)
    if E.shape != (2 * n,):
        raise ValueError(f"`E` must have shape ({2 * n},) for n_waypoints={n}, got {E.shape}")
    s, g = problem.start, problem.target
    wx, wy = waypoint_xy(problem, E[:n])
    wz = jnp.concatenate([s[2:3], E[n:], g[2:3]])
    dx, dy, dz = jnp.diff(wx), jnp.diff(wy), jnp.diff(wz)
    seg = jnp.sqrt(dx * dx + dy * dy + (dz * 1e-3) ** 2)
    interp, cum_interp, w = _interp_matrices(n, m)
    # Points as one small matmul [n+2] @ [n+2, P] per coordinate: a dot is materialised,
    # so XLA does not re-derive the points inside every [K, P] element of the threat
    # term. Arrival times likewise: the cumulative length is folded into the constant
    # matrix (no cumsum).
    t = problem.t0 + (seg @ cum_interp.astype(seg.dtype)) / problem.speed_kmh
    interp = interp.astype(seg.dtype)
    return PathSamples(wx @ interp, wy @ interp, wz @ interp, t, w.astype(seg.dtype), wx, wy,
                       wz, seg)


@functools.lru_cache(maxsize=64)
def _interp_matrices(n: int, m: int):
    """Constant interpolation matrices of the evaluation points (NumPy, cached).

    Returns ``interp [n+2, P]`` (linear weights of the waypoints for each point: p_1..p_n,
    then ``m`` points inside each of the n+1 segments at fractions ``s/(m+1)``),
    ``cum_interp [n+1, P]`` (the same applied to cumulative segment length, so
    ``seg @ cum_interp`` is the path length to each point), and the ``[P]`` cost weights
    (1 at waypoints, ``1/m`` inside segments).
    """
    P = n + (n + 1) * m
    mat = np.zeros((n + 2, P), np.float32)
    mat[np.arange(1, n + 1), np.arange(n)] = 1.0
    w = np.ones(P, np.float32)
    col = n
    for k in range(n + 1):
        for s in range(1, m + 1):
            f = s / (m + 1)
            mat[k, col] = 1.0 - f
            mat[k + 1, col] = f
            w[col] = 1.0 / m
            col += 1
    upper = np.triu(np.ones((n + 1, n + 2), np.float32), k=1)  # cum[j] = sum_{i<j} seg[i]
    for a in (mat, w):
        a.setflags(write=False)
    cum = (upper @ mat).astype(np.float32)
    cum.setflags(write=False)
    return mat, cum, w


def straight_line(problem: Problem) -> jnp.ndarray:
    """E of the straight S→T line: y and z linear in x between S and T (eq. 1); in the
    ``"st"`` frame v = 0 and z linear.

    Waypoint ``p_i`` sits on the plane ``P_i`` at the fraction ``i / (n + 1)`` of the way
    from S to T, so the decoded path is the straight segment S→T whatever the terrain and
    threats (a baseline; it may cross the terrain or threat zones).

    Args:
        problem: a :class:`Problem` (its ``start``, ``target`` and ``n_waypoints``).

    Returns:
        ``E = [y_1..y_n, z_1..z_n]`` (``[v.., z..]`` in the ``"st"`` frame), shape ``[2n]``
        float32 (km, m).
    """
    n = problem.n_waypoints
    fr = jnp.arange(1, n + 1, dtype=jnp.float32) / (n + 1)
    s, t = problem.start, problem.target
    if problem.planes != "x":
        return jnp.concatenate([jnp.zeros((n,), jnp.float32), s[2] + fr * (t[2] - s[2])])
    return jnp.concatenate([s[1] + fr * (t[1] - s[1]), s[2] + fr * (t[2] - s[2])])
