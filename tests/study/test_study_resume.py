"""Study resume (``uah_jax.study.run`` on an ``out`` folder that holds finished cells):
a cell is reused only when every setting it was computed from is the same
(``docs/model.md`` §9.3).

Two small studies (a test function, and a map problem for the path's ``n_waypoints``;
one algorithm, the smallest budget the study accepts) run once per module; each case
copies a folder and reruns with one setting changed. The cell that setting shapes must
be computed again — the progress line says so, the stored identity holds the new value
and the result shows it (the number of seeds, the budget, the path's or the function's
dimension, other draws) — and an identical rerun must load the cell unchanged.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from uah_jax import study

BASE = dict(seeds=2, evals=150, seed=0, n_waypoints=3, dim=2, shifted=True)  # evals >= 3 SN
ALGOS = ["abc"]


class _Lines:
    """A progress stream that keeps the lines."""

    def __init__(self):
        self.lines = []

    def write(self, s):
        self.lines.extend(line for line in s.splitlines() if line.strip())

    def flush(self):
        pass

    def status(self, problem, algo="abc"):
        """``"loaded"`` or ``"computed"`` for the cell, from its progress lines."""
        mine = [line for line in self.lines if f"] {problem} x {algo}:" in line]
        assert mine, self.lines
        if any(line.endswith("done before, loaded") for line in mine):
            return "loaded"
        assert any("evaluations ..." in line for line in mine), mine
        return "computed"


def _run(problem, out, **settings):
    lines = _Lines()
    res = study.run([problem], ALGOS, out=out, pictures=False, progress=lines,
                    **{**BASE, **settings})
    return res, lines


def _stored_identity(out, problem, algo="abc"):
    return json.loads((out / "cells" / f"{problem}__{algo}.json").read_text())["identity"]


def _first(problem, tmp_path_factory):
    out = tmp_path_factory.mktemp(problem) / "base"
    res, lines = _run(problem, out)
    assert lines.status(problem) == "computed"
    return problem, out, res


@pytest.fixture(scope="module")
def sphere(tmp_path_factory):
    return _first("sphere", tmp_path_factory)


@pytest.fixture(scope="module")
def map1(tmp_path_factory):
    return _first("map1", tmp_path_factory)


def _copy(first, tmp_path):
    out = tmp_path / "again"
    shutil.copytree(first[1], out)
    return out


@pytest.mark.parametrize("which", ["sphere", "map1"])
def test_identical_settings_load_the_cell(request, tmp_path, which):
    first = request.getfixturevalue(which)
    p = first[0]
    out = _copy(first, tmp_path)
    before = (out / "cells" / f"{p}__abc.npz").read_bytes()
    res, lines = _run(p, out)
    assert lines.status(p) == "loaded"
    np.testing.assert_array_equal(res.cells[p]["abc"].arrays["final"],
                                  first[2].cells[p]["abc"].arrays["final"])
    assert res.cells[p]["abc"].summary == first[2].cells[p]["abc"].summary
    assert (out / "cells" / f"{p}__abc.npz").read_bytes() == before


# setting -> (new value, the study whose cell it shapes)
CHANGES = {
    "evals": (200, "sphere"),
    "seed": (1, "sphere"),
    "seeds": (3, "sphere"),
    "n_waypoints": (4, "map1"),
    "dim": (3, "sphere"),
    "shifted": (False, "sphere"),
}


@pytest.mark.parametrize("setting", list(CHANGES))
def test_a_changed_setting_recomputes_the_cell(request, tmp_path, setting):
    value, which = CHANGES[setting]
    first = request.getfixturevalue(which)
    p = first[0]
    out = _copy(first, tmp_path)
    res, lines = _run(p, out, **{setting: value})
    assert lines.status(p) == "computed", setting
    cell = res.cells[p]["abc"]
    assert cell.identity[setting] == value
    assert _stored_identity(out, p)[setting] == value  # the new cell replaced the old
    new_a, old_a = cell.arrays, first[2].cells[p]["abc"].arrays
    if setting == "seeds":
        assert new_a["final"].shape == (3,) and old_a["final"].shape == (2,)
    elif setting == "evals":
        assert np.all(new_a["n_evals"] <= 200) and np.all(new_a["n_evals"] > 150)
        assert np.all(old_a["n_evals"] <= 150)
    elif setting == "n_waypoints":
        assert new_a["best_x"].shape == (2, 8) and old_a["best_x"].shape == (2, 6)
    elif setting == "dim":
        assert new_a["best_x"].shape == (2, 3) and old_a["best_x"].shape == (2, 2)
    else:  # other draws (seed), another optimum (shifted): other best points
        assert not np.array_equal(new_a["best_x"], old_a["best_x"])
    # The cell now stands for this run's settings, every one of them it records.
    now = {**BASE, setting: value}
    ident = _stored_identity(out, p)
    assert {k: ident[k] for k in now if k in ident} == {k: now[k] for k in now if k in ident}
    assert setting in ident
