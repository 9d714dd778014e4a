"""Is a plan safe and flyable? The exact terms of eq. 19 plus the checks a user asks first.

A plan **succeeds** when it is *feasible* (no yaw, pitch or terrain violation: g1 = g2 =
g3 = 0, eqs. 30–37) and *clear* (no evaluation point within R_max of any active threat,
``d_b > R_max``, with the field the plan is assessed against). :func:`assess` evaluates
exactly the points and arrival times of the cost (waypoints p_1..p_n and the
``segment_samples`` points inside each segment, timed at the UAH's speed from
``problem.t0``; see ``docs/model.md``), so its verdicts agree with the terms it returns.

References:
    Paper sec. 3.3, eqs. 19–37 (the terms and their thresholds); ``docs/model.md``
    ("Planner quality").
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from uah_jax.cost.problem import Problem
from uah_jax.cost.terms import CostTerms, _samples, _terrain_height, _total, cost_terms

__all__ = ["Assessment", "assess", "assess_many"]


class Assessment(NamedTuple):
    """Verdict on one path (``vmap`` adds a leading batch axis everywhere).

    Attributes:
        terms: the exact :class:`~uah_jax.CostTerms` (f1..g3, eqs. 21–37).
        cost: ``[]`` exact J (eq. 19).
        feasible: ``[]`` bool, no yaw, pitch or collision violation (g1 = g2 = g3 = 0).
        clear: ``[]`` bool, no evaluation point within R_max of an active threat.
        success: ``[]`` bool, ``feasible & clear``.
        intrusions: ``[K]`` int32, evaluation points with ``d_b <= R_max`` per threat
            (0 for inactive slots).
        closest: ``[K]`` km, ``min d_b - R_max`` over the evaluation points per threat
            (negative: the path enters the zone; ``+inf`` for inactive slots).
        yaw_violations: ``[]`` int32, waypoints p_1..p_n turning more than phi_max
            (eqs. 30–32).
        pitch_violations: ``[]`` int32, segments steeper than the pitch limit (eqs. 33–35).
        collisions: ``[]`` int32, evaluation points below terrain + H_safe (eqs. 36–37),
            counted once each (g3 weights the segment samples by ``1/segment_samples``).
    """

    terms: CostTerms
    cost: jnp.ndarray
    feasible: jnp.ndarray
    clear: jnp.ndarray
    success: jnp.ndarray
    intrusions: jnp.ndarray
    closest: jnp.ndarray
    yaw_violations: jnp.ndarray
    pitch_violations: jnp.ndarray
    collisions: jnp.ndarray


def assess(problem: Problem, E) -> Assessment:
    """Assess one path ``E [2n]`` against ``problem`` (pure; ``jit`` and ``vmap`` it).

    Args:
        problem: the :class:`~uah_jax.Problem` (its threat field decides "clear").
        E: ``[2n]`` path ``[y_1..y_n, z_1..z_n]`` (eq. 1).

    Returns:
        :class:`Assessment`.

    Raises:
        ValueError: if ``E`` does not have shape ``[2n]``.

    Examples:
        >>> p = uah_jax.make_problem(uah_jax.scenarios.map1())
        >>> a = uah_jax.assess(p, E)
        >>> bool(a.success), a.closest  # safe and flyable? how close to each threat?

    References:
        Eqs. 19–37; ``docs/model.md`` ("Planner quality").
    """
    terms = cost_terms(problem, E)
    q = _samples(problem, E)

    # Threats: the same points and arrival times as f2 (eqs. 24–27).
    fld = problem.field
    d2, _ = fld.sample(q.x, q.y, q.t)  # [K, P] km²
    radius = fld.radius
    active = fld.active
    inside = (d2 <= (radius * radius)[:, None]) & active[:, None]
    intrusions = jnp.sum(inside, axis=1, dtype=jnp.int32)
    closest = jnp.where(active, jnp.sqrt(jnp.min(d2, axis=1)) - radius, jnp.inf)

    # Collisions: every evaluation point below terrain + H_safe (eq. 37).
    h_t = _terrain_height(problem.terrain, q.x, q.y)
    collisions = jnp.sum(q.z < h_t + problem.h_safe, dtype=jnp.int32)

    # Yaw and pitch, with the cost's own comparisons (eqs. 30–35).
    dx, dy, dz = jnp.diff(q.wx), jnp.diff(q.wy), jnp.diff(q.wz)
    hxy2 = jnp.maximum(dx * dx + dy * dy, 1e-12)
    h_len = jnp.sqrt(hxy2)
    cos_phi = (dx[:-1] * dx[1:] + dy[:-1] * dy[1:]) * lax.rsqrt(hxy2[:-1] * hxy2[1:])
    phi_max = jnp.minimum(problem.turn_coef * h_len[:-1], problem.max_turn_rad)
    yaw = jnp.sum(jnp.cos(phi_max) - cos_phi > 0, dtype=jnp.int32)
    pitch = jnp.sum(jnp.abs(dz) * 1e-3 - problem.tan_pitch * h_len > 0, dtype=jnp.int32)

    feasible = (terms.g1 == 0) & (terms.g2 == 0) & (terms.g3 == 0)
    clear = ~jnp.any(inside)
    return Assessment(
        terms=terms, cost=_total(problem, terms), feasible=feasible, clear=clear,
        success=feasible & clear, intrusions=intrusions, closest=closest,
        yaw_violations=yaw, pitch_violations=pitch, collisions=collisions,
    )


@jax.jit
def _assess_many(problem: Problem, E) -> Assessment:
    return jax.vmap(assess, in_axes=(None, 0))(problem, E)


def assess_many(problem: Problem, E) -> Assessment:
    """:func:`assess` for a batch of paths ``E [B, 2n]``, compiled once per process.

    One jitted ``vmap`` at module level: every caller with the same problem shapes and
    ``B`` (a study's cells, a notebook looking at a study's paths) shares one compiled
    program, where each ``jax.jit(jax.vmap(assess))`` of its own would compile again.

    Returns:
        :class:`Assessment` with a leading ``[B]`` axis on every field.

    Raises:
        TypeError: ``problem`` is not a :class:`~uah_jax.Problem`. ValueError: ``E`` is
            not ``[B, 2n]``.
    """
    if not isinstance(problem, Problem):
        raise TypeError(f"`problem` must be a Problem, got {type(problem).__name__}")
    E = jnp.asarray(E)
    if E.ndim != 2 or E.shape[1] != 2 * problem.n_waypoints:
        raise ValueError(f"`E` must have shape [B, {2 * problem.n_waypoints}] (B paths of "
                         f"n={problem.n_waypoints} waypoints), got {tuple(E.shape)}")
    return _assess_many(problem, E)
