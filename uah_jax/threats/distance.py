"""Exact Euclidean distance transforms in pure JAX (docs/model.md §4.5, distance fields).

For a boolean mask ``[..., H, W]`` on a square grid of spacing ``cell_km``, the distance
(km) from every cell centre to the nearest ``True`` cell (0 on ``True`` cells), and
optionally the (row, col) of that nearest cell. Two separable passes, both exact
(Felzenszwalb & Huttenlocher's decomposition ``D^2(i, j) = min_i' g(i', j)^2 + (i - i')^2``):

1. along each row, the distance g to the nearest ``True`` cell of the *same row*, by a
   forward running max and a backward running min of the ``True`` column indices
   (``lax.cummax``/``lax.cummin``, O(W));
2. along each column, a min-plus reduction over rows ``i'``. The full reduction is
   O(H^2 W). With ``window=R`` it runs over only ``R`` rows ``[a, a + R)`` per image,
   with ``a`` placed on the middle of the mask's row extent; if every ``True`` row of an
   image lies in its window (its *row span* is <= R) the result is still exact for every
   cell of the image, otherwise it is an upper bound (cells whose nearest ``True`` cell
   lies in a row outside the window get a larger distance). ``exact`` in the returned
   :class:`DistanceResult` tells which images were exact.

The min and the argmin of pass 2 are one integer reduction: the key
``(g^2 + di^2) << bits | d`` (all in cell units, so integers) is reduced with ``min``.

An **empty mask** (no ``True`` cell in the window) gives ``+inf`` distances and nearest
index -1.

References: P. Felzenszwalb, D. Huttenlocher, "Distance transforms of sampled
functions", Theory of Computing 8 (2012).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
from jax import lax

__all__ = ["distance_transform", "distance_transform_full", "zone_distance_table",
           "zone_distance_keys", "decode_keys", "KeyCode", "DistanceResult"]


class DistanceResult(NamedTuple):
    """Result of :func:`distance_transform_full`.

    Attributes:
        distance: ``[..., H, W]`` float32 km (``+inf`` where no ``True`` cell was seen).
        row, col: ``[..., H, W]`` int32 index of the nearest ``True`` cell (-1 if none).
        exact: ``[...]`` bool; the window held every ``True`` row of that image.
    """

    distance: jnp.ndarray
    row: jnp.ndarray
    col: jnp.ndarray
    exact: jnp.ndarray


def _key_layout(h: int, w: int, window: int) -> tuple[int, int]:
    """(bits for the window index, row-distance sentinel) so that keys fit in int32."""
    bits = max(1, math.ceil(math.log2(max(window, 2))))
    room = (2**31 - 1) >> bits
    sentinel = h + w + 2  # any true row distance is < w; "none in this row" is larger
    if sentinel * sentinel + (h - 1) ** 2 >= room:
        raise ValueError(f"grid of shape ({h}, {w}) with `window` (={window}) is too large "
                         "for the int32 keys of the distance transform (max ~500 x 500 "
                         "with a full window)")
    return bits, sentinel


def _row_pass(mask, sentinel: int):
    """Per-row distance (cells, int32) to the nearest True column, and that column."""
    w = mask.shape[-1]
    j = jnp.arange(w, dtype=jnp.int32).reshape((1,) * (mask.ndim - 1) + (w,))
    big = jnp.int32(1 << 20)
    left = lax.cummax(jnp.where(mask, j, -big), axis=mask.ndim - 1)
    right = lax.cummin(jnp.where(mask, j, big), axis=mask.ndim - 1, reverse=True)
    dl = j - left
    dr = right - j
    use_left = dl <= dr
    g = jnp.minimum(jnp.minimum(dl, dr), sentinel)
    col = jnp.where(use_left, left, right)
    return g, col


def distance_transform_full(mask, cell_km, *, window: int | None = None) -> DistanceResult:
    """Exact Euclidean distance transform with nearest indices (see module docstring).

    Args:
        mask: bool ``[..., H, W]``; ``True`` cells are the targets (e.g. a no-fly zone).
        cell_km: grid spacing, km (a Python number or a scalar array).
        window: rows used by the column pass (static); ``None`` = all ``H`` (always
            exact, O(H^2 W)); otherwise exact for images whose ``True`` rows span at most
            ``window`` rows.

    Returns:
        A :class:`DistanceResult`.

    Raises:
        ValueError: if ``mask`` has fewer than 2 dimensions, or ``window`` is not in
            ``[1, H]``.
    """
    mask = jnp.asarray(mask)
    if mask.ndim < 2:
        raise ValueError(f"`mask` must have shape [..., H, W], got {mask.shape}")
    mask = mask.astype(bool)
    h, w = mask.shape[-2:]
    win = h if window is None else int(window)
    if not 1 <= win <= h:
        raise ValueError(f"`window` (={window!r}) must be in [1, H={h}] or None")
    bits, sentinel = _key_layout(h, w, win)
    g, col = _row_pass(mask, sentinel)  # [..., H, W]
    batch = mask.shape[:-2]

    any_row = jnp.any(mask, axis=-1)  # [..., H]
    rows = jnp.arange(h, dtype=jnp.int32)
    rows_b = rows.reshape((1,) * len(batch) + (h,))
    r0 = jnp.min(jnp.where(any_row, rows_b, h), axis=-1)  # [...]
    r1 = jnp.max(jnp.where(any_row, rows_b, -1), axis=-1)
    if win == h:
        a = jnp.zeros(batch, jnp.int32)
        gw, colw = g, col
    else:
        a = jnp.clip((r0 + r1 + 1) // 2 - win // 2, 0, h - win).astype(jnp.int32)
        flat_g = g.reshape((-1, h, w))
        flat_c = col.reshape((-1, h, w))
        flat_a = a.reshape(-1)
        take = lambda arr: jnp.take_along_axis(  # noqa: E731
            arr, (flat_a[:, None] + jnp.arange(win, dtype=jnp.int32)[None, :])[:, :, None],
            axis=1)
        gw = take(flat_g).reshape(batch + (win, w))
        colw = take(flat_c).reshape(batch + (win, w))
    exact = (r1 < r0) | ((r0 >= a) & (r1 < a + win))

    # Pass 2: key[..., i, d, j] = ((g[a+d, j]^2 + (i - a - d)^2) << bits) | d, min over d.
    nb = len(batch)
    d = jnp.arange(win, dtype=jnp.int32)
    di = (rows.reshape((1,) * nb + (h, 1)) - a[..., None, None]
          - d.reshape((1,) * nb + (1, win)))  # [..., H, win]
    g2 = gw * gw  # [..., win, W]
    key = ((g2[..., None, :, :] + (di * di)[..., :, :, None]) << bits) \
        | d.reshape((1,) * nb + (1, win, 1))  # [..., H, win, W]
    kmin = jnp.min(key, axis=-2)  # [..., H, W]
    dist2 = kmin >> bits
    dstar = kmin & ((1 << bits) - 1)
    found = dist2 < sentinel * sentinel
    near_row = a[..., None, None] + dstar
    near_col = jnp.take_along_axis(colw, dstar, axis=-2)
    dist = jnp.where(found, jnp.sqrt(dist2.astype(jnp.float32)) * cell_km, jnp.inf)
    near_row = jnp.where(found, near_row, -1).astype(jnp.int32)
    near_col = jnp.where(found, near_col, -1).astype(jnp.int32)
    return DistanceResult(dist.astype(jnp.float32), near_row, near_col, exact)


def distance_transform(mask, cell_km, *, window: int | None = None):
    """Euclidean distance (km) from every cell to the nearest ``True`` cell of ``mask``.

    Equals ``scipy.ndimage.distance_transform_edt(~mask) * cell_km`` (SciPy measures the
    distance to the nearest *zero*), computed in pure JAX (jit/vmap-able).

    Args:
        mask: bool ``[..., H, W]``.
        cell_km: grid spacing, km.
        window: see :func:`distance_transform_full` (``None``: exact, full column pass).

    Returns:
        float32 ``[..., H, W]`` distances in km; 0 on ``True`` cells; ``+inf`` everywhere
        for an empty mask (no zone: nothing to be near).

    Examples:
        >>> import numpy as np
        >>> m = np.zeros((5, 5), bool); m[2, 2] = True
        >>> float(distance_transform(m, 2.0)[0, 0])  # doctest: +ELLIPSIS
        5.65...
    """
    return distance_transform_full(mask, cell_km, window=window).distance




# ---------------------------------------------------------------------------------------
# Forecast distance fields: zones held in crops, results in the cost's table layout
# ---------------------------------------------------------------------------------------

class KeyCode(NamedTuple):
    """How :func:`decode_keys` reads the keys of :func:`zone_distance_keys`."""

    hb: int  # low bits holding the quantised height
    sentinel: int  # row distance meaning "no zone cell in this row"
    h_lo: jnp.ndarray  # lowest terrain height, m
    scale: jnp.ndarray  # quantisation levels per m


_HQ = 16  # bits of the quantised height (0.1 m steps) carried through the row pass


def _local_row_pass(mask, hq, sentinel: int):
    """Row pass on crops ``[N, R, C]`` carrying the nearest cell's quantised height."""
    c = mask.shape[-1]
    j = jnp.arange(c, dtype=jnp.int32).reshape((1, 1, c))
    big = jnp.int32(1 << 14)
    key = (j << _HQ) | hq
    left = lax.cummax(jnp.where(mask, key, -(big << _HQ)), axis=2)
    right = lax.cummin(jnp.where(mask, key, big << _HQ), axis=2, reverse=True)
    dl = j - (left >> _HQ)
    dr = (right >> _HQ) - j
    use_left = dl <= dr
    g = jnp.minimum(jnp.minimum(dl, dr), sentinel)
    hsel = jnp.where(use_left, left, right) & (2**_HQ - 1)
    return g, hsel


