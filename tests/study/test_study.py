"""The many-seed study (``uah_jax.study``, ``uah-jax bench``): files, statistics against
SciPy, resume after a kill, and sharding over forced host devices."""

import csv
import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import numpy as np
import pytest
from scipy import stats as sps

from uah_jax import study

ROOT = Path(__file__).resolve().parents[2]
# 5 seeds (no device count of the sharded test divides it): that test's unsharded runs
# of the registry optimisers then have the tiny study's shapes and options and reuse its
# compiled programs (this file's time is nearly all compilation).
TINY = dict(seeds=5, evals=300, n_waypoints=3, dim=4)
PROBLEMS = ["sphere", "map1"]
ALGOS = ["abc", "cts-abc"]
STAT_COLUMNS = ("problem", "algorithm", "success_rate", "median", "q25", "q75", "iqr", "mean",
                "std", "best", "worst", "converged_median", "evals_median", "grads_median", "n")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    return study.run(PROBLEMS, ALGOS, out=out, progress=None, **TINY)


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_tiny_study_writes_every_file_and_row(tiny):
    out = tiny.out
    for name in ("summary.md", "summary.csv", "pairwise.csv", "results.json", "finals.png",
                 "success.png", "convergence_sphere.png", "convergence_map1.png",
                 "paths_map1.png"):
        assert (out / name).stat().st_size > 0, name
    rows = _rows(out / "summary.csv")
    assert {(r["problem"], r["algorithm"]) for r in rows} == {
        (p, a) for p in PROBLEMS for a in ALGOS}
    for r in rows:
        assert int(r["n"]) == TINY["seeds"]
        assert float(r["evals_median"]) <= TINY["evals"]
        assert (r["success_rate"] != "") == (r["problem"] == "map1")
    md = (out / "summary.md").read_text()
    assert "### sphere" in md and "### map1" in md and "| abc |" in md
    assert "### CTS-ABC against ABC" in md and "| sphere | " in md and "| map1 | " in md
    assert not list(out.rglob("*.tmp")), "temporary files left behind"


def test_statistics_equal_an_independent_scipy_computation(tiny):
    """Median/IQR/mean/std and the Holm-corrected tests recomputed from the saved raw
    finals with NumPy and SciPy directly."""
    cells = Path(tiny.out) / "cells"
    for problem in PROBLEMS:
        finals = {}
        for a in ALGOS:
            stem = f"{problem}__{a}"
            with np.load(cells / f"{stem}.npz") as z:
                finals[a] = z["final"].astype(np.float64)
            s = json.loads((cells / f"{stem}.json").read_text())["summary"]
            x = finals[a]
            q25, q50, q75 = np.percentile(x, [25, 50, 75])
            np.testing.assert_allclose([s["median"], s["iqr"], s["mean"], s["std"], s["best"],
                                        s["worst"]],
                                       [q50, q75 - q25, x.mean(), x.std(ddof=1), x.min(),
                                        x.max()], rtol=1e-12)
        rows = [r for r in _rows(Path(tiny.out) / "pairwise.csv") if r["problem"] == problem]
        assert len(rows) == 1  # two algorithms: one pair, so Holm leaves p unchanged
        r = rows[0]
        mw = sps.mannwhitneyu(finals[r["a"]], finals[r["b"]], alternative="two-sided")
        np.testing.assert_allclose(float(r["mw_p"]), mw.pvalue, rtol=1e-12)
        np.testing.assert_allclose(float(r["mw_p_holm"]), mw.pvalue, rtol=1e-12)
        wx = sps.wilcoxon(finals[r["a"]], finals[r["b"]])
        np.testing.assert_allclose(float(r["wilcoxon_p"]), wx.pvalue, rtol=1e-12)


def test_success_rates_are_the_assessments_of_the_saved_paths(tiny):
    """The success column is ``assess`` of each seed's best path, recomputed here."""
    import jax.numpy as jnp

    import uah_jax

    problem = study.get_problem("map1", n_waypoints=TINY["n_waypoints"]).problem
    # A jit of its own (not the study's ``assess_many``): one program instead of an
    # op-by-op vmap (a small compilation per primitive), the same values.
    assess_each = jax.jit(jax.vmap(uah_jax.assess, in_axes=(None, 0)))
    for a in ALGOS:
        with np.load(Path(tiny.out) / "cells" / f"map1__{a}.npz") as z:
            best_x, success, final = z["best_x"], z["success"], z["final"]
        again = assess_each(problem, jnp.asarray(best_x))
        np.testing.assert_array_equal(np.asarray(again.success), success)
        np.testing.assert_allclose(np.asarray(again.cost), final, rtol=1e-5)


def test_holm_against_a_hand_worked_case():
    p = [0.01, 0.04, 0.03, 0.005, float("nan")]
    # sorted: 0.005 (x4 = 0.02), 0.01 (x3 = 0.03), 0.03 (x2 = 0.06), 0.04 (x1 -> max 0.06)
    np.testing.assert_allclose(study.holm(p)[:4], [0.03, 0.06, 0.06, 0.02])
    assert np.isnan(study.holm(p)[4])


