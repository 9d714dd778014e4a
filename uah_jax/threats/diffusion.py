"""Probabilistic diffusion of occupancy grids (paper sec. 3.2.3, eqs. 17–18).

Each particle's probability is spread over the neighbouring cells with the kernel

    g(i, j) = exp(-(l_ij - mu)^2 / (2 sigma^2)) / (sqrt(2 pi) sigma),
    l_ij = sqrt(i^2 + j^2) · cell_km                                   (eqs. 17, 18)

(``l_ij`` covers eq. 18's lateral ``i``, vertical ``j`` and diagonal cases at once),
truncated to ``l_ij <= truncate · sigma`` (3 sigma by default). Applied to a whole
occupancy grid this is a 2-D convolution (:func:`diffuse`).

Choices (switches):

* ``normalize=True`` (default) scales the kernel to sum 1 and, after the convolution,
  rescales each grid to its mass before diffusion, so a slice stays a probability
  distribution even where the kernel reaches past the map edge (the mass that would
  leave the map is spread back proportionally). ``normalize=False`` is the paper as
  printed: the raw kernel of eq. 17 (whose sum is not 1) and no rescaling.
* ``sigma=0`` means no diffusion (the kernel is the identity).
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

__all__ = ["diffusion_kernel", "diffuse"]


def diffusion_kernel(cell_km: float, mu: float = 0.0, sigma: float = 2.0, *,
                     truncate: float = 3.0, normalize: bool = True) -> np.ndarray:
    """The kernel of eqs. 17–18 on the grid, ``[2R+1, 2R+1]`` float32 NumPy.

    Args:
        cell_km: grid spacing, km.
        mu: mean of the diffusion error, km (eq. 17).
        sigma: standard deviation, km; 0 = no diffusion (``[[1]]``).
        truncate: keep ``l_ij <= truncate · sigma`` (R = floor(truncate sigma / cell)).
        normalize: scale to sum 1 (default); ``False`` keeps eq. 17's raw values.

    Raises:
        ValueError: for a non-positive ``cell_km``, a negative ``sigma`` or ``truncate``,
            or a non-finite ``mu``.

    Examples:
        >>> diffusion_kernel(2.0, sigma=2.0).shape
        (7, 7)
    """
    if not (math.isfinite(cell_km) and cell_km > 0):
        raise ValueError(f"`cell_km` (={cell_km!r}) must be a positive finite number")
    if not (math.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"`sigma` (={sigma!r}) must be a finite number >= 0")
    if not (math.isfinite(truncate) and truncate > 0):
        raise ValueError(f"`truncate` (={truncate!r}) must be a finite number > 0")
    if not math.isfinite(mu):
        raise ValueError(f"`mu` (={mu!r}) must be finite")
    if sigma == 0:
        return np.ones((1, 1), np.float32)
    reach = truncate * sigma
    r = int(math.floor(reach / cell_km + 1e-9))
    i = np.arange(-r, r + 1, dtype=np.float64)
    l = np.hypot(i[:, None], i[None, :]) * cell_km
    g = np.exp(-((l - mu) ** 2) / (2.0 * sigma**2)) / (math.sqrt(2.0 * math.pi) * sigma)
    g = np.where(l <= reach + 1e-9, g, 0.0)
    if normalize:
        g = g / g.sum()
    return g.astype(np.float32)


def diffuse(grids, kernel, *, normalize: bool = True):
    """Convolves every ``[h, w]`` grid of ``grids [..., h, w]`` with ``kernel [k, k]``
    (or, per grid, with ``kernel [..., k, k]`` whose leading axes match the trailing batch
    axes of ``grids``, e.g. one kernel per time slice).

    Zero padding at the edge ("same" output size), computed as a sum of shifted, weighted
    copies (one fused loop; XLA's CPU convolution is far slower for these tiny kernels).
    With ``normalize`` each output grid is rescaled to the mass of its input grid (see
    module docstring).

    Returns:
        ``[..., h, w]`` float32.
    """
    grids = jnp.asarray(grids, jnp.float32)
    kernel = jnp.asarray(kernel, jnp.float32)
    kh, kw = kernel.shape[-2:]
    if kh % 2 == 0 or kw % 2 == 0:
        raise ValueError(f"`kernel` must have odd sizes, got {kernel.shape}")
    lead = kernel.shape[:-2]
    nb = grids.ndim - 2
    if len(lead) > nb or grids.shape[nb - len(lead):nb] != lead:
        raise ValueError(f"`kernel` leading axes {lead} must match the trailing batch axes "
                         f"of `grids` {grids.shape[:nb]}")
    rh, rw = kh // 2, kw // 2
    h, w = grids.shape[-2:]
    xp = jnp.pad(grids, [(0, 0)] * nb + [(rh, rh), (rw, rw)])
    wshape = (1,) * (nb - len(lead)) + lead + (1, 1)
    out = None
    for a in range(kh):
        for b in range(kw):
            # out[i, j] += k[a, b] * x[i - (a - rh), j - (b - rw)]
            oi, oj = 2 * rh - a, 2 * rw - b
            wt = kernel[a, b] if not lead else kernel[..., a, b].reshape(wshape)
            piece = wt * xp[..., oi:oi + h, oj:oj + w]
            out = piece if out is None else out + piece
    if normalize:
        m_in = jnp.sum(grids, axis=(-2, -1), keepdims=True)
        m_out = jnp.sum(out, axis=(-2, -1), keepdims=True)
        out = out * jnp.where(m_out > 0, m_in / jnp.where(m_out > 0, m_out, 1.0), 0.0)
    return out
