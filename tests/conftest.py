"""Shared fixtures: fixed-seed keys and strict numerics for the whole suite."""

import jax
import pytest

jax.config.update("jax_numpy_rank_promotion", "raise")


@pytest.fixture
def key():
    return jax.random.key(0)
