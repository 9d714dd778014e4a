"""Is a plan safe and flyable? The exact terms of eq. 19 plus the checks a user asks first.

A plan **succeeds** when it is *feasible* and *clear* **along the whole flown path**, not
only at the points the cost samples (docs/model.md §9.1):

* feasible: the cost's own constraints are zero (g1 = g2 = g3 = 0, eqs. 30–37, read per
  evaluation point) **and** every point of every straight segment is at least H_safe
  above the terrain (the exact minimum of the bilinear terrain along the segment,
  :func:`uah_jax.segments.terrain_clearance`; the first and last segments may start and
  end below H_safe where S and T do, with the allowance shrinking linearly);
* clear: no point of any segment, flown at the UAH's constant speed from
  ``problem.t0``, comes within R_max of an active threat (d_b > R_max; exact closest
  approach per segment, :func:`uah_jax.segments.field_segment_min`).

The verdict at the sample points alone, which the paper's eqs. 36–37 and R_max test
describe, is kept beside it (``sampled_*``) so the difference stays visible.

References:
    Paper sec. 3.3, eqs. 19–37 (the terms and their thresholds); ``docs/model.md``
    §9.1 ("Planner quality", "Whole-path verdict").
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from uah_jax.cost.problem import Problem, sample_path
from uah_jax.cost.terms import CostTerms, cost_terms, total_cost, yaw_pitch_margins
from uah_jax.segments import field_segment_min, terrain_clearance

__all__ = ["Assessment", "assess", "assess_many", "segment_times", "CLEARANCE_TOL_M"]

#: Terrain clearance shortfall (m) below H_safe still called feasible: float32 rounding
#: of heights of a few km, far below any DEM's accuracy.
CLEARANCE_TOL_M = 1e-2


class Assessment(NamedTuple):
    """Verdict on one path (``vmap`` adds a leading batch axis everywhere).

    Attributes:
        terms: the exact :class:`~uah_jax.CostTerms` (f1..g3, eqs. 21–37).
        cost: ``[]`` exact J (eq. 19).
        feasible: ``[]`` bool, g1 = g2 = g3 = 0 and no segment below terrain + H_safe
            anywhere along it (``collisions == 0``).
        clear: ``[]`` bool, no point of the flown path within R_max of an active threat.
        success: ``[]`` bool, ``feasible & clear``.
        intrusions: ``[K]`` int32, segments that come within R_max (``d_b <= R_max``)
            of each threat anywhere along them (0 for inactive slots).
        closest: ``[K]`` km, ``min d_b - R_max`` over the whole flown path per threat
            (negative: the path enters the zone; ``+inf`` for inactive slots).
        yaw_violations: ``[]`` int32, waypoints p_1..p_n turning more than phi_max
            (eqs. 30–32).
        pitch_violations: ``[]`` int32, segments steeper than the pitch limit (eqs. 33–35).
        collisions: ``[]`` int32, segments that pass below terrain + H_safe somewhere
            (by more than :data:`CLEARANCE_TOL_M`).
        clearance: ``[n+1]`` m, per segment the smallest height above terrain + H_safe
            along it (negative: it passes below; the take-off and landing allowance of
            the first and last segments already subtracted).
        sampled_feasible, sampled_clear, sampled_success: ``[]`` bool, the same verdicts
            at the cost's evaluation points only (the paper's eqs. 36–37 read per point):
            a plan can pass them and still cut a ridge or a zone between two points.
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
    clearance: jnp.ndarray
    sampled_feasible: jnp.ndarray
    sampled_clear: jnp.ndarray
    sampled_success: jnp.ndarray


def segment_times(problem: Problem, seg):
    """``(ta, tb)`` ``[n+1]`` h: when each segment of length ``seg [n+1]`` km starts and
    ends, flown at the UAH's speed from ``problem.t0`` at S (the cost's arrival times)."""
    cum = jnp.concatenate([jnp.zeros((1,), seg.dtype), jnp.cumsum(seg)])
    t = problem.t0 + cum / problem.speed_kmh
    return t[:-1], t[1:]


def segment_ends(q):
    """``(a, b)`` ``[n+1, 3]``: start and end of each segment (km, km, m)."""
    w = jnp.stack([q.wx, q.wy, q.wz], axis=-1)
    return w[:-1], w[1:]


