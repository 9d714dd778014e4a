"""Exact minima along straight segments: what the whole-path verdict checks (docs/model.md §9).

A helicopter flies every point of each segment between two waypoints, not only the points
a cost samples. Along a straight segment flown at constant speed, x, y and the time t are
linear in the segment's parameter ``s in [0, 1]``. On one cell of a grid read bilinearly
(the terrain, a forecast's distance field) a value is then a quadratic in ``s``; linear in
time between two forecast slices makes it a cubic. So along the segment it is a
**piecewise cubic** whose pieces end where the segment crosses a grid line or a slice
time. This module

* lists those breakpoints with fixed shapes (:func:`line_breaks`): every grid line is a
  candidate; the lines a segment does not cross fall on ``s = 0`` or ``1`` and give empty
  pieces, so the work per segment is bounded by the grid's size, never by the path;
* samples each piece at four points (:func:`piece_points`) and takes the exact minimum of
  the cubic through them (:func:`cubic_min`: the ends and the real roots of its
  derivative), which *is* the function on that piece;
* gives the terrain's clearance per segment (:func:`terrain_clearance`), and a sampled
  fallback (:func:`sampled_min`) for fields that are not piecewise polynomial.

Threat fields compute their own per-segment distance (closest point on the segment for a
point threat, segment-to-polygon for a no-fly area, the piecewise cubic for a forecast
table); :func:`field_segment_min` dispatches to their ``segment_min`` method.

References:
    Paper eqs. 36–37 (collision, read per evaluation point) and eqs. 24–27 (R_max);
    ``docs/model.md`` §9 ("Whole-path verdict").
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

__all__ = ["line_breaks", "pieces", "piece_points", "cubic_min", "piecewise_min",
           "terrain_clearance", "sampled_min", "grid_segment_min", "field_segment_min",
           "FALLBACK_PIECES"]

#: Pieces per segment of :func:`sampled_min` (fields without an exact ``segment_min``).
FALLBACK_PIECES = 64

# NumPy, not a device array: importing the library must not start a JAX backend.
_FOUR = np.asarray([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0], np.float32)


def line_breaks(a, b, origin, inv_step, n_lines: int):
    """Where segments cross the lines ``origin + j / inv_step``, ``j = 0..n_lines-1``.

    Args:
        a, b: ``[M]`` the coordinate (x, y or t) at each segment's start and end.
        origin, inv_step: the first line and 1 / the line spacing (scalars).
        n_lines: the number of lines (static).

    Returns:
        ``[M, n_lines]`` parameters ``s in [0, 1]``; a line the segment does not cross
        (or a segment constant in this coordinate) gives 0 or 1.
    """
    ua = (a - origin) * inv_step
    du = (b - origin) * inv_step - ua
    moving = jnp.abs(du) > 1e-9
    j = jnp.arange(n_lines, dtype=jnp.float32)[None, :]
    s = (j - ua[:, None]) / jnp.where(moving, du, 1.0)[:, None]
    return jnp.clip(jnp.where(moving[:, None], s, 1.0), 0.0, 1.0)


def pieces(breaks):
    """``(lo, hi)``, each ``[M, B + 1]``: consecutive sorted breakpoints of ``[M, B]``
    with 0 and 1 added (empty pieces where breakpoints coincide)."""
    m = breaks.shape[0]
    s = jnp.sort(jnp.concatenate([jnp.zeros((m, 1), breaks.dtype), breaks,
                                  jnp.ones((m, 1), breaks.dtype)], axis=1), axis=1)
    return s[:, :-1], s[:, 1:]


def piece_points(lo, hi):
    """``[..., 4]`` parameters at fractions 0, 1/3, 2/3, 1 of each piece ``[lo, hi]``."""
    return lo[..., None] + (hi - lo)[..., None] * _FOUR.reshape((1,) * lo.ndim + (4,))


def cubic_min(v):
    """Minimum on ``[0, 1]`` of the cubic through ``v [..., 4]`` (values at r = 0, 1/3,
    2/3, 1), and where it is.

    The cubic is written in Newton form on t = 3r, its derivative's real roots are found
    with the cancellation-free quadratic formula, clipped into the piece, and the cubic is
    evaluated there and at both ends (a clipped root is a point of the piece, so it never
    lowers the minimum below the true one).

    Returns:
        ``(min [...], r [...])``.
    """
    f0, f1, f2, f3 = v[..., 0], v[..., 1], v[..., 2], v[..., 3]
    d1 = f1 - f0
    d2 = f2 - 2.0 * f1 + f0
    d3 = f3 - 3.0 * f2 + 3.0 * f1 - f0
    c3 = d3 / 6.0
    c2 = 0.5 * (d2 - d3)
    c1 = d1 - 0.5 * d2 + d3 / 3.0
    qa, qb, qc = 3.0 * c3, 2.0 * c2, c1  # f'(t) = qa t^2 + qb t + qc
    disc = qb * qb - 4.0 * qa * qc
    root = jnp.sqrt(jnp.maximum(disc, 0.0))
    q = -0.5 * (qb + jnp.where(qb >= 0, root, -root))
    ok = disc >= 0
    t1 = jnp.where(ok & (q != 0), qc / jnp.where(q != 0, q, 1.0), 0.0)
    t2 = jnp.where(ok & (qa != 0), q / jnp.where(qa != 0, qa, 1.0), 0.0)
    t1 = jnp.clip(t1, 0.0, 3.0)
    t2 = jnp.clip(t2, 0.0, 3.0)

    def f(t):
        return f0 + t * (c1 + t * (c2 + t * c3))

    cand = jnp.stack([f0, f3, f(t1), f(t2)], axis=-1)
    where = jnp.stack([jnp.zeros_like(t1), jnp.full_like(t1, 3.0), t1, t2], axis=-1)
    i = jnp.argmin(cand, axis=-1)
    val = jnp.take_along_axis(cand, i[..., None], axis=-1)[..., 0]
    t = jnp.take_along_axis(where, i[..., None], axis=-1)[..., 0]
    return val, t / 3.0


def piecewise_min(values, lo, hi):
    """Per segment: the minimum over its pieces and the parameter ``s`` where it is.

    Args:
        values: ``[..., M, N, 4]`` the function at :func:`piece_points` of pieces ``lo,
            hi [M, N]`` (leading axes, e.g. threats, are kept).

    Returns:
        ``(min [..., M], s [..., M])``.
    """
    val, r = cubic_min(values)  # [..., M, N]
    i = jnp.argmin(val, axis=-1)
    best = jnp.take_along_axis(val, i[..., None], axis=-1)[..., 0]
    r_at = jnp.take_along_axis(r, i[..., None], axis=-1)[..., 0]
    lo_b = jnp.broadcast_to(lo, val.shape)
    hi_b = jnp.broadcast_to(hi, val.shape)
    lo_at = jnp.take_along_axis(lo_b, i[..., None], axis=-1)[..., 0]
    hi_at = jnp.take_along_axis(hi_b, i[..., None], axis=-1)[..., 0]
    return best, lo_at + r_at * (hi_at - lo_at)


def terrain_clearance(terrain, a, b, floor_a=0.0, floor_b=0.0):
    """Exact minimum over each segment of the height above the terrain, ``z - H(x, y)``.

    On a terrain cell the bilinear height along a straight segment is a quadratic in the
    segment's parameter, so the minimum per cell is exact (:func:`cubic_min`); the pieces
    are the segment's crossings of every row and column line of the grid.

    Args:
        terrain: a :class:`~uah_jax.Terrain`.
        a, b: ``[M, 3]`` segment ends (x km, y km, z m).
        floor_a, floor_b: ``[M]`` (or scalars) m subtracted from the height above the
            terrain at the ends, linearly in between (the take-off and landing
            allowance of a segment that starts or ends below ``H_safe``; 0 elsewhere).

    Returns:
        ``(min [M] m, s [M])``: the smallest ``z - H - floor`` on each segment and the
        parameter where it is reached.
    """
    rows, cols = terrain.heights.shape
    inv = 1.0 / terrain.cell_km
    br = jnp.concatenate([line_breaks(a[:, 0], b[:, 0], terrain.x_min, inv, cols),
                          line_breaks(a[:, 1], b[:, 1], terrain.y_min, inv, rows)], axis=1)
    lo, hi = pieces(br)
    s = piece_points(lo, hi)  # [M, N, 4]
    d = (b - a)[:, None, None, :]
    p = a[:, None, None, :] + s[..., None] * d
    above = p[..., 2] - terrain.height(p[..., 0], p[..., 1])
    fa = jnp.broadcast_to(jnp.asarray(floor_a, above.dtype), a.shape[:1])[:, None, None]
    fb = jnp.broadcast_to(jnp.asarray(floor_b, above.dtype), a.shape[:1])[:, None, None]
    return piecewise_min(above - (fa + s * (fb - fa)), lo, hi)


def sampled_min(fn, ax, ay, ta, bx, by, tb, n_pieces: int = FALLBACK_PIECES):
    """Per-segment minimum of ``fn(x, y, t) -> [K, P]`` on ``n_pieces`` equal pieces,
    each read as a cubic (exact for fields that are cubic on such pieces, close for
    smooth ones): the fallback of :func:`field_segment_min`.

    Returns:
        ``[K, M]``.
    """
    m = ax.shape[0]
    edges = jnp.linspace(0.0, 1.0, n_pieces + 1, dtype=jnp.float32)
    lo = jnp.broadcast_to(edges[:-1], (m, n_pieces))
    hi = jnp.broadcast_to(edges[1:], (m, n_pieces))
    return _eval_pieces(fn, ax, ay, ta, bx, by, tb, lo, hi)


def _eval_pieces(fn, ax, ay, ta, bx, by, tb, lo, hi):
    s = piece_points(lo, hi)  # [M, N, 4]

    def lerp(u, v):
        return (u[:, None, None] + s * (v - u)[:, None, None]).reshape(-1)

    val = fn(lerp(ax, bx), lerp(ay, by), lerp(ta, tb))  # [K, P]
    return piecewise_min(val.reshape((val.shape[0],) + s.shape), lo, hi)[0]


def grid_segment_min(fn, ax, ay, ta, bx, by, tb, grid, times=None):
    """Exact per-segment minimum of a field read bilinearly on a grid and linearly in
    time between slices: pieces end at every grid line and slice time crossed.

    Args:
        fn: ``fn(x, y, t) -> [K, P]``, piecewise cubic on those pieces.
        grid: ``(x_min, y_min, inv_cell, rows, cols)`` of the node grid.
        times: ``(t0, inv_dt, n_slices)`` of the slices, or ``None``.

    Returns:
        ``[K, M]``.
    """
    x_min, y_min, inv_cell, rows, cols = grid
    br = [line_breaks(ax, bx, x_min, inv_cell, cols), line_breaks(ay, by, y_min, inv_cell, rows)]
    if times is not None and times[2] > 1:
        br.append(line_breaks(ta, tb, times[0], times[1], times[2]))
    lo, hi = pieces(jnp.concatenate(br, axis=1))
    return _eval_pieces(fn, ax, ay, ta, bx, by, tb, lo, hi)


def field_segment_min(field, ax, ay, ta, bx, by, tb):
    """The smallest horizontal distance ``d_b`` (km) from each segment to each threat of
    ``field``, at the times each point is flown: ``[K, M]``.

    Uses the field's own ``segment_min(ax, ay, ta, bx, by, tb)`` where it has one (exact
    for every field of this library but the approximate moving discs), else
    :func:`sampled_min` over its ``sample``.

    Args:
        ax, ay, bx, by: ``[M]`` segment ends, km. ta, tb: ``[M]`` the times they are
            flown, h (linear in between: constant speed).
    """
    own = getattr(field, "segment_min", None)
    if own is not None:
        return own(ax, ay, ta, bx, by, tb)

    def dist(x, y, t):
        return jnp.sqrt(jnp.maximum(field.sample(x, y, t)[0], 0.0))

    return sampled_min(dist, ax, ay, ta, bx, by, tb)
