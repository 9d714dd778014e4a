"""Geofences a ground station accepts: each no-fly zone buffered by its margin, cut into
hole-free exclusion polygons.

The route checks and the cost keep a path more than ``margin_km`` from a zone
(``docs/model.md`` §10.5), so the fence a vehicle enforces is the zone **buffered by its
margin**, not the bare polygon. QGroundControl's fence polygons (and PX4's and
ArduPilot's) have no holes, so a buffered zone with a hole (a corridor the zone leaves
open) is cut into hole-free pieces whose union is exactly the buffered zone: a vertical
line through a point of each hole splits the polygon (:func:`shapely.ops.split`), which
opens every hole the line crosses into the pieces' exteriors; pieces that still hold a
hole are split again, so each cut removes at least one hole and the loop ends.

Buffering is done in the local frame (x, y km: the projected CRS scaled), where the margin
is a true distance. Shapely approximates the round corners of a buffer with chords of
``quad_segs`` segments per quarter circle, which lie inside the true circle; the fence is
buffered by ``margin / cos(pi / (4 quad_segs))`` instead, so every chord lies outside the
margin and the fence contains every point within ``margin_km`` of the zone (at 16 segments
per quarter, 0.12 % wider). Edges are then cut to at most :data:`FENCE_MAX_EDGE_KM` so that
straight edges in the local frame stay within a metre of the straight lines between the
same points in latitude and longitude, which is how ground stations read a fence.

Needs shapely (the ``geo`` extra), imported when called.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["FENCE_QUAD_SEGS", "FENCE_MAX_EDGE_KM", "fence_radius_km", "buffered_zone",
           "hole_free", "zone_fence"]

#: Segments per quarter circle of the buffered corners.
FENCE_QUAD_SEGS = 16

#: Longest fence edge, km: over 5 km a straight edge in the local frame and the straight
#: line between its ends in latitude / longitude differ by well under a metre.
FENCE_MAX_EDGE_KM = 5.0


def _shapely():
    try:
        import shapely
        import shapely.geometry
        import shapely.ops
    except ImportError:
        raise ImportError('exporting geofences needs shapely: pip install "uah-jax[geo]"'
                          ) from None
    return shapely


def fence_radius_km(margin_km: float, quad_segs: int = FENCE_QUAD_SEGS) -> float:
    """The buffer distance whose chords (``quad_segs`` per quarter circle) all lie at
    least ``margin_km`` from the zone: ``margin / cos(pi / (4 quad_segs))``."""
    return float(margin_km) / math.cos(math.pi / (4 * quad_segs))


def buffered_zone(zone, margin_km: float, quad_segs: int = FENCE_QUAD_SEGS):
    """The zone (a :class:`~uah_jax.scenario.NoFlyZone`, local km) as a shapely geometry
    buffered by :func:`fence_radius_km` (a ``Polygon`` or ``MultiPolygon``; holes kept
    where they stay open)."""
    shapely = _shapely()
    polys = [shapely.geometry.Polygon(p[0], list(p[1:])) for p in zone.polygons]
    geom = shapely.ops.unary_union(polys)
    return geom.buffer(fence_radius_km(margin_km, quad_segs), quad_segs=quad_segs)


def _polygons(geom) -> list:
    if geom.is_empty:
        return []
    if geom.geom_type == "Polygon":
        return [geom]
    return [g for part in geom.geoms for g in _polygons(part)]


def hole_free(geom) -> list:
    """Hole-free shapely polygons whose union is ``geom`` (a polygon or multipolygon):
    every polygon with a hole is split by the vertical line through a point of its first
    hole, and the pieces are split again until none holds a hole (module docstring)."""
    shapely = _shapely()
    todo, out = _polygons(geom), []
    while todo:
        p = todo.pop()
        if not p.interiors:
            out.append(p)
            continue
        x = shapely.geometry.Polygon(p.interiors[0]).representative_point().x
        _, y0, _, y1 = p.bounds
        cut = shapely.geometry.LineString([(x, y0 - 1.0), (x, y1 + 1.0)])
        pieces = _polygons(shapely.ops.split(p, cut))
        if len(pieces) < 2:  # cannot happen for a line through a hole; never loop on it
            raise RuntimeError("could not cut a fence polygon's hole open")
        todo.extend(pieces)
    return out


def zone_fence(zone, margin_km: float, *, quad_segs: int = FENCE_QUAD_SEGS,
               max_edge_km: float = FENCE_MAX_EDGE_KM) -> list[np.ndarray]:
    """The exclusion polygons of one no-fly zone for a ground station's fence.

    Args:
        zone: a :class:`~uah_jax.scenario.NoFlyZone` (local km).
        margin_km: its margin (``Scenario.zone_margin_km(zone)``).
        quad_segs: buffer segments per quarter circle.
        max_edge_km: the longest edge after densifying.

    Returns:
        A list of ``[V, 2]`` float64 closed exterior rings (x, y km), each hole-free;
        their union is :func:`buffered_zone` (module docstring).

    Raises:
        ImportError: without shapely (the ``geo`` extra).
    """
    shapely = _shapely()
    rings = []
    for p in hole_free(buffered_zone(zone, margin_km, quad_segs)):
        p = shapely.segmentize(p, max_edge_km)
        rings.append(np.asarray(p.exterior.coords, np.float64))
    return rings