def test_bad_names_raise_naming_them(tmp_path):
    with pytest.raises(ValueError, match=r"unknown algorithm\(s\) \['pso'\]"):
        study.run(["sphere"], ["pso"], out=tmp_path, progress=None, **TINY)
    with pytest.raises(ValueError, match=r"unknown problem 'mapp1'"):
        study.run(["mapp1"], ["abc"], out=tmp_path, progress=None, **TINY)


def test_rerun_skips_finished_cells_and_gives_the_same_tables(tiny, tmp_path):
    again = study.run(PROBLEMS, ALGOS, out=tiny.out, progress=None, pictures=False, **TINY)
    for p in PROBLEMS:
        for a in ALGOS:
            np.testing.assert_array_equal(again.cells[p][a].arrays["final"],
                                          tiny.cells[p][a].arrays["final"])
            assert again.cells[p][a].summary == tiny.cells[p][a].summary


RESUME = textwrap.dedent("""
    import sys
    from uah_jax import study
    study.run({problems!r}, {algos!r}, out=sys.argv[1], pictures=False, **{tiny!r})
""")


def test_killed_run_resumes_to_the_same_tables(tiny, tmp_path):
    """Kill the study right after its first cell; the rerun loads that cell, computes
    the rest, and its statistics equal the uninterrupted run's; nothing half-written."""
    out = tmp_path / "killed"
    code = RESUME.format(problems=PROBLEMS, algos=ALGOS, tiny=TINY)
    proc = subprocess.Popen([sys.executable, "-c", code, str(out)], stderr=subprocess.PIPE,
                            text=True, cwd=ROOT)
    try:
        for line in proc.stderr:
            if line.startswith("[1/") and "median" in line:
                break
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=60)
    assert (out / "cells" / "sphere__abc.json").exists()
    assert not (out / "summary.csv").exists()
    assert not list(out.rglob("*.tmp"))
    lines = []

    class Capture:
        def write(self, s):
            lines.append(s)

        def flush(self):
            pass

    study.run(PROBLEMS, ALGOS, out=out, pictures=False, progress=Capture(), **TINY)
    assert any("sphere x abc: done before, loaded" in s for s in lines)
    got = {(r["problem"], r["algorithm"]): r for r in _rows(out / "summary.csv")}
    want = {(r["problem"], r["algorithm"]): r for r in _rows(tiny.out / "summary.csv")}
    assert got.keys() == want.keys()
    for k in want:
        assert {c: got[k][c] for c in STAT_COLUMNS} == {c: want[k][c] for c in STAT_COLUMNS}
    assert not list(out.rglob("*.tmp"))


SHARDED = textwrap.dedent("""
    import json, sys
    import jax
    from uah_jax import study
    out = {}
    for algo, name, sizes, seed, n, evals in json.loads(sys.argv[1]):
        keys = jax.random.split(jax.random.key(seed), n)
        b = study.run_algorithm(algo, study.get_problem(name, **sizes), keys, evals,
                                devices="all")
        out[algo] = [b.final.tolist(), b.curve.tolist()]
    print(json.dumps(dict(n=len(jax.devices()), out=out)))
""")


def _sharded_cases():
    """(algorithm, problem, sizes, seed, seeds, evals) of the sharded test. The registry
    optimisers go through ``optim.solve_many``'s split (5 seeds: no device count divides
    it), the planner and the evosax peers through ``optim.map_seeds``. The registry
    entries are the tiny study's two (ABC and a CTS-ABC reading, one split for all) at its
    budget, so their unsharded programs are the ones it compiled."""
    cases = [(a, "rastrigin", dict(dim=TINY["dim"]), 0, TINY["seeds"], TINY["evals"])
             for a in ALGOS]
    cases.append(("planner", "map1", {}, 1, 3, 600))
    from uah_jax.study.algorithms import available

    if available("evosax-de", study.get_problem("rastrigin", dim=TINY["dim"])) is None:
        cases.append(("evosax-de", "rastrigin", dict(dim=TINY["dim"]), 1, 5, 400))
    return cases


