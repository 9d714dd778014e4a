"""The result of a forecast, :class:`Forecast`, and the queries a caller reads from it.

A forecast stores what its programs produced: the slice times, the per-(threat, slice)
crops of the occupancy, the diffused probability and the zones, the cost's packed table
and the particle tracks. Everything else is a query: the dense ``[K, S, H, W]`` views
(``prob``, ``occupancy``, ``zones``, ``distance``, ``near_height``), the zones as discs
(:meth:`Forecast.zone_discs`, :meth:`Forecast.disc_field`), point distances
(:meth:`Forecast.distance_at`) and the cost's field (:meth:`Forecast.field`).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from uah_jax.threats.grid_field import FAR_KM, GridField
from uah_jax.threats.motion import ThreatState

__all__ = ["Forecast"]


class Forecast(NamedTuple):
    """The result of :func:`~uah_jax.threats.forecast.api.forecast` (a pytree of arrays).

    Stored: the slice times, the per-(threat, slice) crops, the cost's packed table and
    the particle tracks. The dense ``[K, S, H, W]`` views are properties computed on
    demand (each as large as the table's distance lane).

    Attributes:
        times: ``[S]`` slice times, h.
        origin: ``[K, S, 2]`` int32 (row, col) of each crop's node (0, 0).
        occupancy_crop, prob_crop: ``[K, S, C, C]`` particle fractions and diffused
            probabilities in the crops (zero outside them).
        zone_crop: ``[K, S, C, C]`` bool no-fly zones (highest-density regions).
        tau: ``[K, S]`` zone thresholds (a zone is ``prob >= tau``, ``prob > 0``).
        fits: ``[K, S]`` bool, the cloud and its kernel fit the crop.
        exact: ``[K, S]`` bool, the distance field is exact on the whole map
            (``None`` from :func:`~uah_jax.threats.forecast.api.forecast_zones`).
        table: ``[H, W, S, K, 2]`` (``None`` from
            :func:`~uah_jax.threats.forecast.api.forecast_zones`) distances (km, clipped
            to :data:`~uah_jax.threats.grid_field.FAR_KM`) and nearest-zone heights (m).
        tracks: :class:`~uah_jax.threats.motion.ThreatState` of every particle,
            arrays ``[K, S, particles]``.
        radius, kind, active: ``[K]`` R_max km, type codes, slot in use.
        x_min, y_min, cell_km: the grid (node ``[i, j]`` is at
            ``(x_min + j cell_km, y_min + i cell_km)``).
        near_distance: ``[K, P]`` km, for a forecast asked only about ``P`` timed points
            (:func:`~uah_jax.threats.forecast.api.refresh_zones`'s ``near``): their
            :meth:`distance_at` for the (threat, point) pairs that could be within R_max,
            +inf for the others (no conflict); else ``None``.
    """

    times: jnp.ndarray
    origin: jnp.ndarray
    occupancy_crop: jnp.ndarray
    prob_crop: jnp.ndarray
    zone_crop: jnp.ndarray
    tau: jnp.ndarray
    fits: jnp.ndarray
    exact: jnp.ndarray
    table: jnp.ndarray
    tracks: ThreatState
    radius: jnp.ndarray
    kind: jnp.ndarray
    active: jnp.ndarray
    x_min: jnp.ndarray
    y_min: jnp.ndarray
    cell_km: jnp.ndarray
    near_distance: jnp.ndarray = None

    @property
    def grid_shape(self) -> tuple[int, int]:
        """``(H, W)`` nodes of the forecast's grid (needs the table)."""
        return tuple(self.table.shape[:2])

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` km of the grid's nodes (needs the table):
        the map's, or up to one cell more on a grid coarser than the terrain's."""
        h, w = self.grid_shape
        x0, y0, c = float(self.x_min), float(self.y_min), float(self.cell_km)
        return (x0, x0 + (w - 1) * c, y0, y0 + (h - 1) * c)

    @property
    def prob(self):
        """``[K, S, H, W]`` diffused probabilities (each slice sums to 1 by default)."""
        return _uncrop(self.prob_crop, self.origin, self.grid_shape)

    @property
    def occupancy(self):
        """``[K, S, H, W]`` particle fractions per node (sum to 1)."""
        return _uncrop(self.occupancy_crop, self.origin, self.grid_shape)

    @property
    def zones(self):
        """``[K, S, H, W]`` bool no-fly zones."""
        return _uncrop(self.zone_crop, self.origin, self.grid_shape)

    @property
    def distance(self):
        """``[K, S, H, W]`` km to the nearest zone node (0 inside; +inf: empty zone).

        Read back from the cost's table, so it carries the table's dtype rounding
        (none for the default float32; relative 2^-11 with ``field_dtype="float16"``)."""
        d = jnp.transpose(self.table[..., 0], (3, 2, 0, 1)).astype(jnp.float32)
        return jnp.where(d >= FAR_KM, jnp.inf, d)

    @property
    def near_height(self):
        """``[K, S, H, W]`` terrain height (m) of the nearest zone node."""
        return jnp.transpose(self.table[..., 1], (3, 2, 0, 1)).astype(jnp.float32)

    def zone_discs(self) -> np.ndarray:
        """``[K, S, 3]`` float64 NumPy: each zone as a disc, (centre x km, centre y km,
        equal-area radius km).

        The centre is the mean of the zone's nodes, the radius ``sqrt(n / pi) · cell``
        for ``n`` nodes (0 for an empty zone, whose centre is then its crop's node
        (0, 0)). What a mission records of the zones each plan was made against."""
        zc = np.asarray(self.zone_crop)
        org = np.asarray(self.origin)
        cell = float(self.cell_km)
        c = zc.shape[-1]
        ii, jj = np.mgrid[:c, :c]
        n = zc.sum(axis=(2, 3)).astype(np.float64)
        safe = np.maximum(n, 1.0)
        ci = (zc * ii).sum(axis=(2, 3)) / safe + org[..., 0]
        cj = (zc * jj).sum(axis=(2, 3)) / safe + org[..., 1]
        r = np.sqrt(n / np.pi) * cell
        return np.stack([float(self.x_min) + cj * cell, float(self.y_min) + ci * cell, r],
                        axis=-1)

    def disc_field(self, degree: int = 4):
        """The fast approximate :class:`~uah_jax.threats._disc_field.DiscField` (zones as
        discs moving along fitted polynomials; no table reads)."""
        from uah_jax.threats._disc_field import disc_field

        return disc_field(self, degree)

    def distance_at(self, x, y, t):
        """``[K, P]`` km: horizontal distance from points ``x, y [P]`` (km) at times
        ``t [P]`` (h) to the nearest zone node of each threat, linear in time between
        the two neighbouring slices (clamped to the first and last); +inf for an empty
        zone (at either slice) and for inactive slots.

        Exact point-to-node distances from the zone crops (no distance table needed, so
        it works on :func:`~uah_jax.threats.forecast.api.forecast_zones`);
        :class:`~uah_jax.threats.grid_field.GridField` interpolates node distances
        bilinearly instead, which differs by less than a cell. A brute-force min over
        each crop: cheap for the hundred-odd points of the replanning driver's collision
        check, not meant for the cost's inner loop.
        """
        k, s, c, _ = self.zone_crop.shape
        x = jnp.asarray(x, jnp.float32)
        y = jnp.asarray(y, jnp.float32)
        t = jnp.asarray(t, jnp.float32)
        if s > 1:
            ts = jnp.clip((t - self.times[0]) / (self.times[1] - self.times[0]), 0.0, s - 1.0)
            s0 = jnp.clip(jnp.floor(ts).astype(jnp.int32), 0, s - 2)
            s1, fs = s0 + 1, ts - s0
        else:
            s0 = s1 = jnp.zeros(x.shape, jnp.int32)
            fs = jnp.zeros_like(x)
        idx = jnp.arange(c, dtype=jnp.float32)[None, None, :]

        def at(si):  # [K, P] km
            z = self.zone_crop[:, si]  # [K, P, C, C]
            o = self.origin[:, si].astype(jnp.float32)  # [K, P, 2]
            gx = self.x_min + (o[..., 1:2] + idx) * self.cell_km  # [K, P, C] columns
            gy = self.y_min + (o[..., 0:1] + idx) * self.cell_km  # [K, P, C] rows
            dx2 = (x[None, :, None] - gx) ** 2
            dy2 = (y[None, :, None] - gy) ** 2
            d2 = jnp.where(z, dy2[..., :, None] + dx2[..., None, :], jnp.inf)  # [K, P, C, C]
            d = jnp.sqrt(jnp.min(d2, axis=(-2, -1)))
            return jnp.where(self.active[:, None], d, jnp.inf)

        d0, d1 = at(s0), at(s1)
        both = jnp.isfinite(d0) & jnp.isfinite(d1)
        return jnp.where(both, d0 + fs[None, :] * (d1 - d0), jnp.inf)

    def field(self) -> GridField:
        """The :class:`~uah_jax.threats.grid_field.GridField` the cost consumes unchanged:
        ``make_problem(scenario, field=forecast.field())``."""
        if self.table is None:
            raise ValueError("this forecast has no distance table (from `forecast_zones`): "
                             "add it with `add_table(forecast, scenario)`")
        s = self.times.shape[0]
        dt = (self.times[1] - self.times[0]) if s > 1 else jnp.float32(1.0)
        return GridField(self.table, self.times[0], 1.0 / dt, self.x_min, self.y_min,
                         1.0 / self.cell_km, self.radius, self.kind, self.active)


@functools.partial(jax.jit, static_argnames=("shape",))
def _uncrop(crops, origin, shape):
    k, s, c, c2 = crops.shape

    def one(crop, o):
        return lax.dynamic_update_slice(jnp.zeros(shape, crops.dtype), crop, (o[0], o[1]))

    dense = jax.vmap(one)(crops.reshape((k * s, c, c2)), origin.reshape((k * s, 2)))
    return dense.reshape((k, s) + tuple(shape))
