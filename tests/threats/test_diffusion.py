"""The diffusion kernel of eqs. 17-18 by hand, and the convolution against SciPy."""

import math

import numpy as np
import pytest
from scipy.signal import convolve2d

from uah_jax.threats.diffusion import diffuse, diffusion_kernel


def test_kernel_formula_and_normalisation():
    raw = diffusion_kernel(1.0, mu=0.0, sigma=2.0, normalize=False)
    assert raw.shape == (13, 13)
    assert raw[6, 6] == pytest.approx(1 / (math.sqrt(2 * math.pi) * 2.0), rel=1e-6)
    assert raw[6, 9] == pytest.approx(math.exp(-9 / 8) / (math.sqrt(2 * math.pi) * 2), rel=1e-6)
    assert raw[0, 0] == 0.0  # l = 6 sqrt(2) > 3 sigma: truncated
    k = diffusion_kernel(1.0, mu=1.0, sigma=2.0)
    assert k.sum() == pytest.approx(1.0, rel=1e-6)
    assert diffusion_kernel(2.0, sigma=0.0).shape == (1, 1)
    with pytest.raises(ValueError, match="sigma"):
        diffusion_kernel(1.0, sigma=-1.0)


def test_diffuse_matches_convolve2d_and_keeps_mass():
    rng = np.random.default_rng(0)
    x = rng.random((3, 20, 17)).astype(np.float32)
    k = rng.random((5, 5)).astype(np.float32)
    got = np.asarray(diffuse(x, k, normalize=False))
    ref = np.stack([convolve2d(a, k, mode="same") for a in x])
    np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-5)
    occ = np.zeros((2, 30, 30), np.float32)
    occ[0, 0, 0] = 1.0  # at the corner: the kernel spills off the map
    occ[1, 10:12, 14] = 0.5
    out = np.asarray(diffuse(occ, diffusion_kernel(1.0, sigma=2.0)))
    assert out.min() >= 0.0
    np.testing.assert_allclose(out.sum(axis=(1, 2)), 1.0, rtol=1e-5)


def test_wide_kernels_go_through_the_fft_and_match_convolve2d():
    """Kernels of more than DIRECT_TAPS weights (a fine forecast grid) are applied by FFT:
    the same "same"-size zero-padded convolution as SciPy's, one kernel per slice too,
    and the mass kept with ``normalize``."""
    from uah_jax.threats.diffusion import DIRECT_TAPS

    rng = np.random.default_rng(1)
    x = rng.random((2, 3, 40, 50)).astype(np.float32)  # [K, S, h, w]
    wide = np.stack([diffusion_kernel(0.1, sigma=s, radius=15) for s in (0.5, 0.8, 1.0)])
    assert wide.shape[-1] ** 2 > DIRECT_TAPS
    got = np.asarray(diffuse(x, wide, normalize=False))
    ref = np.stack([[convolve2d(x[k, s], wide[s], mode="same") for s in range(3)]
                    for k in range(2)])
    np.testing.assert_allclose(got, ref, rtol=1e-5, atol=2e-6)
    # A point next to the corner spills off the map: normalize gives the mass back.
    occ = np.zeros((1, 40, 50), np.float32)
    occ[0, 1, 2] = 1.0
    k1 = diffusion_kernel(0.1, sigma=1.0)
    assert k1.shape[-1] ** 2 > DIRECT_TAPS
    out = np.asarray(diffuse(occ, k1))
    assert out.min() >= 0.0 and out.sum() == pytest.approx(1.0, rel=1e-5)
    direct = convolve2d(occ[0], k1, mode="same")
    np.testing.assert_allclose(out[0], direct / direct.sum(), rtol=1e-4, atol=1e-7)
