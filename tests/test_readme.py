"""The README's examples run as written, and its quick start is what CI runs.

* Every ```python block runs as written, in order, in one namespace, in a fresh
  temporary folder (the blocks write files there: a scenario's JSON, a DEM, a mission
  record, exported missions). No text is substituted: the README's examples use small
  sizes where the size is not the point (8 seeds, 64 particles, 100 worlds). A failing
  block fails the test with its number, its first line in the README and the traceback.
  This test is marked ``slow``: on a CPU nearly all of its time is compiling the
  programs the examples show (the planner single and batched, the forecast, the
  optimisers, a whole mission: about 3 minutes of one core), which smaller sizes do
  not shorten; ``python -m pytest -m slow tests/test_readme.py`` runs it.
* ```bash blocks are checked only syntactically (``bash -n``), and the Python inside a
  ``python -c "..."`` command is compiled, not run: they install packages, run the whole
  suite, fly full missions or name the user's own files.
* The quick start has exactly two commands, and the second one installs and tests as
  ``.ci/run`` does.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import traceback
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
FENCE = re.compile(r"^```([a-z]*)\n(.*?)^```$", re.S | re.M)


def _blocks(*langs: str) -> list[tuple[int, str]]:
    """``(first line number, text)`` of each fenced block in one of ``langs``."""
    text = README.read_text(encoding="utf-8")
    return [(text.count("\n", 0, m.start()) + 2, m.group(2))
            for m in FENCE.finditer(text) if m.group(1) in langs]


def _quick_start() -> list[str]:
    text = README.read_text(encoding="utf-8")
    section = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    block = FENCE.search(section)
    assert block is not None and block.group(1) == "bash", "the quick start has no bash block"
    return [ln for ln in block.group(2).splitlines() if ln.strip() and not ln.startswith("#")]


@pytest.mark.slow
def test_python_blocks_run_in_order(tmp_path, monkeypatch):
    blocks = _blocks("python")
    assert len(blocks) >= 8, "the README's examples are gone"
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "__readme__"}
    for i, (line, code) in enumerate(blocks, 1):
        try:
            exec(compile(code, f"README.md block {i} (line {line})", "exec"), namespace)
        except Exception:  # any error fails the test, naming the block
            pytest.fail(f"README.md python block {i} of {len(blocks)} (line {line}) "
                        f"failed:\n{traceback.format_exc()}", pytrace=False)


def test_readme_shows_public_names_only():
    private = [(line, m.group(0)) for line, code in _blocks("python")
               for m in re.finditer(r"\buah_jax(?:\.\w+)*\._\w+", code)]
    assert private == []


@pytest.mark.skipif(shutil.which("bash") is None, reason="bash not found")
def test_shell_blocks_parse():
    blocks = _blocks("bash", "sh")
    assert blocks
    for line, code in blocks:
        r = subprocess.run(["bash", "-n"], input=code, capture_output=True, text=True)
        assert r.returncode == 0, f"README.md bash block at line {line}: {r.stderr}"
        for cmd in code.splitlines():
            words = shlex.split(cmd, comments=True)
            if words[:2] == ["python", "-c"]:
                compile(words[2], f"README.md python -c at line {line}", "exec")


def test_quick_start_is_what_ci_runs():
    run, test = _quick_start()
    assert run.endswith("pip install -e . && .venv/bin/uah-jax plan map1"), run
    assert test.endswith('pip install -e ".[dev]" && .venv/bin/python -m pytest'), test
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert re.search(r'^pip install( -q)? -e "\.\[dev\]"$', ci, re.M), \
        ".ci/run must install the README's second command's extras"
    assert re.search(r"^python -m pytest$", ci, re.M), ".ci/run must run the README's tests"
    pyproject = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    assert 'uah-jax = "uah_jax.cli:main"' in pyproject
