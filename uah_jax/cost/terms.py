"""The path cost of the paper (sec. 3.3, eqs. 19–37), exact and smooth, for ONE path.

J = w1 f1 + w2 f2 + w3 f3 + g1 + g2 + g3 (eq. 19), with (SPEC §5):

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
types as one rational ``cv (inside (1 + A / (B + C)) + (1 - inside) / d)`` with per-type
A, B, C, i.e. one division per point and threat.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from uah_jax.cost.problem import Problem, decode

__all__ = ["CostTerms", "cost_terms", "path_cost", "smooth_cost_terms", "smooth_path_cost",
           "path_points"]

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


def path_points(problem: Problem, E):
    """The points where threat and collision terms are evaluated.

    Returns:
        ``(points [P, 3], times [P], weights [P], waypoints [n+2, 3], seg_len [n+1])``
        where the first n points are p_1..p_n (weight 1) followed by ``segment_samples``
        points inside each of the n+1 segments (weight ``1/segment_samples``); times are
        arrival times (h) at the UAH speed from ``problem.t0`` at the start point.
    """
    wp = decode(problem, E)
    d = wp[1:] - wp[:-1]
    dz_km = d[:, 2] * 1e-3
    seg = jnp.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2 + dz_km**2)
    inv_v = 1.0 / problem.speed_kmh
    t_wp = problem.t0 + jnp.concatenate([jnp.zeros(1, seg.dtype), jnp.cumsum(seg)]) * inv_v
    n, m = problem.n_waypoints, problem.segment_samples
    pts, ts, ws = [wp[1:-1]], [t_wp[1:-1]], [jnp.ones(n, wp.dtype)]
    if m > 0:
        fr = jnp.arange(1, m + 1, dtype=wp.dtype) / (m + 1)
        pts.append((wp[:-1, None, :] + fr[None, :, None] * d[:, None, :]).reshape(-1, 3))
        ts.append((t_wp[:-1, None] + fr[None, :] * (seg * inv_v)[:, None]).reshape(-1))
        ws.append(jnp.full((n + 1) * m, 1.0 / m, wp.dtype))
    return (jnp.concatenate(pts), jnp.concatenate(ts), jnp.concatenate(ws), wp, seg)


def _threat_cost(problem: Problem, pts, ts, step):
    """``[P]`` threat cost (eqs. 25–27 summed over threats) at each point."""
    fld = problem.field
    d2raw, h_near = fld.sample(pts[:, 0], pts[:, 1], ts)  # [P, K]
    d2 = jnp.maximum(d2raw, problem.d_min**2)
    inv_d = lax.rsqrt(d2)
    radius = fld.radius[None, :]
    kind = fld.kind[None, :]
    is_radar, is_missile = kind == 0, kind == 1
    r4 = (radius * radius) ** 2
    if step is _hard:
        inside = _hard(radius * radius - d2, None, strict=False)
    else:
        inside = step(radius - d2 * inv_d, radius)
    dz = (pts[:, 2:3] - h_near) * 1e-3
    do2 = d2 + dz * dz
    q = d2 * problem.inv_rcs
    k2 = problem.kappa2
    qk = q if k2 == 1.0 else (lax.integer_pow(q, int(k2)) if float(k2).is_integer() else q**k2)
    c = jnp.where(is_radar, problem.kappa1 * qk, jnp.where(is_missile, do2 * do2, d2 * inv_d))
    a = jnp.where(is_missile, r4, 1.0)
    b = jnp.where(is_radar, 1.0, jnp.where(is_missile, r4, 0.0))
    inner = 1.0 + a / (b + c)
    per = inside * inner + (1.0 - inside) * inv_d
    cv = problem.cv[fld.kind] * fld.active.astype(d2.dtype)  # [K]
    return per @ cv


def _terms(problem: Problem, E, step) -> CostTerms:
    pts, ts, ws, wp, seg = path_points(problem, E)
    n = problem.n_waypoints
    f1 = jnp.sum(seg)

    # Terrain at every evaluation point (first n are the waypoints).
    h_t = problem.terrain.height(pts[:, 0], pts[:, 1])
    z = pts[:, 2]
    z_wp, h_wp = z[:n], h_t[:n]
    # f3 (eq. 29): H_con if z - H_t - H_safe <= H_con, else z - H_t.
    above = step(z_wp - h_wp - problem.h_safe - problem.h_con, _ALT_SCALE_M)
    f3 = jnp.sum(problem.h_con + above * (z_wp - h_wp - problem.h_con))
    # g3 (eq. 37): collision where z < H_t + H_safe.
    below = step(h_t + problem.h_safe - z, _ALT_SCALE_M)
    g3 = problem.lambdas[2] * jnp.sum(ws * below)

    f2 = jnp.sum(ws * _threat_cost(problem, pts, ts, step))

    d = wp[1:] - wp[:-1]
    hxy2 = jnp.maximum(d[:, 0] ** 2 + d[:, 1] ** 2, 1e-12)  # [n+1] km²
    h_len = jnp.sqrt(hxy2)
    # g1 (eqs. 30–32): |phi_k| > phi_max  <=>  cos(phi_k) < cos(phi_max).
    dot = d[:-1, 0] * d[1:, 0] + d[:-1, 1] * d[1:, 1]
    cos_phi = dot * lax.rsqrt(hxy2[:-1] * hxy2[1:])
    phi_max = jnp.minimum(problem.turn_coef * h_len[:-1], problem.max_turn_rad)
    g1 = problem.lambdas[0] * jnp.sum(step(jnp.cos(phi_max) - cos_phi, 1.0))
    # g2 (eqs. 33–35): |dz / L_h| > tan(max_pitch), on all n+1 segments.
    lim = problem.tan_pitch * h_len
    g2 = problem.lambdas[1] * jnp.sum(step(jnp.abs(d[:, 2]) * 1e-3 - lim, lim))
    return CostTerms(f1, f2, f3, g1, g2, g3)


def _total(problem: Problem, t: CostTerms):
    w = problem.weights
    return w[0] * t.f1 + w[1] * t.f2 + w[2] * t.f3 + t.g1 + t.g2 + t.g3


def cost_terms(problem: Problem, E) -> CostTerms:
    """The six exact terms of eq. 19 for one path ``E [2n]``.

    References: eqs. 21–37; SPEC §5.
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
