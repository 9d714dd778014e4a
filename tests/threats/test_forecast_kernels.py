"""The forecast's per-slice diffusion kernels (eqs. 17–18): the traced path (sigma or mu
swept under ``jit``/``vmap``) against the concrete, float64 NumPy path."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uah_jax.threats.diffusion import slice_kernels


@pytest.mark.parametrize("growth", ["sqrt", "none"])
@pytest.mark.parametrize("normalize", [True, False])
def test_traced_slice_kernels_equal_the_concrete_ones(growth, normalize):
    """Catches the traced kernel normalised or shaped differently from the NumPy one."""
    kw = dict(radius=6, truncate=3.0, normalize=normalize, growth=growth)
    ref = np.asarray(slice_kernels(1.0, 0.5, 1.7, 31, 1 / 30, **kw))
    got = np.asarray(jax.jit(lambda mu, s: slice_kernels(1.0, mu, s, 31, 1 / 30, **kw))(
        jnp.float32(0.5), jnp.float32(1.7)))
    assert got.shape == ref.shape
    np.testing.assert_allclose(got, ref, rtol=2e-5, atol=1e-7)
    if normalize:
        np.testing.assert_allclose(got.reshape(-1, 13 * 13).sum(axis=1), 1.0, rtol=1e-5)
