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

A forecast diffuses slice ``s`` with its own width (:func:`slice_kernels`, the schedule
``sigma_growth``; ``docs/model.md`` §4.3). Eqs. 17–18 are written once (``_eq17``,
``_step_lengths``): concrete widths are evaluated in float64 NumPy, traced ones (a sweep
or ``vmap`` over ``sigma`` or ``mu``) in float32 JAX.
"""

from __future__ import annotations

import functools
import math

import jax.numpy as jnp
import numpy as np

from uah_jax._checks import check_float, check_optional_int, is_tracer

__all__ = ["diffusion_kernel", "diffuse", "kernel_radius", "slice_kernels", "sigma_factors",
           "SIGMA_GROWTH", "DIRECT_TAPS"]

#: Largest kernel (number of weights) :func:`diffuse` applies directly; wider ones go
#: through an FFT (a 21 x 21 kernel: the paper's maps use 13 x 13 and smaller).
DIRECT_TAPS = 441

#: The kernel-width schedules of a forecast (its ``sigma_growth`` option):
#: ``"sqrt"``: ``sigma_t = sigma · min(sqrt((t - t0) / 1 h), 1)``; ``"none"``: ``sigma``.
SIGMA_GROWTH = ("sqrt", "none")


def _step_lengths(xp, radius: int, cell_km, dtype):
    """Eq. 18: ``l_ij`` (km) of the ``[2R+1, 2R+1]`` offsets, in the array module ``xp``."""
    i = xp.arange(-radius, radius + 1, dtype=dtype)
    return xp.hypot(i[:, None], i[None, :]) * cell_km


def _eq17(xp, l, mu, sigma, reach, tol):
    """Eq. 17 at step lengths ``l``, 0 beyond ``reach`` km (``tol``: the slack of the
    comparison in ``l``'s dtype)."""
    g = xp.exp(-((l - mu) ** 2) / (2.0 * sigma**2)) / (math.sqrt(2.0 * math.pi) * sigma)
    return xp.where(l <= reach + tol, g, 0.0)


def kernel_radius(cell_km: float, max_sigma: float, truncate: float) -> int:
    """The kernel radius R (cells) that holds every width up to ``max_sigma`` km:
    ``floor(truncate · max_sigma / cell_km)`` (0 without diffusion)."""
    if max_sigma == 0:
        return 0
    return int(math.floor(truncate * max_sigma / cell_km + 1e-9))


def diffusion_kernel(cell_km: float, mu: float = 0.0, sigma: float = 2.0, *,
                     truncate: float = 3.0, normalize: bool = True,
                     radius: int | None = None) -> np.ndarray:
    """The kernel of eqs. 17–18 on the grid, ``[2R+1, 2R+1]`` float32 NumPy (computed in
    float64).

    Args:
        cell_km: grid spacing, km.
        mu: mean of the diffusion error, km (eq. 17).
        sigma: standard deviation, km; 0 = no diffusion (the identity).
        truncate: keep ``l_ij <= truncate · sigma``.
        normalize: scale to sum 1 (default); ``False`` keeps eq. 17's raw values.
        radius: R, cells; ``None``: :func:`kernel_radius` of ``sigma`` (the smallest
            array that holds the truncated kernel). A larger R pads with zeros, so
            kernels of several widths can share one array size.

    Raises:
        ValueError: for a non-positive ``cell_km``, a negative ``sigma`` or ``truncate``,
            a non-finite ``mu`` or a negative ``radius``.

    Examples:
        >>> diffusion_kernel(2.0, sigma=2.0).shape
        (7, 7)
    """
    check_float("cell_km", cell_km, 0.0, lo_open=True)
    check_float("sigma", sigma, 0.0)
    check_float("truncate", truncate, 0.0, lo_open=True)
    check_float("mu", mu)
    check_optional_int("radius", radius, 0)
    r = kernel_radius(cell_km, sigma, truncate) if radius is None else int(radius)
    if sigma == 0:
        g = np.zeros((2 * r + 1, 2 * r + 1))
        g[r, r] = 1.0
        return g.astype(np.float32)
    l = _step_lengths(np, r, cell_km, np.float64)
    g = _eq17(np, l, mu, sigma, truncate * sigma, 1e-9)
    if normalize:
        g = g / g.sum()
    return g.astype(np.float32)


def _traced_kernels(cell_km, mu, sigma, radius: int, truncate, normalize: bool):
    """Eqs. 17–18 for traced widths ``sigma [...]`` (float32 JAX): ``[..., 2R+1, 2R+1]``;
    a width of 0 gives the identity, as in :func:`diffusion_kernel`."""
    sig = jnp.asarray(sigma, jnp.float32)[..., None, None]
    l = _step_lengths(jnp, radius, cell_km, jnp.float32)
    l = jnp.broadcast_to(l, sig.shape[:-2] + l.shape)
    pos = sig > 0
    safe = jnp.where(pos, sig, 1.0)
    g = _eq17(jnp, l, mu, safe, truncate * sig, 1e-6)
    g = jnp.where(pos, g, (l == 0).astype(jnp.float32))
    if normalize:
        g = g / jnp.sum(g, axis=(-2, -1), keepdims=True)
    return g


def sigma_factors(n_slices: int, dt_h: float, growth: str) -> np.ndarray:
    """``sigma_t / sigma`` per slice: ``min(sqrt((t - t0) / 1 h), 1)`` or 1."""
    if growth == "none":
        return np.ones(n_slices)
    return np.minimum(np.sqrt(np.arange(n_slices) * dt_h), 1.0)


@functools.lru_cache(maxsize=64)
def _concrete_kernels(cell_km, mu, sigma, n_slices, dt_h, radius, truncate, normalize, growth):
    """The concrete kernels of :func:`slice_kernels` (cached: the replanning driver asks
    for the same ones at every refresh). Read-only."""
    kw = dict(truncate=truncate, normalize=normalize, radius=radius)
    if growth == "none":
        out = diffusion_kernel(cell_km, mu, sigma, **kw)
    else:
        out = np.stack([diffusion_kernel(cell_km, mu, sigma * f, **kw)
                        for f in sigma_factors(n_slices, dt_h, growth)])
    out.setflags(write=False)
    return out


def slice_kernels(cell_km: float, mu, sigma, n_slices: int, dt_h: float, *, radius: int,
                  truncate: float = 3.0, normalize: bool = True, growth: str = "sqrt"):
    """The diffusion kernels of a forecast (eqs. 17–18), as a JAX array.

    Returns ``[2R+1, 2R+1]`` for ``growth="none"`` (one kernel for every slice) or
    ``[S, 2R+1, 2R+1]`` for ``"sqrt"`` (slice s uses ``sigma · min(sqrt(s dt_h / 1 h),
    1)``; slice 0 is the identity). Weights at ``l > truncate · sigma_t`` are 0, so a
    larger static ``radius`` only pads with zeros. Concrete ``mu``/``sigma`` are computed
    in float64 NumPy (:func:`diffusion_kernel`), traced ones in float32 JAX.
    """
    if not (is_tracer(mu) or is_tracer(sigma)):
        return jnp.asarray(_concrete_kernels(float(cell_km), float(mu), float(sigma),
                                             int(n_slices), float(dt_h), int(radius),
                                             float(truncate), bool(normalize), growth))
    fac = sigma_factors(n_slices, dt_h, growth)
    sig = jnp.asarray(sigma, jnp.float32)
    if growth == "none":
        return _traced_kernels(cell_km, mu, sig, radius, truncate, normalize)
    return _traced_kernels(cell_km, mu, sig * jnp.asarray(fac, jnp.float32), radius,
                           truncate, normalize)


def diffuse(grids, kernel, *, normalize: bool = True):
    """Convolves every ``[h, w]`` grid of ``grids [..., h, w]`` with ``kernel [k, k]``
    (or, per grid, with ``kernel [..., k, k]`` whose leading axes match the trailing batch
    axes of ``grids``, e.g. one kernel per time slice).

    Zero padding at the edge ("same" output size). Kernels of up to
    :data:`DIRECT_TAPS` weights are computed as a sum of shifted, weighted copies (one
    fused loop; XLA's CPU convolution is far slower for these tiny kernels); larger ones
    (a fine forecast grid, a wide ``sigma``) by FFT, whose work does not grow with the
    kernel (float32 round-off, ~1e-7 of the mass; negative round-off is clipped to 0).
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
    if kh * kw > DIRECT_TAPS:
        return _diffuse_fft(grids, kernel, normalize)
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
    return _renormalized(grids, out) if normalize else out


def _renormalized(grids, out):
    m_in = jnp.sum(grids, axis=(-2, -1), keepdims=True)
    m_out = jnp.sum(out, axis=(-2, -1), keepdims=True)
    return out * jnp.where(m_out > 0, m_in / jnp.where(m_out > 0, m_out, 1.0), 0.0)


def _diffuse_fft(grids, kernel, normalize: bool):
    """:func:`diffuse` by FFT: the full linear convolution on a ``[h + kh - 1, w + kw -
    1]`` grid (no wrap-around), cropped to the "same" window."""
    kh, kw = kernel.shape[-2:]
    h, w = grids.shape[-2:]
    shape = (h + kh - 1, w + kw - 1)
    fg, fk = jnp.fft.rfft2(grids, s=shape), jnp.fft.rfft2(kernel, s=shape)
    fk = fk.reshape((1,) * (fg.ndim - fk.ndim) + fk.shape)  # per-grid kernels: trailing axes
    full = jnp.fft.irfft2(fg * fk, s=shape)
    out = jnp.maximum(full[..., kh // 2:kh // 2 + h, kw // 2:kw // 2 + w], 0.0)
    out = out.astype(jnp.float32)
    return _renormalized(grids, out) if normalize else out
