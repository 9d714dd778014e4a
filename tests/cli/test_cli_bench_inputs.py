"""``uah-jax bench`` on scenario files that cannot run: refused in one line, before any cell.

``tests/cli/test_cli_export_checks.py`` covers a bad scenario .json given alone (invalid
JSON, a bad or missing field). Here: a DEM file the JSON names that is missing, not a
TIFF, or of the wrong size; a JSON that is not an object; and each bad file listed
*after* a valid preset or a valid scenario file — so only reading every file before the
first cell (``docs/model.md`` §9.3) refuses it before the preset's cells run. Each run:
exit status 2, one stderr line ``uah-jax: error: ...`` naming the file (and the DEM),
no traceback (in-process, an uncaught exception fails the test; one case also runs the
installed command in a subprocess), and nothing in the output folder.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from uah_jax import cli
from uah_jax.scenario import Scenario, TerrainSpec

ROOT = Path(__file__).resolve().parents[2]


def _scenario(dem: Path) -> Scenario:
    """A 2 x 1 km scenario on a plain 0.1 km DEM file (21 x 11 nodes)."""
    return Scenario("dem", bounds=(0.0, 2.0, 0.0, 1.0, 0.0, 800.0), start=(0.1, 0.5, 300.0),
                    target=(1.9, 0.5, 300.0), cell_km=0.1, terrain=TerrainSpec.from_file(dem))


def _bad(folder: Path, case: str):
    """A scenario file that cannot run, and what its error line must name."""
    path = folder / f"{case.replace(' ', '_')}.json"
    if case == "dem missing":
        _scenario(folder / "nowhere" / "dem.npy").to_json(path)
        return path, [path.name, "dem.npy"]
    if case == "dem not a tiff":
        (folder / "dem.tif").write_bytes(b"this is not a TIFF file at all")
        d = _scenario(folder / "placeholder.npy").to_dict()
        d["terrain"]["path"] = str(folder / "dem.tif")
        path.write_text(json.dumps(d))
        return path, [path.name, "dem.tif"]
    if case == "dem wrong size":
        np.save(folder / "small.npy", np.full((5, 7), 50.0, np.float32))
        _scenario(folder / "small.npy").to_json(path)
        return path, [path.name, "small.npy"]
    if case == "not an object":
        path.write_text("[1, 2, 3]")
        return path, [path.name]
    if case == "empty":
        path.write_text("")
        return path, [path.name, "not valid JSON"]
    if case == "invalid json":
        path.write_text('{"name": "x", "bounds": [0, 1,')
        return path, [path.name, "not valid JSON"]
    assert case == "bad field"
    np.save(folder / "dem.npy", np.full((11, 21), 50.0, np.float32))
    d = _scenario(folder / "dem.npy").to_dict()
    d["cell_km"] = -0.1
    path.write_text(json.dumps(d))
    return path, [path.name, "cell_km"]


def _bench(problems, out):
    return ["--no-cache", "bench", "--problems", *problems, "--algos", "abc", "--seeds", "1",
            "--evals", "150", "--devices", "1", "--no-pictures", "--out", str(out)]


def _refused(capsys, argv) -> str:
    """Runs ``argv`` in-process: exit status 2, stderr exactly one ``uah-jax: error:``
    line, nothing on stdout; returns that line."""
    rc = cli.main(argv)
    cap = capsys.readouterr()
    lines = [line for line in cap.err.replace("\r", "\n").splitlines() if line.strip()]
    assert rc == 2, cap.err
    assert len(lines) == 1 and lines[0].startswith("uah-jax: error: "), cap.err
    assert cap.out == "", cap.out
    for leak in ("Traceback", "File \"", "Error:", "__init__", "could not convert"):
        assert leak not in lines[0], lines[0]
    return lines[0]


CASES = ["dem missing", "dem not a tiff", "dem wrong size", "not an object", "empty",
         "invalid json", "bad field"]


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("first", [None, "map1", "good.json"])
def test_bench_refuses_a_bad_scenario_before_any_cell(tmp_path, capsys, case, first):
    bad, needles = _bad(tmp_path, case)
    problems = [str(bad)]
    if first == "good.json":
        np.save(tmp_path / "good.npy", np.full((11, 21), 50.0, np.float32))
        _scenario(tmp_path / "good.npy").to_json(tmp_path / "good.json")
        problems.insert(0, str(tmp_path / "good.json"))
    elif first is not None:
        problems.insert(0, first)
    out = tmp_path / "out"
    line = _refused(capsys, _bench(problems, out))
    for needle in needles:
        assert needle in line, line
    assert not out.exists()  # refused before the output folder is made


def test_an_existing_output_folder_stays_empty(tmp_path, capsys):
    bad, _ = _bad(tmp_path, "dem missing")
    out = tmp_path / "out"
    out.mkdir()
    _refused(capsys, _bench(["sphere", "map1", str(bad)], out))
    assert list(out.iterdir()) == []


def test_the_command_refuses_in_one_line_in_a_subprocess(tmp_path):
    """The installed entry point: exit status 2 and one stderr line, no traceback."""
    bad, needles = _bad(tmp_path, "dem missing")
    out = tmp_path / "out"
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    res = subprocess.run([sys.executable, "-m", "uah_jax.cli", *_bench(["map1", str(bad)], out)],
                         capture_output=True, text=True, cwd=ROOT, env=env, timeout=120)
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert res.returncode == 2, res.stderr
    assert len(lines) == 1 and lines[0].startswith("uah-jax: error: "), res.stderr
    assert "Traceback" not in res.stderr and res.stdout == ""
    for needle in needles:
        assert needle in lines[0], lines[0]
    assert not out.exists()
