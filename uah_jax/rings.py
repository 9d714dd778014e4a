"""Polygon rings in NumPy: validation, orientation, point-in-polygon, segment distance.

A *polygon* is a sequence of closed rings of ``(x, y)`` points: ring 0 is the exterior,
any further rings are holes (GeoJSON's layout). A ring is *closed* when its last point
repeats its first, and needs at least three distinct points. :func:`check_polygon`
rejects unclosed rings, repeated consecutive points, self-intersections (two edges of
the polygon, in the same ring or in different rings, that touch anywhere except at the
vertex two consecutive edges share), and holes outside the exterior. These checks are
plain NumPy (O(E²) in the polygon's E edges, chunked), so the core install needs no
geometry package.

Used by :class:`uah_jax.scenario.NoFlyZone` and :mod:`uah_jax.geo.geojson`; the cost's
distance to a polygon is :mod:`uah_jax.threats.polygons`.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["check_polygon", "check_multipolygon", "signed_area", "orient", "edges", "contains",
           "distance_to_edges"]


def signed_area(ring) -> float:
    """Shoelace area of a closed ring; positive when counter-clockwise."""
    r = np.asarray(ring, np.float64)
    x, y = r[:, 0], r[:, 1]
    return 0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))


def orient(rings):
    """Rings with the exterior counter-clockwise and the holes clockwise (RFC 7946)."""
    out = []
    for i, ring in enumerate(rings):
        r = [tuple(p) for p in ring]
        ccw = signed_area(r) > 0
        if ccw != (i == 0):
            r = r[::-1]
        out.append(tuple(r))
    return tuple(out)


def edges(rings) -> tuple[np.ndarray, np.ndarray]:
    """All edges of a polygon's rings as ``(a [E, 2], b [E, 2])`` float64."""
    a = [np.asarray(r, np.float64)[:-1] for r in rings]
    b = [np.asarray(r, np.float64)[1:] for r in rings]
    return np.concatenate(a), np.concatenate(b)


