"""The path-planning problem as a pytree, and the decoding of E into waypoints (eq. 1).

A :class:`Problem` holds everything the cost needs as arrays (so optimisers receive it as
*data* and a new forecast or a new start point reuses the compiled program) plus a few
static, shape-setting options (``n_waypoints``, ``segment_samples``, ``kappa2``).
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
from uah_jax.terrain import Terrain
from uah_jax.threats.polygons import scenario_field

__all__ = ["Problem", "make_problem", "decode", "PathSamples", "sample_path", "straight_line",
           "point_x", "G_ACCEL"]

#: Gravitational acceleration, m/s² (eq. 32).
G_ACCEL = 9.81

_DATA_FIELDS = (
    "start", "target", "xs", "lower", "upper", "terrain", "field", "t0", "weights", "cv",
    "kappa1", "inv_rcs", "lambdas", "h_safe", "h_con", "speed_kmh", "turn_coef",
    "max_turn_rad", "tan_pitch", "d_min", "columns",
)
_META_FIELDS = ("n_waypoints", "segment_samples", "kappa2")


@dataclasses.dataclass(frozen=True)
class Problem:
    """Everything :func:`~uah_jax.path_cost` needs (a pytree; three static fields).

    Attributes:
        start, target: ``[3]`` S and T (km, km, m). ``start`` may be a replanning point.
        xs: ``[n]`` x (km) of the planes P_1..P_n (eq. 1).
        lower, upper: ``[2n]`` box of E = [y_1..y_n, z_1..z_n] (eq. 20).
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
            instead of four corners (same values up to float32 rounding).
        n_waypoints: n (static). segment_samples: samples inside each segment (static;
            0 = the paper, waypoints only). kappa2: radar exponent (static, so integer
            exponents compile to multiplications).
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
    n_waypoints: int = 20
    segment_samples: int = 4
    kappa2: float = 1.0

    def replace(self, **changes) -> Problem:
        """A copy with some data fields changed (e.g. ``field=``, ``t0=``, ``weights=``).

        To plan from a new start point use ``make_problem(scenario, start=..., t0=...)``:
        the planes ``xs`` and the box depend on the start and are rebuilt there. A new
        ``field`` (or ``start``, ``target``, ``xs``) rebuilds ``columns`` when the problem
        had them.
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
    :func:`~uah_jax.cost.path_points`)."""
    interp = _interp_matrices(problem.n_waypoints, problem.segment_samples)[0]
    wx = jnp.concatenate([problem.start[:1], problem.xs, problem.target[:1]])
    return wx @ jnp.asarray(interp, wx.dtype)


def make_problem(scenario: Scenario, field=None, n_waypoints: int = 20, *,
                 segment_samples: int = 4, t0: float = 0.0, start=None,
                 columns: bool = True, **cost_options) -> Problem:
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
        start: ``(x, y, z)`` to plan from instead of the scenario's S (replanning). Its x
            defines the first plane spacing, so it must differ from T's x.
        columns: pre-interpolate a gridded field (a forecast's) at the evaluation
            points' fixed x (``Problem.columns``: the cost then reads two table rows per
            point instead of four corners; up to
            :data:`~uah_jax.threats.grid_field.COLUMNS_MAX_BYTES` of memory); ``False``
            reads the field's table directly.
        **cost_options: overrides of any :class:`~uah_jax.scenario.CostParams` or
            :class:`~uah_jax.scenario.UAHParams` field (e.g. ``w2=2.0``,
            ``max_turn_deg=None``, ``h_safe=50``), validated like the scenario.

    Raises:
        ValueError: for a bad ``n_waypoints``, ``segment_samples`` or ``start``, or an
            unknown or invalid cost option.
    """
    check_int("n_waypoints", n_waypoints, 1)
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
    if s[0] == tgt[0]:
        raise ValueError(f"`start` (={tuple(s.tolist())}) must differ from the target in x")
    n = int(n_waypoints)
    xs = s[0] + (tgt[0] - s[0]) * np.arange(1, n + 1) / (n + 1)
    lower = np.concatenate([np.full(n, y0), np.full(n, z0)])
    upper = np.concatenate([np.full(n, y1), np.full(n, z1)])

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
        d_min=f32(d_min), n_waypoints=n, segment_samples=int(segment_samples),
        kappa2=float(cost.kappa2),
    )
    if columns:
        from uah_jax.threats.grid_field import field_columns

        problem = dataclasses.replace(problem,
                                      columns=field_columns(field, point_x(problem)))
    return problem


def decode(problem: Problem, E) -> jnp.ndarray:
    """Waypoints ``[n+2, 3]`` (x km, y km, z m): S, p_1..p_n, T (eq. 1).

    Raises:
        ValueError: if ``E`` does not have shape ``[2n]``.
    """
    n = problem.n_waypoints
    E = jnp.asarray(E)
    if E.shape != (2 * n,):
        raise ValueError(f"`E` must have shape ({2 * n},) for n_waypoints={n}, got {E.shape}")
    mid = jnp.stack([problem.xs, E[:n], E[n:]], axis=-1)
    return jnp.concatenate([problem.start[None], mid, problem.target[None]], axis=0)


class PathSamples(NamedTuple):
    """The evaluation points of one path (structure of arrays), as :func:`sample_path`
    gives them: the cost's threat and collision terms are read there.

    ``x`` depends only on the problem (the planes are fixed), so under ``vmap`` it and
    everything computed from it alone (terrain columns, x-distances to threats) stay
    unbatched and are computed once per call, not once per path.

    Attributes:
        x: ``[P]`` km (unbatched). y: ``[P]`` km. z: ``[P]`` m.
        t: ``[P]`` arrival time, h, at the UAH's speed from ``problem.t0`` at the start.
        w: ``[P]`` cost weights (unbatched): 1 at p_1..p_n, ``1/segment_samples``
            inside the segments.
        wx: ``[n+2]`` waypoint x (unbatched). wy, wz: ``[n+2]`` waypoint y (km), z (m).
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
    wx = jnp.concatenate([s[:1], problem.xs, g[:1]])
    wy = jnp.concatenate([s[1:2], E[:n], g[1:2]])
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
    """E of the straight S→T line: y and z linear in x between S and T (eq. 1).

    Waypoint ``p_i`` sits on the plane ``P_i`` at the fraction ``i / (n + 1)`` of the way
    from S to T, so the decoded path is the straight segment S→T whatever the terrain and
    threats (a baseline; it may cross the terrain or threat zones).

    Args:
        problem: a :class:`Problem` (its ``start``, ``target`` and ``n_waypoints``).

    Returns:
        ``E = [y_1..y_n, z_1..z_n]``, shape ``[2n]`` float32 (km, m).
    """
    n = problem.n_waypoints
    fr = jnp.arange(1, n + 1, dtype=jnp.float32) / (n + 1)
    s, t = problem.start, problem.target
    return jnp.concatenate([s[1] + fr * (t[1] - s[1]), s[2] + fr * (t[2] - s[2])])