def terrain_floors(problem: Problem, q):
    """``(floor_a, floor_b)`` ``[n+1]`` m: how far below H_safe each segment may start
    and end. S and T are exempt from g3 (they are where the mission begins and ends, at
    whatever height the user gave): the first segment may start as far below H_safe as S
    is, the last end as far below as T is; every other end must clear H_safe."""
    n1 = q.seg.shape[0]
    hs = problem.terrain.height(q.wx[jnp.asarray([0, -1])], q.wy[jnp.asarray([0, -1])])
    short = jnp.minimum(q.wz[jnp.asarray([0, -1])] - hs - problem.h_safe, 0.0)
    zeros = jnp.zeros((n1,), q.seg.dtype)
    return zeros.at[0].set(short[0]), zeros.at[-1].set(short[1])


def whole_path_clearance(problem: Problem, q):
    """``[n+1]`` m: the smallest height above terrain + H_safe along each segment (with
    :func:`terrain_floors`' allowance), exact for the bilinear terrain."""
    a, b = segment_ends(q)
    fa, fb = terrain_floors(problem, q)
    above, _ = terrain_clearance(problem.terrain, a, b, fa, fb)
    return above - problem.h_safe


def assess(problem: Problem, E) -> Assessment:
    """Assess one path ``E [2n]`` against ``problem`` (pure; ``jit`` and ``vmap`` it).

    Args:
        problem: the :class:`~uah_jax.Problem` (its threat field decides "clear").
        E: ``[2n]`` path ``[y_1..y_n, z_1..z_n]`` (eq. 1; ``[v.., z..]`` in the ``"st"``
            frame). The verdict reads the decoded map points (:func:`~uah_jax.cost.sample_path`)
            and the general lookups (:meth:`~uah_jax.Terrain.height`, the field's
            ``sample`` and ``segment_min``), so it is the same dense reference in both
            frames.

    Returns:
        :class:`Assessment`.

    Raises:
        ValueError: if ``E`` does not have shape ``[2n]``.

    Examples:
        >>> p = uah_jax.make_problem(uah_jax.scenarios.map1())
        >>> a = uah_jax.assess(p, E)
        >>> bool(a.success), a.closest  # safe and flyable? how close to each threat?
        >>> a.clearance.min()  # lowest margin over terrain + H_safe along the path, m

    References:
        Eqs. 19–37; ``docs/model.md`` §9.1 ("Whole-path verdict").
    """
    terms = cost_terms(problem, E)
    q = sample_path(problem, E)
    fld = problem.field
    radius = fld.radius
    active = fld.active

    # The paper's reading: the cost's points and arrival times (eqs. 24–27, 36–37).
    d2, _ = fld.sample(q.x, q.y, q.t)  # [K, P] km²
    sampled_clear = ~jnp.any((d2 <= (radius * radius)[:, None]) & active[:, None])

    # The whole flown path: every point of every segment, at the time it is flown.
    a, b = segment_ends(q)
    ta, tb = segment_times(problem, q.seg)
    dseg = field_segment_min(fld, a[:, 0], a[:, 1], ta, b[:, 0], b[:, 1], tb)  # [K, n+1]
    inside = (dseg <= radius[:, None]) & active[:, None]
    intrusions = jnp.sum(inside, axis=1, dtype=jnp.int32)
    closest = jnp.where(active, jnp.min(dseg, axis=1) - radius, jnp.inf)
    clearance = whole_path_clearance(problem, q)
    collisions = jnp.sum(clearance < -CLEARANCE_TOL_M, dtype=jnp.int32)

    # Yaw and pitch, with the cost's own comparisons (eqs. 30–35).
    yaw_margin, pitch_margin, _ = yaw_pitch_margins(problem, q)
    yaw = jnp.sum(yaw_margin > 0, dtype=jnp.int32)
    pitch = jnp.sum(pitch_margin > 0, dtype=jnp.int32)

    sampled_feasible = (terms.g1 == 0) & (terms.g2 == 0) & (terms.g3 == 0)
    feasible = sampled_feasible & (collisions == 0)
    clear = sampled_clear & ~jnp.any(inside)
    return Assessment(
        terms=terms, cost=total_cost(problem, terms), feasible=feasible, clear=clear,
        success=feasible & clear, intrusions=intrusions, closest=closest,
        yaw_violations=yaw, pitch_violations=pitch, collisions=collisions,
        clearance=clearance, sampled_feasible=sampled_feasible,
        sampled_clear=sampled_clear, sampled_success=sampled_feasible & sampled_clear,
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
