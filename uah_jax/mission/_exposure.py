"""True exposure of a flown track to the true (moving) threats.

The measure of success of a mission: how long and how far the helicopter flew within
R_max of a *true* threat position (horizontal distance, as ``d_b`` of eqs. 24–27), and
how close it came to each threat. The track is a polyline of points ``[N, 3]`` at times
``[N]``; the threats' true positions are known at the same times and move linearly in
between. Each track segment is cut into ``substeps`` equal pieces and a piece counts as
exposed when its midpoint is within R_max of a threat (midpoint rule; exact in the limit
of many substeps). Pure and jit-able; ``vmap`` it over worlds.

A scenario's static no-fly zones (``docs/model.md`` §10.5) are true as they stand:
given ``zones`` (a :class:`~uah_jax.threats.PolygonField`, or anything with its edge
arrays ``a``, ``b``, ``radius`` and ``active``), a piece also counts when its midpoint
is within the zone's R_max (``margin_km``) of the polygon, inside included (d_b = 0
there, the exact distance of :func:`~uah_jax.threats.polygons.polygon_d2`), and the
per-slot arrays run over the K threats and then the Z zones, the threat axis of the
cost's field (``add_zones``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from uah_jax.threats.polygons import polygon_d2

__all__ = ["Exposure", "exposure"]


class Exposure(NamedTuple):
    """True exposure of one track (``vmap`` adds a leading batch axis).

    Attributes:
        time_h: ``[]`` time flown within R_max of at least one active threat or zone, h.
        distance_km: ``[]`` 3-D distance flown there, km.
        time_per_threat_h: ``[K + Z]`` time within R_max of each threat (then each zone),
            h (0 for inactive slots).
        closest_km: ``[K + Z]`` smallest horizontal distance to each threat (then to each
            zone's polygon, 0 inside), km (``+inf`` for inactive slots).
        margin_km: ``[K + Z]`` ``closest_km - R_max`` (negative: the track entered that
            threat's range or zone's margin).
    """

    time_h: jnp.ndarray
    distance_km: jnp.ndarray
    time_per_threat_h: jnp.ndarray
    closest_km: jnp.ndarray
    margin_km: jnp.ndarray


def exposure(times, points, threat_xy, radius, active, *, zones=None,
             substeps: int = 8) -> Exposure:
    """Exposure of a track to moving threats and static no-fly zones (midpoint rule on
    ``substeps`` per segment).

    Args:
        times: ``[N]`` track times, h (non-decreasing).
        points: ``[N, 3]`` track points (x km, y km, z m).
        threat_xy: ``[K, N, 2]`` true threat positions at ``times``, km.
        radius: ``[K]`` R_max, km.
        active: ``[K]`` bool; inactive slots never count.
        zones: the no-fly zones (module docstring) or ``None``: Z = 0.
        substeps: pieces per track segment (static).

    Returns:
        :class:`Exposure`.
    """
    times = jnp.asarray(times, jnp.float32)
    p = jnp.asarray(points, jnp.float32)
    txy = jnp.asarray(threat_xy, jnp.float32)
    radius = jnp.asarray(radius, jnp.float32)
    active = jnp.asarray(active, bool)
    m = int(substeps)
    frac = (jnp.arange(m, dtype=jnp.float32) + 0.5) / m  # [M] piece midpoints
    a, b = p[:-1], p[1:]  # [N-1, 3]
    mid = a[:, None, :] + frac[None, :, None] * (b - a)[:, None, :]  # [N-1, M, 3]
    ta, tb = txy[:, :-1], txy[:, 1:]  # [K, N-1, 2]
    tmid = ta[:, :, None, :] + frac[None, None, :, None] * (tb - ta)[:, :, None, :]
    d = jnp.hypot(mid[None, :, :, 0] - tmid[..., 0], mid[None, :, :, 1] - tmid[..., 1])
    inside = (d <= radius[:, None, None]) & active[:, None, None]  # [K, N-1, M]
    dt = (times[1:] - times[:-1]) / m  # [N-1]
    dz = (b[:, 2] - a[:, 2]) * 1e-3
    ds = jnp.sqrt(jnp.sum((b[:, :2] - a[:, :2]) ** 2, axis=-1) + dz * dz) / m  # [N-1] km
    # closest approach: over the piece midpoints and the track's own points
    d_pts = jnp.hypot(p[None, :, 0] - txy[..., 0], p[None, :, 1] - txy[..., 1])  # [K, N]
    closest = jnp.minimum(jnp.min(d.reshape((d.shape[0], -1)), axis=-1, initial=jnp.inf),
                          jnp.min(d_pts, axis=-1))
    if zones is not None:
        za = jnp.asarray(zones.a, jnp.float32)
        zb = jnp.asarray(zones.b, jnp.float32)
        zr = jnp.asarray(zones.radius, jnp.float32)
        zact = jnp.asarray(zones.active, bool)
        q = jnp.concatenate([mid[..., :2].reshape((-1, 2)), p[:, :2]], axis=0)  # [P, 2]
        d2z, _, _ = polygon_d2(za, zb, q[:, 0], q[:, 1])  # [Z, P]
        dz_all = jnp.sqrt(d2z)
        n_mid = mid.shape[0] * m
        dz_mid = dz_all[:, :n_mid].reshape((-1,) + mid.shape[:2])  # [Z, N-1, M]
        inside = jnp.concatenate(
            [inside, (dz_mid <= zr[:, None, None]) & zact[:, None, None]], axis=0)
        closest = jnp.concatenate([closest, jnp.min(dz_all, axis=-1, initial=jnp.inf)])
        radius = jnp.concatenate([radius, zr])
        active = jnp.concatenate([active, zact])
    any_in = jnp.any(inside, axis=0)  # [N-1, M]
    time_h = jnp.sum(any_in * dt[:, None])
    dist = jnp.sum(any_in * ds[:, None])
    per = jnp.sum(inside * dt[None, :, None], axis=(1, 2))
    closest = jnp.where(active, closest, jnp.inf)
    return Exposure(time_h, dist, per, closest, closest - radius)
