"""Shared fixtures: fixed-seed keys, the presets, and strict numerics for the whole suite.

``tests/`` mirrors the package (``tests/threats/``, ``tests/mission/``, ...); the presets
(``map1``, ``map2``, ``presets``) are built once per test process and shared by every
folder (a Scenario is immutable), and ``reference.py`` (independent NumPy references)
is importable from every test file because this folder is on ``sys.path``.

Compiled programs: the processes of a run that turn the on-disk compilation cache on
(the command line, in-process or as a subprocess, and the notebook kernels; see
``uah_jax.enable_compilation_cache``) share one folder, ``UAH_JAX_CACHE``: a fresh
temporary folder, removed at the end, so nothing is written to the user's own cache.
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
    # The test processes themselves share it too: a program one worker compiled (the
    # presets' costs, the planners at the tests' sizes) is loaded by the other instead of
    # compiled again. A loaded program is the executable compiling would give, so no
    # result changes; tracing still happens, so the tests that count traces still count.
    folder = os.environ["UAH_JAX_CACHE"]
    if folder.strip().lower() not in {"off", "0", "false", "no", "none", ""}:
        jax.config.update("jax_compilation_cache_dir", folder)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


def pytest_unconfigure(config):
    if not hasattr(config, "workerinput") and os.environ.get(_OWN_CACHE) == str(os.getpid()):
        shutil.rmtree(os.environ.pop("UAH_JAX_CACHE"), ignore_errors=True)
        os.environ.pop(_OWN_CACHE, None)


@pytest.fixture
def key():
    return jax.random.key(0)


@pytest.fixture(scope="session")
def map1():
    """The paper's Map 1 preset (``uah_jax.scenarios.map1()``)."""
    import uah_jax

    return uah_jax.scenarios.map1()


@pytest.fixture(scope="session")
def map2():
    """The paper's Map 2 preset (``uah_jax.scenarios.map2()``)."""
    import uah_jax

    return uah_jax.scenarios.map2()


@pytest.fixture(scope="session")
def presets(map1, map2):
    """Both presets by name."""
    return {"map1": map1, "map2": map2}
