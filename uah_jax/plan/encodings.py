"""Path encodings: search vectors that decode to the paper's path E (eq. 1).

The paper searches E = [y_1..y_n, z_1..z_n] directly in the box of eq. 20 (in the
``"st"`` frame of :func:`~uah_jax.make_problem`, E = [v_1..v_n, z_1..z_n] with v the
offset from the S-to-T line; "y" below stands for either). An
*encoding* is a map ``theta -> E`` over its own box, so any optimiser searches ``theta``
and the cost (eq. 19) is always evaluated on the decoded E: the model is unchanged, only
the search space is. Two independent choices (``docs/model.md``, "Planner extensions"):

* **Horizontal** (``harmonics``): ``H > 0`` searches H coefficients of a sine series
  added to the straight S-to-T line, ``y_k = y_line(s_k) + sum_h a_h sin(h pi s_k)`` with
  ``s_k = k / (n + 1)``, ``a_h`` in ``[-A / h, A / h]`` and ``A`` the map's width (the
  widest plane's in the ``"st"`` frame, whose planes differ in width). Every
  decoded path is smooth (few turns, so yaw limits, eqs. 30–32, hold) and its low
  frequencies are what decides which side of a threat it passes; ``H = 0`` searches
  ``y_1..y_n`` as in eq. 1.
* **Vertical** (``altitude``): ``"absolute"`` searches z like y (a sine series over the
  straight line's z when ``harmonics > 0``, else ``z_1..z_n``). ``"terrain"`` searches no
  altitude at all: each waypoint flies at ``H_safe + H_con`` (less 1 m) above the terrain
  under it, the top of eq. 29's cheapest band, and is then raised just enough that every
  evaluation point inside its segments clears the terrain by ``H_safe`` (eq. 37), so
  decoded paths never collide at those points (unless the box's ceiling forbids it);
  with ``whole_path`` (default) p_1 and p_n also rise to the altitude at which the whole
  first and last segments clear the terrain (:func:`~uah_jax.plan.lift.end_altitudes`),
  and the planner's :func:`~uah_jax.plan.lift.lift_path` repairs interior segments.

Both decode with the cost's own sampling (``segment_samples`` points inside each of the
n+1 segments) and clip E to the box of eq. 20.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from uah_jax._checks import check_int
from uah_jax.cost.problem import Problem, point_heights, sample_path, straight_line, waypoint_xy
from uah_jax.cost.terms import path_cost, smooth_path_cost
from uah_jax.plan._assess import segment_times
from uah_jax.plan.lift import end_altitudes
from uah_jax.terrain import height_by_columns
from uah_jax.threats.grid_field import GridField, sample_field

__all__ = ["Encoding", "Encoded", "encode", "decode_theta", "encoded_objective",
           "smooth_encoded_objective", "straight_e", "ALTITUDES"]

ALTITUDES = ("absolute", "terrain")
_REPAIR_MARGIN_M = 1.0  # clearance kept above H_safe, absorbs bilinear rounding


@dataclasses.dataclass(frozen=True)
class Encoding:
    """Static choice of encoding (hashable).

    Attributes:
        harmonics: H sine coefficients per searched coordinate (0: per-waypoint values,
            eq. 1).
        altitude: ``"absolute"`` (z searched) or ``"terrain"`` (z from the terrain rule).
        local: ``None`` searches the whole box; a fraction ``r`` in (0, 1] searches
            offsets from the base path of at most ``r`` times the box's width per
            coordinate (with ``harmonics``: amplitudes ``r A / h``), for a local polish.
    """

    harmonics: int = 5
    altitude: str = "terrain"
    local: float | None = None

    def __post_init__(self):
        check_int("harmonics", self.harmonics, 0)
        if self.altitude not in ALTITUDES:
            raise ValueError(f"`altitude` (={self.altitude!r}) must be one of {ALTITUDES}")
        if self.local is not None and not 0.0 < float(self.local) <= 1.0:
            raise ValueError(f"`local` (={self.local!r}) must be None or in (0, 1]")

    @property
    def offsets(self) -> bool:
        """Whether theta is added to the base path (sine series or local offsets)."""
        return self.harmonics > 0 or self.local is not None


@dataclasses.dataclass(frozen=True)
class Encoded:
    """A problem with its encoding: the optimisers' ``data`` (a pytree).

    Attributes:
        problem: the :class:`~uah_jax.Problem`.
        base: ``[2n]`` E that offsets are added to (default: the straight S-to-T line).
        basis: ``[H, n]`` ``sin(h pi s_k)`` (``[0, n]`` when ``harmonics == 0``).
        lower, upper: ``[D]`` the box of theta.
        encoding: the static :class:`Encoding`.
        ends: :class:`~uah_jax.plan.lift.EndAltitudes`, the lowest altitudes of p_1 and
            p_n whose end segments clear the terrain along their whole length (``None``:
            not used, the paper's sampled reading only).
    """

    problem: Problem
    base: Any
    basis: Any
    lower: Any
    upper: Any
    encoding: Encoding = Encoding()
    ends: Any = None

    @property
    def dim(self) -> int:
        return int(self.lower.shape[0])


jax.tree_util.register_dataclass(Encoded, data_fields=["problem", "base", "basis", "lower",
                                                       "upper", "ends"],
                                 meta_fields=["encoding"])


def straight_e(problem: Problem) -> jnp.ndarray:
    """E ``[2n]`` of the straight S-to-T line (y and z linear in x; in the ``"st"`` frame
    v = 0, :func:`~uah_jax.straight_line`)."""
    if problem.planes != "x":
        return straight_line(problem)
    n = problem.n_waypoints
    fr = jnp.arange(1, n + 1, dtype=jnp.float32) / (n + 1)
    s, t = problem.start, problem.target
    return jnp.concatenate([s[1] + fr * (t[1] - s[1]), s[2] + fr * (t[2] - s[2])])


def encode(problem: Problem, encoding: Encoding | None = None, base=None,
           whole_path: bool = True) -> Encoded:
    """The :class:`Encoded` problem (box and basis of ``theta``) for ``encoding``.

    Args:
        problem: a :class:`~uah_jax.Problem`.
        encoding: an :class:`Encoding`; default ``Encoding()`` (5 harmonics, terrain).
        base: ``[2n]`` path the offsets are added to; default the straight S-to-T line.
        whole_path: tabulate the end segments' whole-path altitudes
            (:func:`~uah_jax.plan.lift.end_altitudes`): the terrain rule raises p_1 and
            p_n to them and the objective charges lambda_3 per end segment that cannot
            clear the terrain anywhere along it. ``False``: the cost's sampled points
            only (the paper's reading of eqs. 36–37).

    Returns:
        :class:`Encoded`; its ``lower``/``upper`` are the optimiser's box.

    Raises:
        TypeError: if ``encoding`` is not an :class:`Encoding`. ValueError: bad ``base``.
    """
    enc = Encoding() if encoding is None else encoding
    if not isinstance(enc, Encoding):
        raise TypeError(f"`encoding` must be an Encoding, got {type(enc).__name__}")
    n, H = problem.n_waypoints, enc.harmonics
    base = straight_e(problem) if base is None else jnp.asarray(base, jnp.float32)
    if base.shape != (2 * n,):
        raise ValueError(f"`base` must have shape ({2 * n},), got {base.shape}")
    lo, hi = problem.lower, problem.upper
    s = np.arange(1, n + 1) / (n + 1)
    basis = np.sin(np.pi * np.arange(1, H + 1)[:, None] * s[None, :]).astype(np.float32)
    scale = 1.0 if enc.local is None else float(enc.local)
    parts_lo, parts_hi = [], []
    for c in range(1 if enc.altitude == "terrain" else 2):
        width = hi[c * n:(c + 1) * n] - lo[c * n:(c + 1) * n]
        if H:
            # A: the box's width; the "st" frame's planes differ in width, so the widest.
            a_max = width[0] if problem.planes == "x" else jnp.max(width)
            amp = scale * a_max / jnp.arange(1, H + 1, dtype=jnp.float32)
            parts_lo.append(-amp)
            parts_hi.append(amp)
        elif enc.local is not None:
            parts_lo.append(-scale * width)
            parts_hi.append(scale * width)
        else:
            parts_lo.append(lo[c * n:(c + 1) * n])
            parts_hi.append(hi[c * n:(c + 1) * n])
    ends = end_altitudes(problem) if whole_path else None
    return Encoded(problem, base, jnp.asarray(basis).reshape(H, n),
                   jnp.concatenate(parts_lo), jnp.concatenate(parts_hi), enc, ends)


def _terrain_altitude(problem: Problem, y):
    """z [n] of the terrain rule: top of the cheapest band, raised to clear every sample."""
    n, m = problem.n_waypoints, problem.segment_samples
    s, t = problem.start, problem.target
    f = jnp.arange(1, m + 1, dtype=jnp.float32) / (m + 1)  # [m]
    lerp = lambda w: (w[:-1, None] + f[None, :] * (w[1:] - w[:-1])[:, None]).reshape(-1)  # noqa: E731
    if problem.planes == "x":
        wx = jnp.concatenate([s[:1], problem.xs, t[:1]])
        wy = jnp.concatenate([s[1:2], y, t[1:2]])
        # One lookup for waypoints and samples; x is fixed by the planes, so the cost's
        # column-wise bilinear sampler applies (and agrees with the cost to the last bit).
        h = height_by_columns(problem.terrain, jnp.concatenate([problem.xs, lerp(wx)]),
                              jnp.concatenate([y, lerp(wy)]))
    else:
        # "st" frame: x moves with the path; the cost's general bilinear lookup.
        wx, wy = waypoint_xy(problem, y)
        h = point_heights(problem, jnp.concatenate([wx[1:-1], lerp(wx)]),
                          jnp.concatenate([wy[1:-1], lerp(wy)]))
    z = h[:n] + problem.h_safe + problem.h_con - _REPAIR_MARGIN_M
    if m == 0:
        return z
    wz = jnp.concatenate([s[2:3], z, t[2:3]])
    need = h[n:].reshape(n + 1, m) + problem.h_safe + _REPAIR_MARGIN_M
    deficit = jnp.maximum(need - lerp(wz).reshape(n + 1, m), 0.0)
    # Raising both ends of a segment by d lifts its chord by d; the first (last) segment
    # has a fixed S (T), so its free end must rise by deficit / f (deficit / (1 - f)).
    both = jnp.max(deficit[1:-1], axis=1)  # [n-1] segments p_k -> p_k+1
    first = jnp.max(deficit[0] / f)
    last = jnp.max(deficit[-1] / (1.0 - f))
    left = jnp.concatenate([both, last[None]])  # segment to the right of p_k ... p_n
    right = jnp.concatenate([first[None], both])  # segment to the left of p_k
    return z + jnp.maximum(left, right)


def decode_theta(theta, data: Encoded) -> jnp.ndarray:
    """E ``[2n]`` of a search vector ``theta [D]``, clipped to the box of eq. 20."""
    p, enc = data.problem, data.encoding
    n, H = p.n_waypoints, enc.harmonics

    def coord(c):
        part = theta[c * (H or n):(c + 1) * (H or n)]
        if H:
            return data.base[c * n:(c + 1) * n] + part @ data.basis
        if enc.local is not None:
            return data.base[c * n:(c + 1) * n] + part
        return part

    y = jnp.clip(coord(0), p.lower[:n], p.upper[:n])
    if enc.altitude == "terrain":
        z = _terrain_altitude(p, y)
        if data.ends is not None:
            z1, zn = data.ends.required(y[0], y[n - 1])
            z = z.at[0].max(z1 + _REPAIR_MARGIN_M).at[n - 1].max(zn + _REPAIR_MARGIN_M)
    else:
        z = coord(1)
    return jnp.concatenate([y, jnp.clip(z, p.lower[n:], p.upper[n:])])


def _sagitta_penalty(E, p: Problem):
    """w_2 cv per evaluation point outside R_max but within the sagitta margin
    ``delta^2 / (8 R_max)`` of it, ``delta`` the spacing of the points along its segment
    (plus ``cell^2 / (4 R_max)`` for a forecast table's bilinear interpolation).

    Between two points ``delta`` apart that both clear a disc (or a point threat) by more
    than that margin, the straight segment clears it too: its distance to the centre
    dips below the points' by at most ``delta^2 / (8 D) <= delta^2 / (8 R_max)``. Forecast
    zones are blobs, not discs, so this is the search's guide, not a proof; the verdict
    stays exact (:func:`uah_jax.assess`). The field is read at the cost's own points, so
    inside one program XLA shares the reads with the cost's threat term. A forecast
    table is also read where the path is at each slice's time (one point per slice).
    """
    n, m = p.n_waypoints, p.segment_samples
    fld = p.field
    q = sample_path(p, E)
    d2, _ = sample_field(fld, p.columns, q.x, q.y, q.t)  # [K, P]
    dxy = jnp.hypot(jnp.diff(q.wx), jnp.diff(q.wy)) / (m + 1)  # [n+1] point spacing
    wp = jnp.maximum(dxy[:-1], dxy[1:])  # p_1..p_n: the wider of their two segments
    spacing = jnp.concatenate([wp, jnp.repeat(dxy, m, total_repeat_length=(n + 1) * m)])
    r = fld.radius[:, None]
    grid = _slice_grid(fld)
    # The table's bilinear interpolant departs from a true distance (curvature <= 1/D)
    # by up to cell^2 / (4 D) between nodes: one more margin for the interpolation.
    cell2 = 0.0 if grid is None else (1.0 / grid[3]) ** 2
    reach = r + (spacing[None, :] ** 2 / 8.0 + cell2 / 4.0) / jnp.maximum(r, 1e-6)
    near = (d2 > r * r) & (d2 <= reach * reach) & fld.active[:, None]
    count = jnp.sum(near, axis=1)
    if grid is not None:
        # A zone that approaches and recedes between two slices is closest at the slice
        # time: read the field where the path is at each slice's time (a kink of the
        # time interpolation, which no spacing margin bounds).
        t0, inv_dt, n_slices, _ = grid
        ta, tb = segment_times(p, q.seg)
        tw = jnp.concatenate([ta, tb[-1:]])  # when each waypoint is flown
        ts = jnp.clip(t0 + jnp.arange(n_slices, dtype=E.dtype) / inv_dt, tw[0], tw[-1])
        d2s, _ = fld.sample(jnp.interp(ts, tw, q.wx), jnp.interp(ts, tw, q.wy), ts)
        count = count + jnp.sum((d2s <= r * r) & fld.active[:, None], axis=1)
    cv = p.cv[fld.kind] * fld.active.astype(E.dtype)
    return p.weights[1] * jnp.sum(cv * count.astype(E.dtype))


def _slice_grid(fld):
    """``(t0, inv_dt, S, inv_cell)`` of the first time-sliced table in ``fld``, or
    ``None``."""
    if isinstance(fld, GridField):
        s = fld.table.shape[2]
        return (fld.t0, fld.inv_dt, s, fld.inv_cell) if s > 1 else None
    for f in getattr(fld, "fields", ()):
        g = _slice_grid(f)
        if g is not None:
            return g
    return None


def _whole_path_penalty(E, data: Encoded):
    """What the sampled cost misses between its points (0 without ``data.ends``):
    lambda_3 per end segment whose free end is below the altitude that clears the terrain
    along it; for fields with a cheap exact ``segment_min`` (static threats, polygon
    zones), w_2 cv per segment that comes within R_max of an active threat anywhere; for
    the others (forecast tables), :func:`_sagitta_penalty`."""
    if data.ends is None:
        return 0.0
    p = data.problem
    n = p.n_waypoints
    z1, zn = data.ends.required(E[0], E[n - 1])
    bad = (E[n] < z1).astype(E.dtype) + (E[2 * n - 1] < zn).astype(E.dtype)
    out = p.lambdas[2] * bad
    fld = p.field
    if not getattr(fld, "cheap_segment_min", False):
        return out + _sagitta_penalty(E, p)
    wx, wy = waypoint_xy(p, E[:n])
    zero = jnp.zeros((n + 1,), E.dtype)  # static fields: the times are unused
    d = fld.segment_min(wx[:-1], wy[:-1], zero, wx[1:], wy[1:], zero)  # [K, n+1]
    inside = (d <= fld.radius[:, None]) & fld.active[:, None]
    cv = p.cv[fld.kind] * fld.active.astype(E.dtype)
    return out + p.weights[1] * jnp.sum(cv * jnp.sum(inside, axis=1).astype(E.dtype))


def encoded_objective(theta, data: Encoded):
    """Exact J (eq. 19) of the decoded path, plus what the sampled cost misses between its
    points (``data.ends``; :func:`_whole_path_penalty`): ``objective(x, data)`` for the
    optimisers. A path it scores free of penalties is whole-path safe against terrain at
    its end segments and against static threats and zones, and clears forecast zones by
    the sagitta margin and at the slice times; the planner's final
    :func:`~uah_jax.plan.lift.lift_path` repairs the interior segments' terrain
    (``docs/model.md`` §9.1)."""
    E = decode_theta(theta, data)
    return path_cost(data.problem, E) + _whole_path_penalty(E, data)


def smooth_encoded_objective(theta, data: Encoded, temperature):
    """The smooth surrogate of :func:`encoded_objective` (for ``+refine``; the
    whole-path penalties are counts, without gradient, and are left out)."""
    return smooth_path_cost(data.problem, decode_theta(theta, data), temperature)