def contains(rings, x, y) -> np.ndarray:
    """Even-odd point-in-polygon test for points ``x, y [P]`` (boundary: either side)."""
    a, b = edges(rings)
    x = np.asarray(x, np.float64)[None, :]
    y = np.asarray(y, np.float64)[None, :]
    ax, ay, bx, by = (v[:, None] for v in (a[:, 0], a[:, 1], b[:, 0], b[:, 1]))
    straddle = (ay > y) != (by > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = ax + (y - ay) * (bx - ax) / (by - ay)
    return (np.sum(straddle & (x < xc), axis=0) % 2) == 1


def distance_to_edges(rings, x, y) -> np.ndarray:
    """Distance ``[P]`` from points to the nearest edge of the rings (brute force)."""
    a, b = edges(rings)
    px = np.asarray(x, np.float64)[None, :]
    py = np.asarray(y, np.float64)[None, :]
    ax, ay = a[:, 0:1], a[:, 1:2]
    dx, dy = (b - a)[:, 0:1], (b - a)[:, 1:2]
    l2 = np.maximum(dx * dx + dy * dy, 1e-300)
    t = np.clip(((px - ax) * dx + (py - ay) * dy) / l2, 0.0, 1.0)
    ex, ey = px - (ax + t * dx), py - (ay + t * dy)
    return np.sqrt(np.min(ex * ex + ey * ey, axis=0))


def _orient3(ax, ay, bx, by, cx, cy):
    return np.sign((bx - ax) * (cy - ay) - (by - ay) * (cx - ax))


def _on_segment(ax, ay, bx, by, cx, cy):
    return ((np.minimum(ax, bx) <= cx) & (cx <= np.maximum(ax, bx))
            & (np.minimum(ay, by) <= cy) & (cy <= np.maximum(ay, by)))


def _first_crossing(a, b, first, last, split=None) -> tuple[int, int] | None:
    """First pair of edges (i < j) that meet other than at the vertex two consecutive
    edges of a ring share (consecutive edges folding back onto each other count). With
    ``split``, only pairs ``i < split <= j`` (two unrelated edge sets)."""
    e = a.shape[0]
    idx = np.arange(e)
    d = b - a
    chunk = max(1, 4_000_000 // max(e, 1))
    for s in range(0, e, chunk):
        i = idx[s:s + chunk, None]
        j = idx[None, :]
        p1x, p1y, p2x, p2y = a[i, 0], a[i, 1], b[i, 0], b[i, 1]
        q1x, q1y, q2x, q2y = a[j, 0], a[j, 1], b[j, 0], b[j, 1]
        o1 = _orient3(p1x, p1y, p2x, p2y, q1x, q1y)
        o2 = _orient3(p1x, p1y, p2x, p2y, q2x, q2y)
        o3 = _orient3(q1x, q1y, q2x, q2y, p1x, p1y)
        o4 = _orient3(q1x, q1y, q2x, q2y, p2x, p2y)
        hit = (o1 != o2) & (o3 != o4) & (o1 != 0) & (o2 != 0) & (o3 != 0) & (o4 != 0)
        hit |= (o1 == 0) & _on_segment(p1x, p1y, p2x, p2y, q1x, q1y)
        hit |= (o2 == 0) & _on_segment(p1x, p1y, p2x, p2y, q2x, q2y)
        hit |= (o3 == 0) & _on_segment(q1x, q1y, q2x, q2y, p1x, p1y)
        hit |= (o4 == 0) & _on_segment(q1x, q1y, q2x, q2y, p2x, p2y)
        adjacent = ((j == i + 1) & (last[i] >= j)) | ((i == first[i]) & (j == last[i])
                                                       & (j > i + 1))
        cross = d[i, 0] * d[j, 1] - d[i, 1] * d[j, 0]
        dot = d[i, 0] * d[j, 0] + d[i, 1] * d[j, 1]
        fold = (cross == 0) & (dot < 0)
        hit = (j > i) & np.where(adjacent, fold, hit)
        if split is not None:
            hit &= (i < split) & (j >= split)
        if np.any(hit):
            ii, jj = np.argwhere(hit)[0]
            return int(ii + s), int(jj)
    return None


def check_polygon(rings, where: str):
    """Validates one polygon and returns it as a tuple of rings of float pairs.

    Args:
        rings: a sequence of rings; each a sequence of ``(x, y)`` points, closed (last
            point equal to the first). Ring 0 is the exterior, the others are holes.
        where: what to call the polygon in error messages.

    Returns:
        ``tuple[tuple[tuple[float, float], ...], ...]`` (orientation unchanged).

    Raises:
        ValueError: no ring, a ring that is not closed or has fewer than 3 distinct
            points, a point that is not two finite numbers, two consecutive equal
            points, zero area, a self-intersection (the message gives the two edges), or
            a hole outside the exterior.
    """
    if isinstance(rings, (str, bytes)) or not hasattr(rings, "__len__") or len(rings) == 0:
        raise ValueError(f"{where}: a polygon needs at least one ring (its exterior), got "
                         f"{rings!r}")
    out = []
    for k, ring in enumerate(rings):
        name = "exterior ring" if k == 0 else f"hole {k}"
        try:
            pts = tuple((float(p[0]), float(p[1])) for p in ring)
            if any(len(p) < 2 for p in ring):
                raise TypeError
        except (TypeError, ValueError, IndexError):
            raise ValueError(f"{where}: {name} must be a list of [x, y] points") from None
        if not all(math.isfinite(v) for p in pts for v in p):
            raise ValueError(f"{where}: {name} has a non-finite coordinate")
        if len(pts) < 4 or pts[0] != pts[-1]:
            raise ValueError(f"{where}: {name} is not closed (its last point must repeat "
                             f"its first, with at least 3 distinct points); got {len(pts)} "
                             f"points from {pts[0]} to {pts[-1]}")
        if any(pts[i] == pts[i + 1] for i in range(len(pts) - 1)):
            i = next(i for i in range(len(pts) - 1) if pts[i] == pts[i + 1])
            raise ValueError(f"{where}: {name} repeats point {i} ({pts[i]}) consecutively")
        if len(set(pts)) < 3:
            raise ValueError(f"{where}: {name} has fewer than 3 distinct points")
        out.append(pts)
    a, b = edges(out)
    first = np.zeros(a.shape[0], np.int64)
    last = np.zeros(a.shape[0], np.int64)
    start = 0
    for r in out:
        first[start:start + len(r) - 1] = start
        last[start:start + len(r) - 1] = start + len(r) - 2
        start += len(r) - 1
    hit = _first_crossing(a, b, first, last)
    if hit is not None:
        i, j = hit
        pt = lambda v: f"({float(v[0]):.9g}, {float(v[1]):.9g})"  # noqa: E731
        raise ValueError(f"{where}: self-intersection: edge {i} {pt(a[i])} -> {pt(b[i])} "
                         f"meets edge {j} {pt(a[j])} -> {pt(b[j])}")
    for k, ring in enumerate(out):
        if signed_area(ring) == 0.0:
            raise ValueError(f"{where}: {'exterior ring' if k == 0 else f'hole {k}'} has "
                             "zero area")
    for k in range(1, len(out)):
        px, py = out[k][0]
        if not contains(out[:1], [px], [py])[0]:
            raise ValueError(f"{where}: hole {k} lies outside the exterior ring")
    return tuple(out)


def check_multipolygon(polygons, where: str):
    """Validates a tuple of polygons (:func:`check_polygon` each) that must be disjoint.

    Raises:
        ValueError: no polygon, an invalid polygon (its index in the message), or two
            polygons whose edges meet or one of which lies inside the other.
    """
    if isinstance(polygons, (str, bytes)) or not hasattr(polygons, "__len__") \
            or len(polygons) == 0:
        raise ValueError(f"{where}: needs at least one polygon, got {polygons!r}")
    many = len(polygons) > 1
    out = tuple(check_polygon(p, f"{where} polygon {i}" if many else where)
                for i, p in enumerate(polygons))
    for i in range(len(out)):
        for j in range(i + 1, len(out)):
            ai, bi = edges(out[i])
            aj, bj = edges(out[j])
            a, b = np.concatenate([ai, aj]), np.concatenate([bi, bj])
            n = ai.shape[0]
            none = np.full(a.shape[0], -10)  # no adjacency across two polygons
            crossing = _first_crossing(a, b, none, none, split=n) is not None
            inside = (contains(out[j], [out[i][0][0][0]], [out[i][0][0][1]])[0]
                      or contains(out[i], [out[j][0][0][0]], [out[j][0][0][1]])[0])
            if crossing or inside:
                raise ValueError(f"{where}: polygons {i} and {j} overlap (a multipolygon's "
                                 "polygons must be disjoint)")
    return out
