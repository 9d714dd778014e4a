"""Repair a path that dips below terrain + H_safe between its sample points.

The optimisers minimise J at the cost's evaluation points (eqs. 36–37 read per point), so
a long segment can have J free of penalties and still cut a ridge between two points.
:func:`lift_path` raises the waypoints just enough that every point of every segment
clears terrain + H_safe (the exact bilinear minimum of
:func:`uah_jax.segments.terrain_clearance`), which the recommended planner applies before
its exact assessment (``PlanConfig.whole_path``). Lifting only raises altitudes: the horizontal
track, and with it the yaw terms and the threat distances, are unchanged; the altitude
cost f3 and the pitch of the neighbouring segments may grow, and :func:`uah_jax.assess`
judges the result.

References:
    Paper eqs. 36–37 (collision); ``docs/model.md`` §9.1 ("Whole-path verdict").
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp
from jax import lax

from uah_jax.cost.problem import Problem, frame_xy, sample_path
from uah_jax.plan._assess import segment_ends, terrain_floors
from uah_jax.segments import line_breaks, piece_points, pieces, terrain_clearance

__all__ = ["lift_path", "end_altitudes", "EndAltitudes", "LIFT_ROUNDS", "LIFT_MARGIN_M",
           "END_NODES_MAX"]

#: Rounds of :func:`lift_path`: interior segments are repaired in one, the first and last
#: (one end fixed at S or T) converge geometrically; more rounds only matter for a
#: segment whose worst point lies next to S or T.
LIFT_ROUNDS = 4
#: Height (m) kept above terrain + H_safe at a repaired segment's lowest point: absorbs
#: float32 rounding of the bilinear heights (the terrain encoding keeps the same).
LIFT_MARGIN_M = 1.0
#: Most nodes of an :class:`EndAltitudes` table (the spacing is half a terrain cell up to
#: this many nodes across the box's y range).
END_NODES_MAX = 513


def lift_path(problem: Problem, E, rounds: int = LIFT_ROUNDS,
              margin_m: float = LIFT_MARGIN_M):
    """Raise the waypoint altitudes of ``E [2n]`` until no segment passes below terrain +
    H_safe anywhere along it (pure; ``jit``/``vmap`` it).

    Each round finds each segment's lowest clearance exactly and, where it falls short of
    H_safe by ``d`` at parameter ``s``: raises both ends of an interior segment by
    ``d + margin_m`` (the whole chord rises by as much); raises p_1 by ``(d + margin_m) /
    s`` for the first segment (S is fixed) and p_n by ``(d + margin_m) / (1 - s)`` for the
    last. A waypoint shared by two short segments takes the larger raise. Altitudes stay
    inside the box of eq. 20; segments with no shortfall are left exactly as they were.

    Args:
        problem: the :class:`~uah_jax.Problem` (terrain, H_safe, S, T, bounds).
        E: ``[2n]`` path ``[y_1..y_n, z_1..z_n]`` (eq. 1; ``[v.., z..]`` in the ``"st"``
            frame: the repair reads the decoded map points, so it works in both).
        rounds: repair rounds (static).
        margin_m: clearance above H_safe given to a repaired segment, m.

    Returns:
        ``[2n]`` the lifted path (equal to ``E`` when it was already clear).

    Examples:
        >>> E2 = uah_jax.plan.lift_path(problem, E)
        >>> float(uah_jax.assess(problem, E2).clearance.min()) >= 0
    """
    n = problem.n_waypoints
    E = jnp.asarray(E)
    if E.shape != (2 * n,):
        raise ValueError(f"`E` must have shape ({2 * n},) for n_waypoints={n}, got {E.shape}")

    def one(_, E):
        q = sample_path(problem, E)
        a, b = segment_ends(q)
        fa, fb = terrain_floors(problem, q)
        above, s = terrain_clearance(problem.terrain, a, b, fa, fb)
        short = problem.h_safe - above  # [n+1] m, > 0 where the segment dips below
        need = jnp.where(short > 0, short + margin_m, 0.0)
        both = need[1:-1]  # segments p_k -> p_k+1, k = 1..n-1
        first = need[0] / jnp.maximum(s[0], 1e-3)
        last = need[-1] / jnp.maximum(1.0 - s[-1], 1e-3)
        left = jnp.concatenate([both, last[None]])  # the segment after p_k
        right = jnp.concatenate([first[None], both])  # the segment before p_k
        z = jnp.clip(E[n:] + jnp.maximum(left, right), problem.lower[n:], problem.upper[n:])
        return jnp.concatenate([E[:n], z])

    return lax.fori_loop(0, rounds, one, E)


class EndAltitudes(NamedTuple):
    """The lowest altitude of p_1 (p_n) whose straight segment from S (to T) clears
    terrain + H_safe everywhere, tabulated over y (over v in the ``"st"`` frame; a
    pytree; :func:`end_altitudes`).

    Attributes:
        first, last: ``[Ny]`` m at ``y = y0 + j / inv_dy``.
        y0: ``[]`` km. inv_dy: ``[]`` 1/km.
        y0_last, inv_dy_last: the ``last`` table's own origin and spacing where the
            first and last planes differ in width (the ``"st"`` frame); ``None``: the
            same as ``first``'s (the ``"x"`` frame).
    """

    first: jnp.ndarray
    last: jnp.ndarray
    y0: jnp.ndarray
    inv_dy: jnp.ndarray
    y0_last: Any = None
    inv_dy_last: Any = None

    def required(self, y_first, y_last):
        """``(z_1, z_n)`` m needed at ``y_1, y_n`` km: the larger of the two nodes around
        each y (the requirement is continuous in y; the final :func:`lift_path` absorbs
        what is left between nodes)."""
        def read(table, y, y0, inv_dy):
            u = jnp.clip((y - y0) * inv_dy, 0.0, table.shape[0] - 1.0)
            j = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, table.shape[0] - 2)
            return jnp.maximum(table[j], table[j + 1])
        if self.y0_last is None:
            y0_last, inv_last = self.y0, self.inv_dy
        else:
            y0_last, inv_last = self.y0_last, self.inv_dy_last
        return (read(self.first, y_first, self.y0, self.inv_dy),
                read(self.last, y_last, y0_last, inv_last))


def end_altitudes(problem: Problem) -> EndAltitudes:
    """Tabulate, over y, the lowest altitudes of p_1 and p_n whose segments from S and to
    T clear terrain + H_safe along their whole length (pure; runs once per encoding).

    The first and last segments have one end fixed (S, T), so raising the free end lifts a
    point at parameter ``s`` only by ``s`` (``1 - s``) times as much, and a ridge next to
    S or T can make a long end segment unflyable at any altitude in the box. The planner's
    objective reads this table so that its search sees that (the interior segments are
    repaired exactly afterwards by :func:`lift_path`). The nodes are half a terrain cell
    apart, at most :data:`END_NODES_MAX` across the box's y range (both derived from the
    scenario; in the ``"st"`` frame over each end plane's own v interval, the free end
    at ``start + a u + v n``); each value is the largest requirement over the segment's
    pieces between
    grid-line crossings, read at four points each (what is left between those points is
    a fraction of a metre, and the final :func:`lift_path` repairs it exactly).

    Returns:
        :class:`EndAltitudes` (values may exceed the box's top: no altitude flies it).
    """
    n = problem.n_waypoints
    rows, cols = problem.terrain.heights.shape
    ny = int(min(2 * max(rows, cols) + 1, END_NODES_MAX))
    y_lo, y_hi = problem.lower[0], problem.upper[0]
    y = y_lo + (y_hi - y_lo) * jnp.linspace(0.0, 1.0, ny, dtype=jnp.float32)
    h_end = problem.terrain.height(problem.start[0], problem.start[1]), \
        problem.terrain.height(problem.target[0], problem.target[1])

    terrain = problem.terrain
    inv_cell = 1.0 / terrain.cell_km

    def table(end, fx, fy, fixed_first):
        # Segments between the fixed end (S or T) and (fx_j, fy_j). The horizontal
        # geometry does not depend on z, so the terrain along them is read once: at a
        # point where the free end weighs w (z = z_fixed (1 - w) + z_free w) the segment
        # clears when z_free >= (H + H_safe + allowance - z_fixed (1 - w)) / w.
        ex, ey = (jnp.full((ny,), v) for v in (end[0], end[1]))
        ax, ay, bx, by = (ex, ey, fx, fy) if fixed_first else (fx, fy, ex, ey)
        br = jnp.concatenate([line_breaks(ax, bx, terrain.x_min, inv_cell, cols),
                              line_breaks(ay, by, terrain.y_min, inv_cell, rows)], axis=1)
        lo, hi = pieces(br)
        s = piece_points(lo, hi).reshape(ny, -1)  # [Ny, 4 (pieces)]
        h = terrain.height(ax[:, None] + s * (bx - ax)[:, None],
                           ay[:, None] + s * (by - ay)[:, None])
        w = s if fixed_first else 1.0 - s
        h_fixed = h_end[0] if fixed_first else h_end[1]
        allowance = jnp.minimum(end[2] - h_fixed - problem.h_safe, 0.0) * (1.0 - w)
        need = h + problem.h_safe + allowance - end[2] * (1.0 - w)
        # Points within 1e-3 of the fixed end are left to lift_path (a ratio over ~0).
        return jnp.max(jnp.where(w > 1e-3, need / jnp.maximum(w, 1e-3), -jnp.inf), axis=1)

    if problem.planes == "x":
        first = table(problem.start, jnp.full((ny,), problem.xs[0]), y, True)
        last = table(problem.target, jnp.full((ny,), problem.xs[n - 1]), y, False)
        inv = (ny - 1) / jnp.maximum(y_hi - y_lo, 1e-6)
        return EndAltitudes(first, last, y_lo, inv)
    # "st" frame: the first and last planes have their own v intervals.
    v_lo, v_hi = problem.lower[n - 1], problem.upper[n - 1]
    v = v_lo + (v_hi - v_lo) * jnp.linspace(0.0, 1.0, ny, dtype=jnp.float32)
    first = table(problem.start, *frame_xy(problem, problem.xs[0], y), True)
    last = table(problem.target, *frame_xy(problem, problem.xs[n - 1], v), False)
    inv = (ny - 1) / jnp.maximum(y_hi - y_lo, 1e-6)
    inv_last = (ny - 1) / jnp.maximum(v_hi - v_lo, 1e-6)
    return EndAltitudes(first, last, y_lo, inv, v_lo, inv_last)
