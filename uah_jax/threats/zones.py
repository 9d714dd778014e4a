"""No-fly zones: highest-density regions of the diffused grids (sec. 3.2.4; docs/model.md §4.4).

The no-fly zone of a threat at a time slice is the smallest set of cells holding
``coverage`` (default 0.95) of the slice's probability mass: the superlevel set
``{p >= tau}`` with the largest ``tau`` whose mass is still ``>= coverage · total``.

The threshold is found **exactly** without sorting: non-negative float32 values order
like their int32 bit patterns, so a bisection over the bit patterns ``[0, bits(max)]``
ends on the exact cell value tau after at most 31 halvings (each a masked sum over the
grid). Cells tied at tau are all in or all out (a union of tie classes is the minimal
superlevel set). Zero cells are never in a zone. Grids are processed a few at a time
(``lax.map(..., batch_size=...)``) so each one stays in cache across the 31 passes.

Boundary cells (for plots and contours): zone cells with a 4-neighbour outside the
zone; a neighbour beyond the map edge counts as outside, so boundaries close.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import lax

__all__ = ["hdr_threshold", "no_fly_zones", "zone_boundary"]

_ITERS = 31


def _threshold_one(p, coverage):
    """p: [C, M] float32 >= 0 -> tau [C] (float32 cell values)."""
    total = jnp.sum(p, axis=-1)
    need = coverage * total
    bits = lax.bitcast_convert_type(p, jnp.int32)
    lo = jnp.zeros(p.shape[:1], jnp.int32)
    hi = jnp.max(bits, axis=-1) + 1

    def body(_, lohi):
        lo, hi = lohi
        mid = lo + (hi - lo) // 2
        mass = jnp.sum(jnp.where(bits >= mid[:, None], p, 0.0), axis=-1)
        ok = mass >= need
        return jnp.where(ok, mid, lo), jnp.where(ok, hi, mid)

    lo, _ = lax.fori_loop(0, _ITERS, body, (lo, hi))
    return lax.bitcast_convert_type(lo, jnp.float32)


def hdr_threshold(prob, coverage, *, batch_size: int = 8):
    """Per-grid threshold tau of the highest-density region holding ``coverage``.

    Args:
        prob: ``[..., H, W]`` non-negative float32 grids.
        coverage: fraction in (0, 1] of each grid's mass (scalar or array ``[...]``).
        batch_size: grids processed together (static; keep ``batch_size·H·W·4`` bytes
            within the L2 cache).

    Returns:
        ``tau [...]`` float32: the zone is ``(prob >= tau) & (prob > 0)``.
    """
    prob = jnp.asarray(prob, jnp.float32)
    batch, (h, w) = prob.shape[:-2], prob.shape[-2:]
    flat = prob.reshape((-1, 1, h * w))
    cov = jnp.broadcast_to(jnp.asarray(coverage, jnp.float32), batch).reshape((-1, 1))
    tau = lax.map(lambda a: _threshold_one(a[0], a[1])[0], (flat, cov),
                  batch_size=max(1, min(int(batch_size), flat.shape[0])))
    return tau.reshape(batch)


def no_fly_zones(prob, coverage, *, batch_size: int = 8):
    """Boolean zones ``[..., H, W]``: the highest-density region of each grid.

    Args:
        prob: ``[..., H, W]`` non-negative grids (e.g. diffused occupancy).
        coverage: fraction of each grid's mass the zone holds, in (0, 1].
        batch_size: see :func:`hdr_threshold`.

    Returns:
        ``(zones, tau)``: bool ``[..., H, W]`` and the thresholds ``[...]``. A grid with
        no mass has an empty zone.
    """
    prob = jnp.asarray(prob, jnp.float32)
    tau = hdr_threshold(prob, coverage, batch_size=batch_size)
    zones = (prob >= tau[..., None, None]) & (prob > 0)
    return zones, tau


def zone_boundary(zones):
    """Zone cells with a 4-neighbour outside the zone (map edge counts as outside).

    Only slicing and boolean operations, so it runs on either array library: a NumPy
    array in gives a NumPy array out (plots call it this way, without JAX); anything
    else goes through ``jax.numpy`` (traceable under ``jit``/``vmap``).

    Args:
        zones: ``[..., H, W]`` bool zones (e.g. :attr:`Forecast.zones`).

    Returns:
        ``[..., H, W]`` bool boundary cells, a ``numpy.ndarray`` for a NumPy input, a JAX
        array otherwise.
    """
    import numpy as np

    xp = np if isinstance(zones, np.ndarray) else jnp
    z = xp.asarray(zones, dtype=bool)
    pad = xp.pad(z, [(0, 0)] * (z.ndim - 2) + [(1, 1), (1, 1)], constant_values=False)
    inner = pad[..., :-2, 1:-1] & pad[..., 2:, 1:-1] & pad[..., 1:-1, :-2] & pad[..., 1:-1, 2:]
    return z & ~inner

