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
XLA vectorises along them). In the paper's ``"x"`` frame the planes fix every point's
x, so terrain columns and x-offsets are computed once per call, not per path (see
:func:`uah_jax.terrain.height_by_columns`); in the ``"st"`` frame (planes perpendicular
to S→T, :func:`~uah_jax.make_problem`'s ``planes``) the points' x moves with the path and
the terrain and fields are read with their general bilinear lookups
(:func:`~uah_jax.cost.point_heights`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from uah_jax.cost.problem import PathSamples, Problem, point_heights, sample_path
from uah_jax.threats.grid_field import sample_field

__all__ = ["CostTerms", "cost_terms", "path_cost", "smooth_cost_terms", "smooth_path_cost",
           "path_points", "path_objective", "smooth_path_objective", "total_cost",
           "yaw_pitch_margins"]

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
    q = sample_path(problem, E)
    pts = jnp.stack([q.x, q.y, q.z], axis=-1)
    return pts, q.t, q.w, jnp.stack([q.wx, q.wy, q.wz], axis=-1), q.seg


def _threat_cost(problem: Problem, q: PathSamples, step):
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
    q = sample_path(problem, E)
    n = problem.n_waypoints
    f1 = jnp.sum(q.seg)

    # Terrain at every evaluation point (first n are the waypoints).
    h_t = point_heights(problem, q.x, q.y)
    z_wp, h_wp = q.z[:n], h_t[:n]
    # f3 (eq. 29): H_con if z - H_t - H_safe <= H_con, else z - H_t.
    above = step(z_wp - h_wp - problem.h_safe - problem.h_con, _ALT_SCALE_M)
    f3 = jnp.sum(problem.h_con + above * (z_wp - h_wp - problem.h_con))
    # g3 (eq. 37): collision where z < H_t + H_safe.
    below = step(h_t + problem.h_safe - q.z, _ALT_SCALE_M)
    g3 = problem.lambdas[2] * jnp.sum(q.w * below)

    f2 = jnp.sum(_threat_cost(problem, q, step))

    yaw, pitch, lim = yaw_pitch_margins(problem, q)
    g1 = problem.lambdas[0] * jnp.sum(step(yaw, 1.0))
    g2 = problem.lambdas[1] * jnp.sum(step(pitch, lim))
    return CostTerms(f1, f2, f3, g1, g2, g3)


def yaw_pitch_margins(problem: Problem, q: PathSamples):
    """How far each turn and each climb is past its limit (positive: violated).

    The cost (g1, g2) and the verdict (:func:`uah_jax.assess`'s violation counts) read
    the same comparisons, so a path the cost calls flyable is one the verdict does too.

    Returns:
        ``(yaw [n], pitch [n+1], pitch_limit [n+1])``: at p_1..p_n, ``cos(phi_max) -
        cos(phi_k)`` (eqs. 30–32: ``|phi_k| > phi_max`` exactly when it is > 0; compared
        as cosines, no arctangent), with ``phi_max = min(turn_coef L_h, max_turn)`` and
        ``L_h`` the incoming horizontal length; on every segment ``|dz| - tan(max_pitch)
        L_h`` in km (eqs. 33–35, no division), and that limit ``tan(max_pitch) L_h`` (the
        smooth cost's scale).
    """
    dx, dy, dz = jnp.diff(q.wx), jnp.diff(q.wy), jnp.diff(q.wz)
    hxy2 = jnp.maximum(dx * dx + dy * dy, 1e-12)  # [n+1] km²
    h_len = jnp.sqrt(hxy2)
    dot = dx[:-1] * dx[1:] + dy[:-1] * dy[1:]
    cos_phi = dot * lax.rsqrt(hxy2[:-1] * hxy2[1:])
    phi_max = jnp.minimum(problem.turn_coef * h_len[:-1], problem.max_turn_rad)
    yaw = jnp.cos(phi_max) - cos_phi
    lim = problem.tan_pitch * h_len
    return yaw, jnp.abs(dz) * 1e-3 - lim, lim


def total_cost(problem: Problem, terms: CostTerms):
    """J of eq. 19 from its six terms: ``w1 f1 + w2 f2 + w3 f3 + g1 + g2 + g3``."""
    w = problem.weights
    return w[0] * terms.f1 + w[1] * terms.f2 + w[2] * terms.f3 + terms.g1 + terms.g2 + terms.g3


def cost_terms(problem: Problem, E) -> CostTerms:
    """The six exact terms of eq. 19 for one path ``E [2n]``.

    References: eqs. 21–37; docs/model.md §5.
    """
    return _terms(problem, E, _hard)


def path_cost(problem: Problem, E):
    """The exact cost J (eq. 19) of one path ``E [2n]``; ``vmap`` it for populations."""
    return total_cost(problem, cost_terms(problem, E))


def smooth_cost_terms(problem: Problem, E, temperature) -> CostTerms:
    """The six terms with every step replaced by a sigmoid at ``temperature`` (> 0)."""
    return _terms(problem, E, _soft(temperature))


def smooth_path_cost(problem: Problem, E, temperature):
    """Differentiable surrogate of :func:`path_cost`; tends to it as ``temperature -> 0``.

    Use for gradients only; report :func:`path_cost`.
    """
    return total_cost(problem, smooth_cost_terms(problem, E, temperature))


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
