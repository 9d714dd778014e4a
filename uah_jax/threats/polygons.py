"""Static no-fly areas as a threat field: exact distance to a polygon (``docs/model.md``).

A :class:`~uah_jax.scenario.NoFlyZone` is a polygon or multipolygon (with holes) in the
local frame. :class:`PolygonField` gives the cost, for every zone k and point p, the
**exact** squared horizontal distance from p to the zone: 0 inside (even-odd rule over
all the zone's rings), otherwise the distance to the nearest edge, computed
analytically (point-to-segment, the minimum over edges; no rasterisation), together
with the terrain height at the nearest point of the zone (for the missile term's d_o,
eq. 26). Its ``radius`` is the zone's ``margin_km`` and its ``kind`` the zone's cost
type, so the cost (eqs. 25–27), :func:`uah_jax.assess` and every planner treat a zone
exactly like a threat whose nearest position is the nearest point of the area:
"clear" means every point of the flown path stays more than ``margin_km`` from the
polygon (:meth:`PolygonField.segment_min`, exact per segment).

:class:`StackedField` puts several fields side by side on the threat axis (e.g. the
point threats' :class:`~uah_jax.StaticField` or a forecast's ``GridField`` plus the
zones), and :func:`scenario_field` is the field of everything a scenario holds.
:func:`polygon_d2` is the distance alone (no terrain), on edges from :func:`zone_edges`;
the true exposure of a flown track uses it (``docs/model.md`` §7).

Cost per call: O(K V P) for K zones of at most V edges and P points, on ``[K, V, P]``
arrays (points minor). Edges are padded per zone with zero-length edges at the zone's
first vertex, which change neither the distance nor the crossing count.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from uah_jax.rings import edges
from uah_jax.scenario import Scenario
from uah_jax.segments import field_segment_min
from uah_jax.terrain import Terrain

__all__ = ["PolygonField", "StackedField", "polygon_field", "polygon_d2",
           "segment_polygon_distance", "zone_edges",
           "stack_fields", "add_zones", "scenario_field"]


class PolygonField(NamedTuple):
    """No-fly polygons: exact distance to each zone (module docstring).

    Attributes:
        a, b: ``[K, V, 2]`` edge end points, km (padded with zero-length edges).
        terrain: the :class:`~uah_jax.Terrain`, for the height at the nearest point.
        radius: ``[K]`` R_max = the zone's margin, km.
        kind: ``[K]`` int32 cost type (0 radar, 1 missile, 2 gun; eqs. 25–27).
        active: ``[K]`` bool; padded zones are ``False``.
    """

    a: jnp.ndarray
    b: jnp.ndarray
    terrain: Terrain
    radius: jnp.ndarray
    kind: jnp.ndarray
    active: jnp.ndarray

    def sample(self, x, y, t):
        """Squared distance (km²) to each zone and the terrain height (m) at the zone's
        nearest point, each ``[K, P]``; ``t`` unused (the zones are static)."""
        del t
        d2, qx, qy = polygon_d2(self.a, self.b, x, y)
        return d2, self.terrain.height(qx, qy)

    cheap_segment_min = True

    def segment_min(self, ax, ay, ta, bx, by, tb):
        """Exact smallest distance (km) from each segment ``a -> b [M]`` to each zone:
        ``[K, M]``; 0 where the segment enters the zone (the times are unused)."""
        del ta, tb
        return segment_polygon_distance(self.a, self.b, ax, ay, bx, by)


def polygon_d2(a, b, x, y):
    """Exact squared horizontal distance from points to polygons (0 inside).

    Args:
        a, b: ``[K, V, 2]`` edge end points of K zones, km (zero-length padding allowed).
        x, y: ``[P]`` points, km.

    Returns:
        ``(d2, qx, qy)``, each ``[K, P]``: the squared distance (km²; 0 inside by the
        even-odd rule over all of the zone's edges) and the nearest point of the zone
        (the point itself inside).
    """
    ax, ay = a[..., 0:1], a[..., 1:2]  # [K, V, 1]
    bx, by = b[..., 0:1], b[..., 1:2]
    px, py = x[None, None, :], y[None, None, :]  # [1, 1, P]
    dx, dy = bx - ax, by - ay
    l2 = jnp.maximum(dx * dx + dy * dy, 1e-12)
    s = jnp.clip(((px - ax) * dx + (py - ay) * dy) / l2, 0.0, 1.0)
    nx, ny = ax + s * dx, ay + s * dy  # [K, V, P] nearest point of each edge
    ex, ey = px - nx, py - ny
    d2e = ex * ex + ey * ey
    imin = jnp.argmin(d2e, axis=1)[:, None, :]  # [K, 1, P]
    d2 = jnp.take_along_axis(d2e, imin, axis=1)[:, 0, :]
    qx = jnp.take_along_axis(nx, imin, axis=1)[:, 0, :]
    qy = jnp.take_along_axis(ny, imin, axis=1)[:, 0, :]
    straddle = (ay > py) != (by > py)
    safe = jnp.where(dy == 0, 1.0, dy)
    xc = ax + (py - ay) * dx / safe
    inside = (jnp.sum(straddle & (px < xc), axis=1) % 2) == 1  # [K, P]
    d2 = jnp.where(inside, 0.0, d2)
    qx = jnp.where(inside, x[None, :], qx)
    qy = jnp.where(inside, y[None, :], qy)
    return d2, qx, qy


def _point_segment_d2(px, py, ax, ay, bx, by):
    ex, ey = bx - ax, by - ay
    l2 = ex * ex + ey * ey
    s = jnp.clip(((px - ax) * ex + (py - ay) * ey) / jnp.where(l2 > 0, l2, 1.0), 0.0, 1.0)
    dx, dy = px - ax - s * ex, py - ay - s * ey
    return dx * dx + dy * dy


def segment_polygon_distance(a, b, ax, ay, bx, by):
    """Exact horizontal distance from segments to polygons.

    Two straight segments that do not cross are nearest at an end of one of them, so the
    distance is the smallest of: each segment end to the polygon (0 inside, even-odd
    rule, :func:`polygon_d2`) and each polygon vertex to the segment; a segment that
    properly crosses an edge has distance 0.

    Args:
        a, b: ``[K, V, 2]`` edge end points of K zones, km (zero-length padding allowed).
        ax, ay, bx, by: ``[M]`` segment ends, km.

    Returns:
        ``[K, M]`` km.
    """
    d2a = polygon_d2(a, b, ax, ay)[0]
    d2b = polygon_d2(a, b, bx, by)[0]
    ex0, ey0 = a[..., 0:1], a[..., 1:2]  # [K, V, 1]
    ex1, ey1 = b[..., 0:1], b[..., 1:2]
    sx0, sy0, sx1, sy1 = (v[None, None, :] for v in (ax, ay, bx, by))  # [1, 1, M]
    d2v = jnp.minimum(_point_segment_d2(ex0, ey0, sx0, sy0, sx1, sy1),
                      _point_segment_d2(ex1, ey1, sx0, sy0, sx1, sy1))  # [K, V, M]

    def orient(px, py, qx, qy, rx, ry):
        return (qx - px) * (ry - py) - (qy - py) * (rx - px)

    o1 = orient(sx0, sy0, sx1, sy1, ex0, ey0)
    o2 = orient(sx0, sy0, sx1, sy1, ex1, ey1)
    o3 = orient(ex0, ey0, ex1, ey1, sx0, sy0)
    o4 = orient(ex0, ey0, ex1, ey1, sx1, sy1)
    cross = jnp.any((o1 * o2 < 0) & (o3 * o4 < 0), axis=1)  # [K, M]
    d2 = jnp.minimum(jnp.minimum(d2a, d2b), jnp.min(d2v, axis=1))
    return jnp.where(cross, 0.0, jnp.sqrt(d2))


class StackedField(NamedTuple):
    """Several threat fields side by side on the threat axis (their K's add up).

    Attributes:
        fields: a tuple of threat fields, each with ``radius``, ``kind``, ``active`` and
            ``sample`` (see :mod:`uah_jax.threats.field`).
    """

    fields: tuple

    @property
    def radius(self):
        return jnp.concatenate([f.radius for f in self.fields])

    @property
    def kind(self):
        return jnp.concatenate([f.kind for f in self.fields])

    @property
    def active(self):
        return jnp.concatenate([f.active for f in self.fields])

    def sample(self, x, y, t):
        """Each field's ``sample``, concatenated along the threat axis: ``[sum K, P]``."""
        out = [f.sample(x, y, t) for f in self.fields]
        return (jnp.concatenate([d for d, _ in out], axis=0),
                jnp.concatenate([h for _, h in out], axis=0))

    @property
    def cheap_segment_min(self):
        return all(getattr(f, "cheap_segment_min", False) for f in self.fields)

    def segment_min(self, ax, ay, ta, bx, by, tb):
        """Each field's per-segment distance, concatenated: ``[sum K, M]`` km."""
        return jnp.concatenate([field_segment_min(f, ax, ay, ta, bx, by, tb)
                                for f in self.fields], axis=0)


def stack_fields(*fields) -> StackedField:
    """A :class:`StackedField` of ``fields`` (nested stacks are flattened).

    Raises:
        ValueError: without any field.
    """
    flat = []
    for f in fields:
        flat.extend(f.fields if isinstance(f, StackedField) else (f,))
    if not flat:
        raise ValueError("`stack_fields` needs at least one field")
    return StackedField(tuple(flat))


def polygon_field(scenario: Scenario, pad_to: int | None = None,
                  pad_edges: int | None = None) -> PolygonField:
    """The :class:`PolygonField` of a scenario's no-fly zones (``scenario.zones``).

    Args:
        scenario: a :class:`~uah_jax.Scenario`.
        pad_to: pad the zone axis to this many (inactive) slots; default: no padding.
        pad_edges: pad every zone to this many edges (fixed shapes across scenarios);
            default: the largest zone's edge count.

    Raises:
        ValueError: ``pad_to`` below the number of zones, or ``pad_edges`` below the
            largest zone's edge count.
    """
    zones = scenario.zones
    k = len(zones)
    size = k if pad_to is None else int(pad_to)
    if size < k:
        raise ValueError(f"`pad_to` (={pad_to}) must be >= the number of zones ({k})")
    ez, bz = zone_edges(zones, pad_edges=pad_edges)
    v = ez.shape[1]
    a = np.zeros((size, v, 2), np.float64)
    b = np.zeros((size, v, 2), np.float64)
    a[:k], b[:k] = ez, bz
    radius = np.ones(size, np.float32)
    kind = np.zeros(size, np.int32)
    active = np.zeros(size, bool)
    for i, z in enumerate(zones):
        radius[i] = scenario.zone_margin_km(z)
        kind[i] = z.code
        active[i] = True
    f32 = jnp.float32
    return PolygonField(jnp.asarray(a, f32), jnp.asarray(b, f32), scenario.terrain_model(),
                        jnp.asarray(radius), jnp.asarray(kind), jnp.asarray(active))


def zone_edges(zones, pad_edges: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The edges of no-fly zones as ``(a, b)``, each ``[Z, V, 2]`` float64 km.

    Every zone is padded to V edges with zero-length edges at its first vertex (which
    change neither the distance nor the crossing count of :func:`polygon_d2`).

    Args:
        zones: :class:`~uah_jax.scenario.NoFlyZone` s.
        pad_edges: V; default the largest zone's edge count (1 without zones).

    Raises:
        ValueError: ``pad_edges`` below the largest zone's edge count.
    """
    per = [edges([ring for poly in z.polygons for ring in poly]) for z in zones]
    v_max = max([a.shape[0] for a, _ in per], default=1)
    v = v_max if pad_edges is None else int(pad_edges)
    if v < v_max:
        raise ValueError(f"`pad_edges` (={pad_edges}) must be >= the largest zone's edge "
                         f"count ({v_max})")
    a = np.zeros((len(per), v, 2), np.float64)
    b = np.zeros((len(per), v, 2), np.float64)
    for i, (ai, bi) in enumerate(per):
        a[i], b[i] = ai[0], ai[0]
        a[i, :len(ai)], b[i, :len(bi)] = ai, bi
    return a, b


def add_zones(field, scenario: Scenario, pad_to: int | None = None):
    """``field`` (any threat field, e.g. a forecast's) with the scenario's no-fly zones
    stacked after its threats; ``field`` itself when the scenario has no zone and no
    ``pad_to``."""
    if not scenario.zones and pad_to is None:
        return field
    return stack_fields(field, polygon_field(scenario, pad_to=pad_to))


def scenario_field(scenario: Scenario, pad_to: int | None = None):
    """Every static threat a scenario holds: its point threats (``static_field``) and,
    after them on the threat axis, its no-fly zones (``polygon_field``).

    Pass it to ``make_problem(scenario, field=scenario_field(scenario))``; equal to
    ``static_field(scenario, pad_to)`` for a scenario without zones.
    """
    from uah_jax.threats.field import static_field

    return add_zones(static_field(scenario, pad_to=pad_to), scenario)
