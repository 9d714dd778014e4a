"""Shared fixtures: fixed-seed keys and strict numerics for the whole suite.

Compiled programs: the suite's processes (pytest-xdist workers, the command-line
subprocesses, the notebook kernels) share one on-disk compilation cache for the run
(``UAH_JAX_CACHE``, a fresh temporary folder removed at the end), so a program one of
them compiled is loaded by the others instead of compiled again, and nothing is written
to the user's own cache. Library code turns the cache on only where a test asks for it
(the command line and the notebooks do, see ``uah_jax.enable_compilation_cache``).
"""

import os
import shutil
import tempfile

import jax
import pytest

jax.config.update("jax_numpy_rank_promotion", "raise")

_OWN_CACHE = "_UAH_JAX_TEST_CACHE_OWNER"


def pytest_configure(config):
    # The controller (or a run without workers) makes the folder before any worker
    # starts; the workers and every subprocess inherit the environment.
    if not hasattr(config, "workerinput") and "UAH_JAX_CACHE" not in os.environ:
        os.environ["UAH_JAX_CACHE"] = tempfile.mkdtemp(prefix="uah_jax_test_xla_")
        os.environ[_OWN_CACHE] = str(os.getpid())


def pytest_unconfigure(config):
    if not hasattr(config, "workerinput") and os.environ.get(_OWN_CACHE) == str(os.getpid()):
        shutil.rmtree(os.environ.pop("UAH_JAX_CACHE"), ignore_errors=True)
        os.environ.pop(_OWN_CACHE, None)


@pytest.fixture
def key():
    return jax.random.key(0)
