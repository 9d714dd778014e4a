"""The package layout: no module hidden by a name its package re-exports, and the library
never imports the command line."""

import importlib
import pkgutil
import subprocess
import sys

import uah_jax


def _modules(pkg):
    for m in pkgutil.iter_modules(pkg.__path__):
        if m.name == "__main__":
            continue
        mod = importlib.import_module(f"{pkg.__name__}.{m.name}")
        yield pkg, m.name, mod
        if m.ispkg:
            yield from _modules(mod)


def test_no_module_is_shadowed_by_a_reexported_name():
    """e.g. ``uah_jax.threats.forecast`` must not be a function hiding a module of that name."""
    shadowed = [f"{pkg.__name__}.{name}" for pkg, name, mod in _modules(uah_jax)
                if getattr(pkg, name, mod) is not mod]
    assert shadowed == []


def test_the_library_does_not_import_the_cli():
    code = ("import sys, uah_jax, uah_jax.plot, uah_jax.study, uah_jax.mission; "
            "print(sorted(m for m in sys.modules if m.startswith('uah_jax.cli')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"
