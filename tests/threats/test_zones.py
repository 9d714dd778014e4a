"""The no-fly zones: the highest-density region holding ``coverage`` of the mass, against
a sort-based reference, and the zone boundary by hand."""

import jax.numpy as jnp
import numpy as np
import pytest

from uah_jax.threats.zones import no_fly_zones, zone_boundary


@pytest.mark.parametrize("coverage", [0.5, 0.95, 1.0])
def test_zone_is_minimal_highest_density_region(coverage):
    rng = np.random.default_rng(int(coverage * 100))
    p = rng.gamma(0.3, size=(5, 23, 19)).astype(np.float32)
    p[:, :3] = 0.0
    p /= p.sum(axis=(1, 2), keepdims=True)
    zones, tau = no_fly_zones(jnp.asarray(p), coverage)
    zones = np.asarray(zones)
    for z, pi in zip(zones, p.astype(np.float64)):
        mass = pi[z].sum()
        assert mass >= coverage * pi.sum() - 1e-6
        assert not np.any(z & (pi == 0))
        lowest = pi[z].min()
        assert mass - lowest < coverage * pi.sum() + 1e-6
        if coverage == 1.0:
            continue  # float32 sums: cells below the total's resolution may be left out
        # Same set as a sort-based reference.
        order = np.sort(pi.ravel())[::-1]
        k = int(np.searchsorted(np.cumsum(order), coverage * pi.sum() - 1e-7)) + 1
        assert z.sum() == pytest.approx(k, abs=1)


def test_zone_boundary():
    z = np.zeros((7, 7), bool)
    z[1:6, 1:6] = True
    b = np.asarray(zone_boundary(z))
    assert b.sum() == 16 and not b[3, 3] and b[1, 3]
    full = np.ones((3, 3), bool)
    assert np.asarray(zone_boundary(full)).sum() == 8  # map edge counts as outside
