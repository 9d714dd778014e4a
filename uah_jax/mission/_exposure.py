"""True exposure of a flown track to the true (moving) threats.

The measure of success of a mission: how long and how far the helicopter flew within
R_max of a *true* threat position (horizontal distance, as ``d_b`` of eqs. 24–27), and
how close it came to each threat. The track is a polyline of points ``[N, 3]`` at times
``[N]``; the threats' true positions are known at the same times and move linearly in
between. Each track segment is cut into ``substeps`` equal pieces and a piece counts as
exposed when its midpoint is within R_max of a threat (midpoint rule; exact in the limit
of many substeps). Pure and jit-able; ``vmap`` it over worlds.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

__all__ = ["Exposure", "exposure"]


class Exposure(NamedTuple):
    """True exposure of one track (``vmap`` adds a leading batch axis).

    Attributes:
        time_h: ``[]`` time flown within R_max of at least one active threat, h.
        distance_km: ``[]`` 3-D distance flown there, km.
        time_per_threat_h: ``[K]`` time within R_max of each threat, h (0 for inactive).
        closest_km: ``[K]`` smallest horizontal distance to each threat, km (``+inf`` for
            inactive slots).
        margin_km: ``[K]`` ``closest_km - R_max`` (negative: the track entered that
            threat's range).
    """

    time_h: jnp.ndarray
    distance_km: jnp.ndarray
    time_per_threat_h: jnp.ndarray
    closest_km: jnp.ndarray
    margin_km: jnp.ndarray


def exposure(times, points, threat_xy, radius, active, *, substeps: int = 8) -> Exposure:
    """Exposure of a track to moving threats (midpoint rule on ``substeps`` per segment).

    Args:
        times: ``[N]`` track times, h (non-decreasing).
        points: ``[N, 3]`` track points (x km, y km, z m).
        threat_xy: ``[K, N, 2]`` true threat positions at ``times``, km.
        radius: ``[K]`` R_max, km.
        active: ``[K]`` bool; inactive slots never count.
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
    any_in = jnp.any(inside, axis=0)  # [N-1, M]
    time_h = jnp.sum(any_in * dt[:, None])
    dist = jnp.sum(any_in * ds[:, None])
    per = jnp.sum(inside * dt[None, :, None], axis=(1, 2))
    # closest approach: over the piece midpoints and the track's own points
    d_pts = jnp.hypot(p[None, :, 0] - txy[..., 0], p[None, :, 1] - txy[..., 1])  # [K, N]
    closest = jnp.minimum(jnp.min(d.reshape((d.shape[0], -1)), axis=-1, initial=jnp.inf),
                          jnp.min(d_pts, axis=-1))
    closest = jnp.where(active, closest, jnp.inf)
    return Exposure(time_h, dist, per, closest, closest - radius)
