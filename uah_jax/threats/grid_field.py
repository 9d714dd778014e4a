"""A gridded, time-sliced threat field: what a forecast hands the cost (docs/model.md §5.9).

:class:`GridField` implements the :class:`~uah_jax.threats.field.ThreatField` protocol
from a table of distance fields and nearest-zone heights over the terrain's node grid at
``S`` time slices. ``sample(x, y, t)`` interpolates **bilinearly in space and linearly in
time** (clamped to the first and last slice, and to the map border), and returns the
squared distance and the height of every threat.

Layout (docs/model.md §5.9: the threat term is bound by table reads): the table is
``[H, W, S, K, 2]`` (distance km, height m), so for one point the two neighbouring slices
of all K threats at one grid node are ``4K`` contiguous numbers, read as two rows of
``2K`` (one per slice; on CPU two narrower gathers beat one of ``4K``): eight row reads
per point (two per corner of its cell), instead of ``8K`` scattered reads from
``[K, S, H, W]`` arrays. float32 by default; float16 (the forecast's ``field_dtype``)
halves the memory, rounds by 2^-11 relative (0.02 km at 40 km, 0.25 km at 400 km;
heights 0.5 m at 1000 m) and is slower to read on CPU (the conversion runs inside XLA's
gather loop). Even read through the columns, the table reads make this field slower in
the cost than :class:`~uah_jax.threats.field.StaticField` (``benchmarks/bench_cost.py``
measures both); the approximate :class:`~uah_jax.threats._disc_field.DiscField` needs no
reads. Distances are stored
clipped to :data:`FAR_KM` (so an empty zone, whose distance is +inf, reads as "very far"
and interpolation never meets inf).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from uah_jax.segments import grid_segment_min

__all__ = ["GridField", "GridColumns", "FAR_KM", "COLUMNS_MAX_BYTES", "field_columns",
           "sample_field"]

#: Distance stored for cells with no zone (km): far enough that every cost term is ~0,
#: small enough for float16.
FAR_KM = 10000.0


class GridField(NamedTuple):
    """Threat field sampled from per-slice distance grids (a pytree).

    Attributes:
        table: ``[H, W, S, K, 2]`` (distance km, nearest-zone height m), float16/32.
        t0: time of slice 0, h. inv_dt: 1 / slice interval, 1/h.
        x_min, y_min: position of node (0, 0), km. inv_cell: 1 / node spacing, 1/km.
        radius: ``[K]`` R_max, km. kind: ``[K]`` int32. active: ``[K]`` bool.
    """

    table: jnp.ndarray
    t0: jnp.ndarray
    inv_dt: jnp.ndarray
    x_min: jnp.ndarray
    y_min: jnp.ndarray
    inv_cell: jnp.ndarray
    radius: jnp.ndarray
    kind: jnp.ndarray
    active: jnp.ndarray

    def sample(self, x, y, t):
        """``(dist2 [K, P] km², height [K, P] m)`` at points ``x, y [P]`` km, times ``t [P]`` h."""
        h, w, s, k, _ = self.table.shape
        u = jnp.clip((x - self.x_min) * self.inv_cell, 0.0, w - 1.0)
        v = jnp.clip((y - self.y_min) * self.inv_cell, 0.0, h - 1.0)
        j0 = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, w - 2)
        i0 = jnp.clip(jnp.floor(v).astype(jnp.int32), 0, h - 2)
        fu, fv = u - j0, v - i0
        ns, s0, fs = _slices(self, t)
        rows = self.table.reshape((h * w * s, k * 2))  # one slice of one node per row

        def corner(di, dj):
            # The node's slice s0 (and s0 + 1) as rows of 2K numbers, interpolated in
            # time -> [P, K, 2].
            return _read(rows, ((i0 + di) * w + j0 + dj) * s + s0, ns, fs, k)

        c00, c01, c10, c11 = corner(0, 0), corner(0, 1), corner(1, 0), corner(1, 1)
        fu_, fv_ = fu[:, None, None], fv[:, None, None]
        top = c00 + fu_ * (c01 - c00)
        bot = c10 + fu_ * (c11 - c10)
        val = top + fv_ * (bot - top)  # [P, K, 2]
        d = val[..., 0].T  # [K, P]: threats first, points minor (the cost's layout)
        return d * d, val[..., 1].T

    def segment_min(self, ax, ay, ta, bx, by, tb):
        """Exact smallest interpolated distance (km) from each segment ``a -> b [M]``,
        flown from ``ta`` to ``tb``, to each threat's zone: ``[K, M]``.

        Bilinear in space and linear in time, the distance along a segment is a cubic
        between the crossings of grid lines and slice times
        (:func:`uah_jax.segments.grid_segment_min`)."""
        h, w, s, _, _ = self.table.shape

        def dist(x, y, t):
            return jnp.sqrt(jnp.maximum(self.sample(x, y, t)[0], 0.0))

        return grid_segment_min(dist, ax, ay, ta, bx, by, tb,
                                (self.x_min, self.y_min, self.inv_cell, h, w),
                                (self.t0, self.inv_dt, s))


def _slices(field: GridField, t):
    """``(ns, s0 [P], fs [P])``: slices read per point (2, or 1 for a one-slice table),
    the first one's index and the time weight (linear in time, clamped to the first and
    last slice)."""
    s = field.table.shape[2]
    if s == 1:
        return 1, jnp.zeros(jnp.shape(t), jnp.int32), jnp.zeros(jnp.shape(t), jnp.float32)
    ts = jnp.clip((t - field.t0) * field.inv_dt, 0.0, s - 1.0)
    s0 = jnp.clip(jnp.floor(ts).astype(jnp.int32), 0, s - 2)
    return 2, s0, ts - s0


def _read(rows, r0, ns: int, fs, k: int):
    """Rows ``r0 [P]`` (and ``r0 + 1`` when ``ns == 2``) of ``rows [N, 2K]``, linear in
    time with weight ``fs [P]`` -> ``[P, K, 2]`` float32.

    One gather per slice, of rows of ``2K`` numbers: the same values as one read of both
    slices' ``4K`` contiguous numbers, and faster on CPU, with the column form and with
    the corners alike (``benchmarks/bench_cost.py``)."""
    g0 = rows[r0].reshape((-1, k, 2)).astype(jnp.float32)
    if ns == 1:
        return g0
    g1 = rows[r0 + 1].reshape((-1, k, 2)).astype(jnp.float32)
    return g0 + fs[:, None, None] * (g1 - g0)


# ---------------------------------------------------------------------------------------
# Column form: the table pre-interpolated at points of fixed x
# ---------------------------------------------------------------------------------------

#: Largest column form :func:`field_columns` builds (bytes); above it the cost reads the
#: table's four corners as usual.
COLUMNS_MAX_BYTES = 512 * 2**20


class GridColumns(NamedTuple):
    """A :class:`GridField`'s table interpolated in x at ``P`` fixed x positions.

    The path cost's evaluation points have fixed x (the planes ``P_1..P_n`` and fixed
    fractions of the segments between them, eq. 1), so each point's column pair and
    x-weight are known when the problem is made. Interpolating the table there once
    (``[P, H, S K 2]``) leaves two nodes to read per point (rows ``i0`` and ``i0 +
    1``) instead of four: half the table reads, which are most of the cost of an exact
    forecast field. Equal to :meth:`GridField.sample` up to float32
    rounding (the same trilinear interpolation, x first).

    Attributes:
        table: ``[P, H, S * K * 2]`` float32.
    """

    table: jnp.ndarray


def _columns(field: GridField, x) -> GridColumns:
    h, w, s, k, _ = field.table.shape
    u = jnp.clip((jnp.asarray(x, jnp.float32) - field.x_min) * field.inv_cell, 0.0, w - 1.0)
    j0 = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, w - 2)
    fu = (u - j0)[:, None, None]
    tab = jnp.swapaxes(field.table.reshape((h, w, s * k * 2)), 0, 1)  # [W, H, SK2]
    a = tab[j0].astype(jnp.float32)
    b = tab[j0 + 1].astype(jnp.float32)
    return GridColumns(a + fu * (b - a))


def field_columns(field, x):
    """The column form of ``field`` at points of fixed x ``[P]`` (for
    :func:`sample_field`): a :class:`GridColumns` for a :class:`GridField` (``None``
    when it would exceed :data:`COLUMNS_MAX_BYTES`), a tuple of those for a stacked field,
    ``None`` for any other field (analytic fields need no reads)."""
    if isinstance(field, GridField):
        h, _, s, k, _ = field.table.shape
        if 4 * int(np.shape(x)[0]) * h * s * k * 2 > COLUMNS_MAX_BYTES:
            return None
        return _columns(field, x)
    sub = getattr(field, "fields", None)
    if isinstance(sub, tuple):
        cols = tuple(field_columns(f, x) for f in sub)
        return cols if any(c is not None for c in cols) else None
    return None


def sample_field(field, columns, x, y, t):
    """``field.sample(x, y, t)``, reading ``columns`` (from :func:`field_columns` at the
    same ``x``) where there are any."""
    if columns is None:
        return field.sample(x, y, t)
    if isinstance(columns, GridColumns):
        return _sample_columns(field, columns, y, t)
    out = [sample_field(f, c, x, y, t) for f, c in zip(field.fields, columns)]
    return (jnp.concatenate([d for d, _ in out], axis=0),
            jnp.concatenate([hh for _, hh in out], axis=0))


def _sample_columns(field: GridField, cols: GridColumns, y, t):
    h, w, s, k, _ = field.table.shape
    v = jnp.clip((y - field.y_min) * field.inv_cell, 0.0, h - 1.0)
    i0 = jnp.clip(jnp.floor(v).astype(jnp.int32), 0, h - 2)
    fv = v - i0
    ns, s0, fs = _slices(field, t)
    rows = cols.table.reshape((-1, k * 2))  # [P H S, 2K]: one slice of one node per row
    pts = jnp.arange(y.shape[0], dtype=jnp.int32)

    def row(di):
        return _read(rows, (pts * h + i0 + di) * s + s0, ns, fs, k)

    lo, hi = row(0), row(1)
    val = lo + fv[:, None, None] * (hi - lo)  # [P, K, 2]
    d = val[..., 0].T
    return d * d, val[..., 1].T
