"""The path cost of the paper (sec. 3.3, eqs. 19–37), exact and smooth, for ONE path.

J = w1 f1 + w2 f2 + w3 f3 + g1 + g2 + g3 (eq. 19), with (docs/model.md §5):

* f1 — length (eqs. 21–23): sum of the n+1 3-D segment lengths, km (z converted to km).
* f2 — threat (eqs. 24–27): at the waypoints p_1..p_n (weight 1) and at
  ``segment_samples`` points inside each segment (weight 1/segment_samples), for every
  threat of the field, at the point's arrival time.
* f3 — altitude (eqs. 28–29), m, at p_1..p_n.
* g1 — yaw (eqs. 30–32) at p_1..p_n: turn angle phi_k between the horizontal incoming
  and outgoing segments against ``phi_max = min(g n_max L_h / v^2, max_turn)``, with L_h
  the incoming horizontal length. Compared as cosines (no arctangent).
* g2 — pitch (eqs. 33–35) on all n+1 segments: ``|dz| > tan(max_pitch) L_h``
  (no division).
* g3 — collision (eqs. 36–37) at p_1..p_n (weight 1) and inside the segments (weight
  1/segment_samples). S and T are exempt from f3 and g3.

Every step function of the exact cost is a hard comparison; the smooth surrogate
replaces each by ``sigmoid(margin / (scale * temperature))`` with one temperature and a
fixed natural scale per term (altitude and collision: 100 m; threat: R_max; yaw: 1 in
cosine units; pitch: ``tan(max_pitch) L_h``), so it converges to the exact cost as the
temperature goes to 0 (away from the measure-zero switching surfaces).

Performance: the threat term is the hot loop ((n + (n+1) M) points × K threats). It
compares squared distances, takes ``1/d`` as one ``rsqrt`` and evaluates all three threat
types as one rational ``cv (inside (1 + a / (b + c)) + (1 - inside) / d)`` with per-threat
a, b, c, i.e. one division per point and threat, on ``[K, P]`` arrays (points minor, so
XLA vectorises along them). The planes fix every point's x, so terrain columns and
x-offsets are computed once per call, not per path (see :func:`_terrain_height`).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from uah_jax.cost.problem import Problem
from uah_jax.threats.grid_field import sample_field

__all__ = ["CostTerms", "cost_terms", "path_cost", "smooth_cost_terms", "smooth_path_cost",
           "path_points", "path_objective", "smooth_path_objective"]

_ALT_SCALE_M = 100.0


class CostTerms(NamedTuple):
    """The six terms of eq. 19 (unweighted): f1 km, f2, f3 m, g1, g2, g3."""

    f1: jnp.ndarray
    f2: jnp.ndarray
    f3: jnp.ndarray
    g1: jnp.ndarray
    g2: jnp.ndarray
    g3: jnp.ndarray


def _hard(margin, scale, strict=True):
    del scale
    return (margin > 0 if strict else margin >= 0).astype(margin.dtype)


def _soft(temperature):
    def step(margin, scale, strict=True):
        del strict
        return jax.nn.sigmoid(margin / (scale * temperature))

    return step


class _Samples(NamedTuple):
    """Evaluation points of one path in structure-of-arrays form.

    ``x`` depends only on the problem (the planes are fixed), so under ``vmap`` it and
    everything computed from it alone (terrain columns, x-distances to threats) stay
    unbatched and are computed once per call, not once per path.
    """

    x: jnp.ndarray  # [P] km (unbatched)
    y: jnp.ndarray  # [P] km
    z: jnp.ndarray  # [P] m
    t: jnp.ndarray  # [P] h
    w: jnp.ndarray  # [P] weights (unbatched)
    wx: jnp.ndarray  # [n+2] waypoint x (unbatched)
    wy: jnp.ndarray  # [n+2]
    wz: jnp.ndarray  # [n+2]
    seg: jnp.ndarray  # [n+1] 3-D segment lengths, km


def _samples(problem: Problem, E) -> _Samples:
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
    # so XLA does not re-derive the points inside every [K, P] threat element (fusing
    # concatenations there was measured ~3x slower). Arrival times likewise: the
    # cumulative length is folded into the constant matrix (no cumsum).
    t = problem.t0 + (seg @ cum_interp.astype(seg.dtype)) / problem.speed_kmh
    interp = interp.astype(seg.dtype)
    return _Samples(wx @ interp, wy @ interp, wz @ interp, t, w.astype(seg.dtype), wx, wy, wz,
                    seg)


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


def path_points(problem: Problem, E):
    """The points where threat and collision terms are evaluated.

    Returns:
        ``(points [P, 3], times [P], weights [P], waypoints [n+2, 3], seg_len [n+1])``
        where the first n points are p_1..p_n (weight 1) followed by ``segment_samples``
        points inside each of the n+1 segments (weight ``1/segment_samples``); times are
        arrival times (h) at the UAH speed from ``problem.t0`` at the start point.
    """
    q = _samples(problem, E)
    pts = jnp.stack([q.x, q.y, q.z], axis=-1)
    return pts, q.t, q.w, jnp.stack([q.wx, q.wy, q.wz], axis=-1), q.seg


def _terrain_height(terrain, x, y):
    """Bilinear terrain height at points whose x is fixed by the problem.

    With x fixed, each point's column pair and x-fraction are constants: the heights are
    first interpolated in x along those columns (``[P, H]``, unbatched under ``vmap``,
    so computed once per call), then each point reads two values of its own column and
    interpolates in y: two scalar gathers per point instead of four. Equal to
    :meth:`~uah_jax.Terrain.height` up to float rounding.
    """
    h = terrain.heights
    rows, cols = h.shape
    u = jnp.clip((x - terrain.x_min) / terrain.cell_km, 0.0, cols - 1.0)
    j0 = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, cols - 2)
    fu = u - j0
    ht = h.T
    col = (ht[j0] + fu[:, None] * (ht[j0 + 1] - ht[j0])).reshape(-1)  # [P * H]
    v = jnp.clip((y - terrain.y_min) / terrain.cell_km, 0.0, rows - 1.0)
    i0 = jnp.clip(jnp.floor(v).astype(jnp.int32), 0, rows - 2)
    fv = v - i0
    idx = jnp.arange(x.shape[0], dtype=jnp.int32) * rows + i0
    lo = col.at[idx].get(mode="promise_in_bounds")
    hi = col.at[idx + 1].get(mode="promise_in_bounds")
    return lo + fv * (hi - lo)


def _threat_cost(problem: Problem, q: _Samples, step):
    """Threat cost (eqs. 25–27) summed over points with their weights, per threat ``[K]``.

    All three types are one rational form ``cv (inside (1 + a / (b + c)) + (1 - inside) / d)``
    with per-threat constants: radar ``a = b = 1, c = kappa1 (d^2 / RCS)^kappa2``; missile
    ``a = b = R^4, c = d_o^4``; gun ``a = 1, b = 0, c = d``. Arrays are ``[K, P]`` so the
    long point axis is the vectorised one.
    """
    fld = problem.field
    d2raw, h_near = sample_field(fld, problem.columns, q.x, q.y, q.t)  # [K, P]
    d2 = jnp.maximum(d2raw, problem.d_min**2)
    inv_d = lax.rsqrt(d2)
    kind = fld.kind
    is_radar, is_missile, is_gun = kind == 0, kind == 1, kind == 2
    radius = fld.radius
    r2 = radius * radius
    r4 = r2 * r2
    one, zero = jnp.ones_like(radius), jnp.zeros_like(radius)
    col = lambda v: v[:, None]  # noqa: E731  [K] -> [K, 1]
    a = col(jnp.where(is_missile, r4, one))
    b = col(jnp.where(is_radar, one, jnp.where(is_missile, r4, zero)))
    dz = (q.z[None, :] - h_near) * 1e-3
    do2 = d2 + dz * dz
    k2 = problem.kappa2
    if k2 == 1.0:
        alpha = col(jnp.where(is_radar, problem.kappa1 * problem.inv_rcs, zero))
        radar_c = alpha * d2
    else:
        q2 = d2 * problem.inv_rcs
        qk = lax.integer_pow(q2, int(k2)) if float(k2).is_integer() else q2**k2
        radar_c = col(jnp.where(is_radar, problem.kappa1, zero)) * qk
    c = (radar_c + col(is_missile.astype(d2.dtype)) * (do2 * do2)
         + col(is_gun.astype(d2.dtype)) * (d2 * inv_d))
    inner = 1.0 + a / (b + c)
    if step is _hard:
        per = jnp.where(d2 <= col(r2), inner, inv_d)
    else:
        inside = step(col(radius) - d2 * inv_d, col(radius))
        per = inside * inner + (1.0 - inside) * inv_d
    cv = problem.cv[kind] * fld.active.astype(d2.dtype)  # [K]
    return jnp.sum(per * q.w[None, :], axis=1) * cv


def _terms(problem: Problem, E, step) -> CostTerms:
    q = _samples(problem, E)
    n = problem.n_waypoints
    f1 = jnp.sum(q.seg)

    # Terrain at every evaluation point (first n are the waypoints).
    h_t = _terrain_height(problem.terrain, q.x, q.y)
    z_wp, h_wp = q.z[:n], h_t[:n]
    # f3 (eq. 29): H_con if z - H_t - H_safe <= H_con, else z - H_t.
    above = step(z_wp - h_wp - problem.h_safe - problem.h_con, _ALT_SCALE_M)
    f3 = jnp.sum(problem.h_con + above * (z_wp - h_wp - problem.h_con))
    # g3 (eq. 37): collision where z < H_t + H_safe.
    below = step(h_t + problem.h_safe - q.z, _ALT_SCALE_M)
    g3 = problem.lambdas[2] * jnp.sum(q.w * below)

    f2 = jnp.sum(_threat_cost(problem, q, step))

    dx, dy, dz = jnp.diff(q.wx), jnp.diff(q.wy), jnp.diff(q.wz)
    hxy2 = jnp.maximum(dx * dx + dy * dy, 1e-12)  # [n+1] km²
    h_len = jnp.sqrt(hxy2)
    # g1 (eqs. 30–32): |phi_k| > phi_max  <=>  cos(phi_k) < cos(phi_max).
    dot = dx[:-1] * dx[1:] + dy[:-1] * dy[1:]
    cos_phi = dot * lax.rsqrt(hxy2[:-1] * hxy2[1:])
    phi_max = jnp.minimum(problem.turn_coef * h_len[:-1], problem.max_turn_rad)
    g1 = problem.lambdas[0] * jnp.sum(step(jnp.cos(phi_max) - cos_phi, 1.0))
    # g2 (eqs. 33–35): |dz / L_h| > tan(max_pitch), on all n+1 segments.
    lim = problem.tan_pitch * h_len
    g2 = problem.lambdas[1] * jnp.sum(step(jnp.abs(dz) * 1e-3 - lim, lim))
    return CostTerms(f1, f2, f3, g1, g2, g3)


def _total(problem: Problem, t: CostTerms):
    w = problem.weights
    return w[0] * t.f1 + w[1] * t.f2 + w[2] * t.f3 + t.g1 + t.g2 + t.g3


def cost_terms(problem: Problem, E) -> CostTerms:
    """The six exact terms of eq. 19 for one path ``E [2n]``.

    References: eqs. 21–37; docs/model.md §5.
    """
    return _terms(problem, E, _hard)


def path_cost(problem: Problem, E):
    """The exact cost J (eq. 19) of one path ``E [2n]``; ``vmap`` it for populations."""
    return _total(problem, cost_terms(problem, E))


def smooth_cost_terms(problem: Problem, E, temperature) -> CostTerms:
    """The six terms with every step replaced by a sigmoid at ``temperature`` (> 0)."""
    return _terms(problem, E, _soft(temperature))


def smooth_path_cost(problem: Problem, E, temperature):
    """Differentiable surrogate of :func:`path_cost`; tends to it as ``temperature -> 0``.

    Use for gradients only; report :func:`path_cost`.
    """
    return _total(problem, smooth_cost_terms(problem, E, temperature))


def path_objective(E, problem: Problem):
    """:func:`path_cost` with the optimisers' argument order ``objective(x, data)``.

    A module-level function (stable identity), so ``uah_jax.optim.solve(name, key,
    path_objective, problem.lower, problem.upper, data=problem)`` compiles once and
    reuses the program for every new problem of the same shapes.
    """
    return path_cost(problem, E)


def smooth_path_objective(E, problem: Problem, temperature):
    """:func:`smooth_path_cost` as ``smooth(x, data, temperature)`` for the ``+refine``
    algorithms (``smooth=smooth_path_objective, temperature=...``)."""
    return smooth_path_cost(problem, E, temperature)
