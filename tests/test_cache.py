"""The on-disk cache of compiled programs: a second process loads what the first
compiled (JAX's cache-hit events), with the same results; ``UAH_JAX_CACHE`` picks the
folder, ``off`` keeps it off; the command line turns it on unless given ``--no-cache``;
bad arguments are errors. Turning it on runs in fresh processes, since the cache is
process-wide JAX configuration."""

import json
import os
import subprocess
import sys

import jax
import pytest

import uah_jax
from uah_jax import cli

_SCRIPT = r"""
import json, sys
import jax, jax.numpy as jnp
from uah_jax._cache import enable_compilation_cache

hits = []
jax.monitoring.register_event_listener(
    lambda event, **kw: hits.append(event) if event.endswith("cache_hits") else None)
args = json.loads(sys.argv[1])
folder = enable_compilation_cache(args["path"], min_compile_seconds=0.0)
x = jnp.linspace(0.0, 3.0, 7)
y = jax.jit(lambda v: jnp.cumsum(jnp.sin(v) ** 2 + jnp.exp(-v)))(x)
print(json.dumps(dict(folder=None if folder is None else str(folder), hits=len(hits),
                      y=[float(v) for v in y])))
"""


def _run(path, env=None):
    out = subprocess.run([sys.executable, "-c", _SCRIPT, json.dumps(dict(path=path))],
                         capture_output=True, text=True, timeout=300,
                         env=dict(os.environ, **(env or {})))
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_second_process_loads_the_programs_the_first_compiled(tmp_path):
    folder = tmp_path / "xla"
    first = _run(str(folder))
    assert first["folder"] == str(folder.resolve()) and first["hits"] == 0
    stored = sorted(os.listdir(folder))
    assert any(name.startswith("jit_") for name in stored)
    second = _run(str(folder))
    assert second["hits"] >= 1
    assert second["y"] == first["y"]  # the loaded program gives the same numbers
    assert sorted(os.listdir(folder)) == stored  # nothing compiled again


def test_the_environment_picks_the_folder_or_keeps_it_off(tmp_path, monkeypatch):
    folder = tmp_path / "from_env"
    on = _run(None, env={"UAH_JAX_CACHE": str(folder)})
    assert on["folder"] == str(folder.resolve()) and os.listdir(folder)
    before = jax.config.jax_compilation_cache_dir
    for off in ("off", "0", "False", " no "):  # off: nothing changes, in this process too
        monkeypatch.setenv("UAH_JAX_CACHE", off)
        assert uah_jax.enable_compilation_cache() is None
        assert jax.config.jax_compilation_cache_dir == before


def test_the_default_folder_is_under_the_user_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert uah_jax._cache.default_cache_dir() == tmp_path / "uah_jax" / "xla"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert uah_jax._cache.default_cache_dir().parts[-3:] == (".cache", "uah_jax", "xla")


def test_the_command_line_turns_it_on_unless_told_not_to(monkeypatch):
    calls = []
    monkeypatch.setattr(cli, "_enable_cache", lambda: calls.append("on"))
    monkeypatch.setattr(cli.show, "run", lambda args: 0)
    assert cli.main(["show", "map1"]) == 0 and calls == ["on"]
    assert cli.main(["--no-cache", "show", "map1"]) == 0 and calls == ["on"]


def test_a_command_keeps_its_programs_in_the_folder(tmp_path):
    folder = tmp_path / "cli"
    out = subprocess.run(
        [sys.executable, "-m", "uah_jax.cli", "forecast", "map1", "--particles", "32",
         "--horizon", "0.2", "--out", str(tmp_path / "out")],
        capture_output=True, text=True, timeout=300,
        env=dict(os.environ, UAH_JAX_CACHE=str(folder)))
    assert out.returncode == 0, out.stderr
    assert any(name.startswith("jit_") for name in os.listdir(folder))


def test_bad_arguments_are_errors():
    with pytest.raises(ValueError, match="min_compile_seconds"):
        uah_jax.enable_compilation_cache("/tmp/never-created", min_compile_seconds=-1.0)


def test_an_unusable_folder_warns_and_runs_without_the_cache(tmp_path, monkeypatch, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("UAH_JAX_CACHE", str(blocker))
    before = jax.config.jax_compilation_cache_dir
    cli._enable_cache()  # what `uah-jax COMMAND` does first
    err = capsys.readouterr().err
    assert err.startswith("uah-jax: warning: compiled programs are not kept")
    assert jax.config.jax_compilation_cache_dir == before