@pytest.mark.parametrize("n_devices", [2, pytest.param(4, marks=pytest.mark.slow)])
def test_sharded_over_forced_host_devices_agrees(n_devices, tmp_path):
    """Each algorithm split over forced host devices (``devices="all"``, in a process
    started with them) gives the unsharded batch's finals and curves. The unsharded side
    runs here, on this process's one device, while that process compiles its sharded
    programs: the two compilations overlap, and the registry optimisers' unsharded runs
    (rastrigin and the tiny study's sphere are one program, the function's index being
    data) reuse the programs the tiny study compiled when it ran in this process."""
    cases = _sharded_cases()
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={n_devices}")
    with open(tmp_path / "stdout", "w") as out, open(tmp_path / "stderr", "w") as err:
        proc = subprocess.Popen([sys.executable, "-c", SHARDED, json.dumps(cases)], stdout=out,
                                stderr=err, env=env, cwd=ROOT)
        try:
            want = {}
            for algo, name, sizes, seed, n, evals in cases:
                keys = jax.random.split(jax.random.key(seed), n)
                want[algo] = study.run_algorithm(algo, study.get_problem(name, **sizes), keys,
                                                 evals)
            rc = proc.wait(timeout=600)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert rc == 0, (tmp_path / "stderr").read_text()[-2000:]
    data = json.loads((tmp_path / "stdout").read_text().strip().splitlines()[-1])
    assert data["n"] == n_devices
    assert set(data["out"]) == set(want)
    for algo, (fb, cb) in data["out"].items():
        np.testing.assert_allclose(fb, want[algo].final, rtol=1e-5, atol=1e-5, err_msg=algo)
        np.testing.assert_allclose(cb, want[algo].curve, rtol=1e-5, atol=1e-5, err_msg=algo)


def test_cli_bench_user_errors_are_one_line(tmp_path, capsys):
    """The first case through the installed command in a process of its own (nothing
    else on stderr, no traceback, exit status 2); the others, which need no fresh process,
    through ``uah_jax.cli.main`` here (what ``python -m uah_jax.cli`` runs: its return
    value is the exit status, and an uncaught exception would fail the test)."""
    from uah_jax import cli

    cases = ((["--algos", "pso"], "unknown algorithm"),
             (["--problems", "nope"], "unknown problem 'nope'"),
             (["--seeds", "0"], "--seeds must be >= 1"),
             (["--problems", str(tmp_path / "x.json")], "not found"))
    for i, (args, needle) in enumerate(cases):
        argv = ["bench", *args, "--out", str(tmp_path / "o")]
        if i == 0:
            res = subprocess.run([sys.executable, "-m", "uah_jax.cli", *argv],
                                 capture_output=True, text=True, cwd=ROOT, timeout=120)
            rc, err = res.returncode, res.stderr
        else:
            rc = cli.main(argv)
            err = capsys.readouterr().err
        assert rc == 2, err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("uah-jax: error:"), err
        assert needle in lines[0]
    assert not (tmp_path / "o").exists()


def test_cells_of_a_problem_share_one_compiled_assessment(tiny):
    from uah_jax.plan import _assess

    before = _assess._assess_many._cache_size()
    assert before >= 1  # the tiny study's map1 cells were assessed
    again = study.run(["map1"], ALGOS, out=None, progress=None, pictures=False, **TINY)
    assert set(again.cells["map1"]) == set(ALGOS)
    assert _assess._assess_many._cache_size() == before  # no new program per cell


AUTO = textwrap.dedent("""
    import json, os
    import jax
    from uah_jax.cli.bench import _auto_devices
    got = _auto_devices()
    print(json.dumps(dict(got=got, n=len(jax.devices()), cores=len(os.sched_getaffinity(0)))))
""")


@pytest.mark.parametrize("flags", ["", "--xla_force_host_platform_device_count=3"])
def test_bench_auto_devices_gives_one_cpu_device_per_core_unless_told(flags):
    env = dict(os.environ, XLA_FLAGS=flags, JAX_PLATFORMS="cpu")
    res = subprocess.run([sys.executable, "-c", AUTO], capture_output=True, text=True,
                         env=env, cwd=ROOT, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    d = json.loads(res.stdout.strip().splitlines()[-1])
    want = 3 if flags else d["cores"]
    assert d["n"] == want
    assert d["got"] == ("all" if want > 1 else None)


def test_claim_table_reads_the_holm_verdicts_against_abc():
    """A hand-made result: better / worse / tie at 5 % after Holm, and a missing pair."""
    from types import SimpleNamespace

    from uah_jax.study.report import claim_table

    def cell(median):
        return SimpleNamespace(summary=dict(median=median))

    def pair(b, q, better):
        return dict(a="abc", b=b, mw_p_holm=q, better=better)

    res = SimpleNamespace(
        cells={"f": {"abc": cell(10.0), "cts-abc": cell(20.0), "cts-abc-anchored": cell(5.0)},
               "g": {"abc": cell(1.0), "cts-abc": cell(1.5)},
               "h": {"cts-abc": cell(1.0)}},  # no abc: no row
        pairwise={"f": [pair("cts-abc", 1e-3, "abc"), pair("cts-abc-anchored", 0.01,
                                                             "cts-abc-anchored")],
                  "g": [pair("cts-abc", 0.2, "abc")]})
    rows = [r for r in claim_table(res).splitlines() if r.startswith("| f") or
            r.startswith("| g") or r.startswith("| h")]
    assert rows == ["| f | 10 | 20 | 5 | worse (p = 0.001) | **better** (p = 0.01) |",
                    "| g | 1 | 1.5 | – | tie (p = 0.2) | – |"]
    assert claim_table(SimpleNamespace(cells={"h": {"abc": cell(1.0)}}, pairwise={})) == ""
