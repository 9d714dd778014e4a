"""Threat fields: what the path cost needs to know about the ground threats (``docs/model.md``).

For each threat k the cost needs, at a point (x, y) km and time t h:

* ``d_b``: the horizontal distance (km) to the threat's nearest possible position at t,
* the terrain height (m) of that nearest position, so the missile term can form the
  3-D distance ``d_o`` (eq. 26),

plus the threat's radius R_max, type code and whether the slot is in use (threats are
padded with a mask so that shapes never change across replans).

Any pytree with the attributes ``radius [K]``, ``kind [K]`` (int: 0 radar, 1 missile,
2 gun), ``active [K]`` (bool) and a method ``sample(x, y, t) -> (dist2, height)`` taking
arrays ``[P]`` and returning ``[K, P]`` arrays (squared horizontal distance in km², and
height in m; threats first so that the long point axis is the minor, vectorised one) is
a threat field. The cost calls only that, so it never cares which kind it
gets: :class:`StaticField` (threats that do not move: analytic distance to a point, a few
flops) here, and the gridded forecast field of :mod:`uah_jax.threats.forecast`.
A field may also offer ``segment_min(ax, ay, ta, bx, by, tb) -> [K, M]``, the exact
smallest distance from each straight segment (flown from time ``ta`` to ``tb``) to each
threat; :func:`uah_jax.assess` judges the whole flown path with it (fields without it are
read on a fine subdivision, :func:`uah_jax.segments.sampled_min`). A field whose
``segment_min`` is about as cheap as ``sample`` says so with a class attribute
``cheap_segment_min = True``; the planner's objective then charges exact segment
intrusions on every evaluation.
Squared distances are returned because the cost compares ``d_b <= R_max`` as
``d_b^2 <= R_max^2`` and needs ``1/d_b`` as one ``rsqrt``.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import jax.numpy as jnp
import numpy as np

from uah_jax.threats.slots import threat_slots

__all__ = ["ThreatField", "StaticField", "static_field"]


class ThreatField(Protocol):
    """The interface every threat field provides (structural; see module docstring)."""

    radius: jnp.ndarray  # [K] km
    kind: jnp.ndarray  # [K] int32
    active: jnp.ndarray  # [K] bool

    def sample(self, x, y, t):  # [P], [P], [P] -> ([K, P] km², [K, P] m)
        ...


class StaticField(NamedTuple):
    """Threats that stay where they are: distance to a fixed point.

    Attributes:
        xy: ``[K, 2]`` threat positions, km.
        height: ``[K]`` terrain height at each threat, m.
        radius: ``[K]`` R_max, km.
        kind: ``[K]`` int32 type codes (index into ``uah_jax.scenario.THREAT_KINDS``).
        active: ``[K]`` bool; padded slots are ``False`` and contribute no cost.
    """

    xy: jnp.ndarray
    height: jnp.ndarray
    radius: jnp.ndarray
    kind: jnp.ndarray
    active: jnp.ndarray

    def sample(self, x, y, t):
        """Squared horizontal distance (km²) and height (m), each ``[K, P]``; ``t`` unused."""
        del t
        dx = x[None, :] - self.xy[:, 0:1]
        dy = y[None, :] - self.xy[:, 1:2]
        dist2 = dx * dx + dy * dy
        return dist2, jnp.broadcast_to(self.height[:, None], dist2.shape)

    #: ``segment_min`` costs about as much as ``sample`` at one point per segment, so
    #: the planner's objective can afford it on every evaluation.
    cheap_segment_min = True

    def segment_min(self, ax, ay, ta, bx, by, tb):
        """Exact smallest distance (km) from each segment ``a -> b [M]`` to each threat,
        by the closest point on the segment: ``[K, M]``; the times are unused."""
        del ta, tb
        ex, ey = (bx - ax)[None, :], (by - ay)[None, :]
        px, py = self.xy[:, 0:1] - ax[None, :], self.xy[:, 1:2] - ay[None, :]
        l2 = ex * ex + ey * ey
        s = jnp.clip((px * ex + py * ey) / jnp.where(l2 > 0, l2, 1.0), 0.0, 1.0)
        return jnp.hypot(px - s * ex, py - s * ey)


def static_field(scenario, pad_to: int | None = None, *, positions=None) -> StaticField:
    """The :class:`StaticField` of a scenario's threats at their initial positions (or at
    ``positions``, e.g. an observation).

    Args:
        scenario: a :class:`~uah_jax.Scenario`.
        pad_to: pad the threat axis to this many slots (inactive), so scenarios with
            different threat counts share one compiled cost; default: no padding.
            Padded slots are inactive (see :mod:`uah_jax.threats.slots`).
        positions: ``[K, 2]`` (x, y km) of the threats instead of their initial ones
            (the replanning driver's static picture of its newest observation).

    Raises:
        ValueError: if ``pad_to`` is smaller than the number of threats.
    """
    slots = threat_slots(scenario, pad_to)
    terrain = scenario.terrain_model()
    xy_j = jnp.asarray(np.stack([slots.x, slots.y], axis=-1) if positions is None
                       else np.asarray(positions, np.float32))
    height = terrain.height(xy_j[:, 0], xy_j[:, 1])
    return StaticField(xy_j, height.astype(jnp.float32), jnp.asarray(slots.radius),
                       jnp.asarray(slots.kind), jnp.asarray(slots.active))
