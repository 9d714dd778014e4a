"""A fast, approximate forecast field: each zone as a disc moving smoothly in time.

:class:`~uah_jax.threats.grid_field.GridField` is exact but costs ~100 table reads per
evaluation point (4 corners × 2 slices × K threats × (distance, height)); on CPU,
XLA's gather makes that far slower than the static field's few flops. :class:`DiscField`
needs no reads at all: each threat's zone is summarised at every slice by its centroid,
its equal-area radius and the terrain height at the centroid, and each of these is
fitted over the horizon by a polynomial in time (least squares, ``degree`` 4 by
default). ``sample`` evaluates the polynomials (Horner) and returns the squared
distance to the disc, ``max(|p - c(t)| - r(t), 0)^2``.

It is exact for a single-cell zone that does not move (a static threat), and close for
the compact, slowly drifting blobs of Table 3's threats; it is wrong for zones far from
round (e.g. a cloud split by a mountain). ``fit_error_km`` reports the largest error of
the fitted centroid and radius against the per-slice values; ``Forecast.disc_field``
builds it. Use it where speed matters more than the zone's exact outline (e.g. the
colony search), and :class:`GridField` to score and refine the final paths.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from uah_jax._checks import check_int
from uah_jax.threats.grid_field import FAR_KM

__all__ = ["DiscField", "disc_field"]


class DiscField(NamedTuple):
    """Threat field of moving discs (a pytree).

    Attributes:
        coef: ``[D+1, 4, K]`` polynomial coefficients (highest power first) of
            ``(cx km, cy km, r km, height m)`` in normalised time ``tau in [-1, 1]``.
        t0, t1: the fitted time range, h (``t`` is clamped into it).
        fit_error_km: largest fit error of centroid and radius over the slices, km.
        radius, kind, active: ``[K]`` R_max km, type codes, slot in use.
    """

    coef: jnp.ndarray
    t0: jnp.ndarray
    t1: jnp.ndarray
    fit_error_km: jnp.ndarray
    radius: jnp.ndarray
    kind: jnp.ndarray
    active: jnp.ndarray

    def sample(self, x, y, t):
        """``(dist2 [K, P] km², height [K, P] m)`` at ``x, y, t [P]``."""
        span = jnp.maximum(self.t1 - self.t0, 1e-6)
        tau = 2.0 * (jnp.clip(t, self.t0, self.t1) - self.t0) / span - 1.0  # [P]
        acc = jnp.broadcast_to(self.coef[0][:, :, None], self.coef.shape[1:] + tau.shape)
        for c in self.coef[1:]:
            acc = acc * tau[None, None, :] + c[:, :, None]  # [4, K, P]
        dx = x[None, :] - acc[0]
        dy = y[None, :] - acc[1]
        d = jnp.maximum(jnp.sqrt(dx * dx + dy * dy) - jnp.maximum(acc[2], 0.0), 0.0)
        return d * d, acc[3]


def disc_field(forecast, degree: int = 4) -> DiscField:
    """Fits a :class:`DiscField` to a forecast's zones (host-side NumPy).

    Args:
        forecast: a :class:`~uah_jax.threats.Forecast`.
        degree: polynomial degree in time (>= 0; clipped to S - 1).

    Raises:
        ValueError: for a negative ``degree``.
    """
    check_int("degree", degree, 0)
    zc = np.asarray(forecast.zone_crop)  # [K, S, C, C]
    org = np.asarray(forecast.origin)  # [K, S, 2]
    times = np.asarray(forecast.times, np.float64)
    cell = float(forecast.cell_km)
    x0, y0 = float(forecast.x_min), float(forecast.y_min)
    k, s, c, _ = zc.shape
    ii, jj = np.mgrid[:c, :c]
    n = zc.sum(axis=(2, 3)).astype(np.float64)  # [K, S]
    safe = np.maximum(n, 1.0)
    ci = (zc * ii).sum(axis=(2, 3)) / safe + org[..., 0]
    cj = (zc * jj).sum(axis=(2, 3)) / safe + org[..., 1]
    cx, cy = x0 + cj * cell, y0 + ci * cell
    r = np.maximum(np.sqrt(n / np.pi) - 0.5, 0.0) * cell
    # Height of the zone node nearest the centroid (the table's nearest-zone height there).
    h_, w_ = forecast.table.shape[:2]
    hi = np.clip(np.round(ci).astype(np.int32), 0, h_ - 1)
    hj = np.clip(np.round(cj).astype(np.int32), 0, w_ - 1)
    kk, ss = np.meshgrid(np.arange(k, dtype=np.int32), np.arange(s, dtype=np.int32),
                         indexing="ij")
    hz = np.asarray(forecast.table[hi, hj, ss, kk, 1], np.float64)  # read on the device
    far = FAR_KM
    empty = n == 0
    cx, cy, r = np.where(empty, far, cx), np.where(empty, far, cy), np.where(empty, 0.0, r)
    deg = int(min(degree, s - 1))
    t0, t1 = times[0], times[-1]
    tau = 2.0 * (times - t0) / max(t1 - t0, 1e-6) - 1.0
    vals = np.stack([cx, cy, r, hz], axis=0)  # [4, K, S]
    coef = np.polyfit(tau, vals.reshape(-1, s).T, deg).reshape(deg + 1, 4, k)
    fit = np.stack([np.polyval(coef[:, q, m], tau) for q in range(4) for m in range(k)])
    fit = fit.reshape(4, k, s)
    err = np.abs(fit[:3] - vals[:3])[:, ~empty.any(axis=1)] if (~empty).any() else np.zeros(1)
    return DiscField(jnp.asarray(coef, jnp.float32), jnp.float32(t0), jnp.float32(t1),
                     jnp.float32(err.max() if err.size else 0.0), forecast.radius,
                     forecast.kind, forecast.active)
