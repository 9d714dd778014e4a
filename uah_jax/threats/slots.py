"""Fixed-size threat slots: a scenario's threats as arrays padded to ``pad_to`` entries.

Every consumer of a scenario's threats as arrays (the static field, the motion model's
initial states, the forecast) reads them from :func:`threat_slots`, so padding is written
once. Padded slots (``active`` false) sit at the map's lower-left corner with speed 0,
heading 0, radius 1 km, type radar (code 0) and intention 1; they never move and never
contribute cost. Padding keeps array shapes fixed when the number of threats changes
(e.g. a replanning driver or a batch of scenarios sharing one compiled program).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from uah_jax._checks import check_int
from uah_jax.scenario import THREAT_KINDS, MotionParams, Scenario

__all__ = ["ThreatSlots", "threat_slots"]


class ThreatSlots(NamedTuple):
    """The threat slots of a scenario (host-side NumPy arrays ``[K]``).

    Attributes:
        x, y: float32 initial positions, km.
        heading: int32 compass index 0..7.
        speed: float32 initial speed, km/h (a threat's ``speed_kmh=None`` is its type's
            mean speed, Table 3).
        radius: float32 R_max, km.
        kind: int32 type code (index into ``uah_jax.scenario.THREAT_KINDS``).
        active: bool; ``False`` for padded slots.
        intention: int32, 1 or 2 (Table 1).
        motion: the Table 3 row (:class:`~uah_jax.scenario.MotionParams`) of each slot's
            type, a tuple of length K.
    """

    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    radius: np.ndarray
    kind: np.ndarray
    active: np.ndarray
    intention: np.ndarray
    motion: tuple[MotionParams, ...]

    @property
    def size(self) -> int:
        """K, the number of slots."""
        return int(self.x.shape[0])

    @property
    def n_active(self) -> int:
        """The number of real (unpadded) threats."""
        return int(self.active.sum())


def threat_slots(scenario: Scenario, pad_to: int | None = None) -> ThreatSlots:
    """The scenario's threats as fixed-size :class:`ThreatSlots`.

    Args:
        scenario: a :class:`~uah_jax.Scenario`.
        pad_to: number of slots K (>= the number of threats); ``None``: one per threat.

    Raises:
        ValueError: if ``pad_to`` is not an integer >= the number of threats.

    Examples:
        >>> import uah_jax
        >>> from uah_jax.threats.slots import threat_slots
        >>> threat_slots(uah_jax.scenarios.map1(), pad_to=6).active.tolist()
        [True, True, True, True, False, False]
    """
    threats = scenario.threats
    n = len(threats)
    if pad_to is None:
        size = n
    else:
        size = check_int("pad_to", pad_to, 0)
    if size < n:
        raise ValueError(f"`pad_to` (={pad_to}) must be >= the number of threats ({n})")
    x = np.full(size, scenario.bounds[0], np.float32)
    y = np.full(size, scenario.bounds[2], np.float32)
    heading = np.zeros(size, np.int32)
    speed = np.zeros(size, np.float32)
    radius = np.ones(size, np.float32)
    kind = np.zeros(size, np.int32)
    active = np.zeros(size, bool)
    intention = np.ones(size, np.int32)
    motion = [scenario.motion[THREAT_KINDS[0]]] * size
    for i, t in enumerate(threats):
        mp = scenario.motion[t.kind]
        x[i], y[i] = t.x, t.y
        heading[i] = int(round(t.heading_deg / 45.0)) % 8
        speed[i] = mp.mean_speed_kmh if t.speed_kmh is None else t.speed_kmh
        radius[i], kind[i], active[i], intention[i] = t.radius_km, t.code, True, t.intention
        motion[i] = mp
    return ThreatSlots(x, y, heading, speed, radius, kind, active, intention, tuple(motion))