def zone_distance_keys(zones, origin, shape: tuple[int, int], cell_km, heights, *,
                       rows: int = 16):
    """The squared distance (cells) from every node of the full grid to the nearest zone
    node, packed with that node's quantised terrain height, for zones held in crops.

    The forecast keeps each (threat, slice) zone in a ``[C, C]`` crop at ``origin``
    (zones are small; see :mod:`uah_jax.threats.forecast.stages`). The same two exact
    passes as :func:`distance_transform_full`, arranged for that case:

    1. row pass inside the crop (running max/min of the zone columns), extended to the
       full width analytically (left of the crop the nearest zone cell of a row is its
       leftmost one, and so on), for the ``rows`` crop rows around the zone's rows;
    2. column pass: for every node ``(i, j)`` of the full ``[H, W]`` grid, the min over
       those rows of ``g^2 + (i - i')^2`` (integers, in cells), computed in ``[H, W, N]``
       layout (``N`` minor, vectorised) as one fused chain of ``rows`` integer mins of
       keys ``(d^2 << b) | q`` whose low bits carry the nearest node's quantised height
       (no gathers, no selects).

    Exact for every node of the full grid whenever the zone's rows span at most ``rows``
    rows (``exact``); otherwise rows outside the window are ignored (distances are upper
    bounds). Heights are quantised over the terrain's range into the bits the int32 keys
    leave (13 bits on a 201 x 201 grid: 0.09 m steps over Map 2's 750 m; 11 bits on
    401 x 401). Among equidistant nearest nodes the lowest is taken. An empty zone gives
    ``+inf`` and height 0.

    Args:
        zones: bool ``[N, C, C]`` crops.
        origin: int32 ``[N, 2]`` (row, col) of each crop's node (0, 0) in the full grid.
        shape: ``(H, W)`` of the full grid (static).
        cell_km: node spacing, km.
        heights: ``[H, W]`` terrain heights, m.
        rows: rows of the column pass (static), ``<= C``.

    Returns:
        ``(key [H, W, N] int32, exact [N] bool, code)``: the integer keys
        ``(d^2 << hb) | q`` (squared distance in cells, quantised height) that
        :func:`decode_keys` turns into distances and heights with ``code``. Keep the
        two in separate jitted programs where speed matters: fused, XLA recomputes the
        chain of mins for each decoded output (see
        :func:`uah_jax.threats.forecast.stages.table_stage`).
    """
    zones = jnp.asarray(zones, bool)
    n, c, c2 = zones.shape
    h, w = shape
    wr = int(min(rows, c))
    sentinel = h + w + 2
    # Keys (d^2 << hb) | q pack the squared distance (cells) with the nearest node's
    # height q, quantised over the terrain's range into the hb bits left in an int32.
    hb = min(_HQ, 31 - math.ceil(math.log2(sentinel * sentinel + h * h + 1)))
    if hb < 8:
        raise ValueError(f"grid {shape} is too large for the int32 keys")
    levels = 2**hb - 1
    heights = jnp.asarray(heights, jnp.float32)
    h_lo = jnp.min(heights)
    scale = levels / jnp.maximum(jnp.max(heights) - h_lo, 1e-3)
    r_o = origin[:, 0].astype(jnp.int32)
    c_o = origin[:, 1].astype(jnp.int32)

    any_row = jnp.any(zones, axis=2)  # [N, C]
    idx = jnp.arange(c, dtype=jnp.int32)[None, :]
    zr0 = jnp.min(jnp.where(any_row, idx, c), axis=1)
    zr1 = jnp.max(jnp.where(any_row, idx, -1), axis=1)
    a = jnp.clip((zr0 + zr1 + 1) // 2 - wr // 2, 0, c - wr).astype(jnp.int32)  # [N]
    exact = (zr1 < zr0) | ((zr0 >= a) & (zr1 < a + wr))
    d = jnp.arange(wr, dtype=jnp.int32)
    win_rows = a[:, None] + d[None, :]  # [N, Wr] crop-local
    zw = jnp.take_along_axis(zones, win_rows[:, :, None], axis=1)  # [N, Wr, C]
    grow = jnp.clip(r_o[:, None] + win_rows, 0, h - 1)  # [N, Wr] global rows
    gcol = jnp.clip(c_o[:, None] + jnp.arange(c2, dtype=jnp.int32)[None, :], 0, w - 1)
    hq_full = jnp.clip(jnp.round((heights - h_lo) * scale), 0, levels).astype(jnp.int32)
    hq = hq_full[grow[:, :, None], gcol[:, None, :]]  # [N, Wr, C]
    g_loc, h_loc = _local_row_pass(zw, hq, sentinel)

    jj = jnp.arange(w, dtype=jnp.int32)[None, :]
    jl = jnp.clip(jj - c_o[:, None], 0, c2 - 1)  # [N, W]
    extra = jnp.abs(jj - c_o[:, None] - jl)
    g_full = jnp.take_along_axis(g_loc, jl[:, None, :], axis=2) + extra[:, None, :]
    g_full = jnp.minimum(g_full, sentinel)  # [N, Wr, W]
    h_full = jnp.take_along_axis(h_loc, jl[:, None, :], axis=2)

    ga = (jnp.transpose(g_full * g_full, (1, 2, 0)) << hb) \
        | jnp.transpose(h_full, (1, 2, 0))  # [Wr, W, N]
    ii = jnp.arange(h, dtype=jnp.int32)[:, None, None]
    di = ii - (r_o[:, None] + win_rows).T[None, :, :]  # [H, Wr, N]
    gb = jnp.transpose(di * di, (1, 0, 2)) << hb  # [Wr, H, N]
    # Materialise the small operands first: otherwise XLA fuses their transposes and
    # gathers into the big loop below and recomputes them for every output element.
    # (Flattening to 2-D pins the row-major layout: otherwise XLA folds the transposes
    # into column-major layouts and the loop below reads them with a stride.) Note: the
    # CPU compiler drops optimization barriers (none is left in the optimised HLO); the
    # 2-D operands still come out as separate fusions, which is what matters here.
    ga2, gb2 = lax.optimization_barrier((ga.reshape((wr, w * n)), gb.reshape((wr, h * n))))
    # One fused chain of integer mins; the nearest node's height rides in the low bits.
    key = None
    for k in range(wr):
        term = ga2[k].reshape((1, w, n)) + gb2[k].reshape((h, 1, n))  # [H, W, N]
        key = term if key is None else jnp.minimum(key, term)
    return key, exact, KeyCode(hb, sentinel, h_lo, scale)


def decode_keys(key, code: KeyCode, cell_km, *, pairs: bool = False):
    """Distances (km, +inf where nothing was found) and nearest-zone heights (m) of the
    keys of :func:`zone_distance_keys`: two ``[H, W, N]`` arrays, or with ``pairs`` one
    ``[H, W, N, 2]`` array in the cost table's interleaved layout."""
    hb, sentinel, h_lo, scale = code
    levels = 2**hb - 1
    if pairs:
        key = jnp.broadcast_to(key[..., None], key.shape + (2,))
    dist2 = key >> hb
    found = dist2 < sentinel * sentinel
    dist = jnp.where(found, jnp.sqrt(dist2.astype(jnp.float32)) * cell_km, jnp.inf)
    height = jnp.where(found, h_lo + (key & levels).astype(jnp.float32) / scale, 0.0)
    if pairs:
        lane = lax.broadcasted_iota(jnp.int32, key.shape, key.ndim - 1)
        return jnp.where(lane == 0, dist, height)
    return dist, height


def zone_distance_table(zones, origin, shape: tuple[int, int], cell_km, heights, *,
                        rows: int = 16):
    """Distance (km) from every node of the full grid to the nearest zone node, and that
    node's terrain height (m), for zones held in crops: :func:`zone_distance_keys`
    then :func:`decode_keys`.

    Returns:
        ``(distance [H, W, N] km, height [H, W, N] m, exact [N] bool)``.
    """
    key, exact, code = zone_distance_keys(zones, origin, shape, cell_km, heights, rows=rows)
    dist, height = decode_keys(key, code, cell_km)
    return dist, height, exact
