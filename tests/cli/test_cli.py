"""The command line: `uah-jax show` and `uah-jax forecast`, their output and user errors.

User errors run through real processes: exit status 2, one line ``uah-jax: error: ...``
on stderr naming the problem, no traceback, no picture left. The first case runs as
``python -m uah_jax.cli`` in a process of its own; the others in one more process, one
after the other, each through :func:`uah_jax.cli.main` (what ``python -m uah_jax.cli``
runs, its return value the exit status) with its own working folder and its own stdout
and stderr file descriptors, so every line the process writes, JAX's and C code's
included, is read, and an uncaught exception prints its traceback there as it would
(two processes instead of twelve: each one spends seconds importing JAX).
"""

import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import uah_jax
from uah_jax import cli


def _bad_field_json(tmp):
    d = uah_jax.scenarios.map2().to_dict()
    d["threats"][0]["kind"] = "tank"
    path = tmp / "bad_field.json"
    path.write_text(json.dumps(d))
    return str(path)


def _no_threats_json(tmp):
    path = tmp / "empty.json"
    uah_jax.scenarios.map1().replace(threats=()).to_json(path)
    return str(path)


# name -> (argv builder, substrings the error line must contain)
_ERRORS = {
    "missing file": (lambda t: ["show", str(t / "nope.json")], ["nope.json", "No such file"]),
    "unreadable file": (lambda t: ["show", str(_mkdir(t / "folder.json"))],
                        ["folder.json", "cannot read"]),
    "invalid json": (lambda t: ["show", _write(t / "bad.json", "{not json")],
                     ["bad.json", "not valid JSON"]),
    "invalid field": (lambda t: ["show", _bad_field_json(t)], ["bad_field.json", "kind", "tank"]),
    "unknown name": (lambda t: ["show", "map9"], ["unknown scenario 'map9'", "map1"]),
    "n zero": (lambda t: ["show", "map1", "--n", "0"], ["--n", "0"]),
    "particles zero": (lambda t: ["forecast", "map1", "--particles", "0"], ["--particles"]),
    "negative horizon": (lambda t: ["forecast", "map1", "--horizon", "-1"], ["--horizon", "-1"]),
    "no threats": (lambda t: ["forecast", _no_threats_json(t)], ["no threats"]),
    "out is a file": (lambda t: ["show", "map1", "--n", "5", "--out",
                                 _write(t / "afile", "x")], ["afile", "not a folder"]),
    "out not writable": (lambda t: ["show", "map1", "--n", "5", "--out",
                                    os.path.join(_write(t / "blocker", "x"), "sub")],
                         ["blocker", "output folder"]),
    "forecast out not writable": (lambda t: ["forecast", "map1", "--particles", "32",
                                             "--horizon", "0.2", "--out",
                                             os.path.join(_write(t / "blocker", "x"), "sub")],
                                  ["blocker", "output folder"]),
}


def _mkdir(path):
    path.mkdir()
    return path


def _write(path, text):
    path.write_text(text)
    return str(path)


# Runs each case ``[argv, cwd, log]`` of ``sys.argv[1]`` (JSON) as ``python -m uah_jax.cli
# ARGV`` would, in ``cwd``, with fds 1 and 2 on ``log.out`` and ``log.err``; prints the
# exit statuses (JSON) at the end.
_CASES = textwrap.dedent("""
    import json, os, sys, traceback
    from uah_jax import cli
    statuses = []
    for argv, cwd, log in json.loads(sys.argv[1]):
        os.chdir(cwd)
        sys.stdout.flush(); sys.stderr.flush()
        saved = os.dup(1), os.dup(2)
        with open(log + ".out", "w") as out, open(log + ".err", "w") as err:
            os.dup2(out.fileno(), 1); os.dup2(err.fileno(), 2)
            try:
                status = cli.main(argv)
            except SystemExit as e:
                status = e.code
            except BaseException:
                traceback.print_exc(); status = 1
            sys.stdout.flush(); sys.stderr.flush()
            os.dup2(saved[0], 1); os.dup2(saved[1], 2)
        os.close(saved[0]); os.close(saved[1])
        statuses.append(status)
    print(json.dumps(statuses))
""")


def _start(code_args, cwd, log):
    """``python code_args...`` in ``cwd``, stdout and stderr to ``log.out``/``log.err``."""
    with open(f"{log}.out", "w") as out, open(f"{log}.err", "w") as err:
        return subprocess.Popen([sys.executable, *code_args], cwd=cwd, stdout=out, stderr=err)


def _result(argv, status, log) -> subprocess.CompletedProcess:
    """What ``subprocess.run(argv, capture_output=True, text=True)`` would have returned."""
    return subprocess.CompletedProcess(argv, status, Path(f"{log}.out").read_text(),
                                       Path(f"{log}.err").read_text())


@pytest.fixture(scope="module")
def error_runs(tmp_path_factory):
    """Runs every error case once: the first in ``python -m uah_jax.cli``, the rest in one
    other process (see the module docstring), both processes at once."""
    logs = tmp_path_factory.mktemp("logs")
    jobs = {}
    for i, (name, (argv_of, _)) in enumerate(_ERRORS.items()):
        case = tmp_path_factory.mktemp(name.replace(" ", "_"))
        argv = argv_of(case)
        if "--out" not in argv:
            argv += ["--out", str(case / "out")]
        jobs[name] = (case, argv, str(logs / f"case{i}"))
    (first, (case0, argv0, log0)), *rest = jobs.items()
    alone = _start(["-m", "uah_jax.cli", *argv0], case0, log0)
    cases = [[argv, str(case), log] for case, argv, log in (job for _, job in rest)]
    shared = _start(["-c", _CASES, json.dumps(cases)], logs, logs / "shared")
    try:
        runs = {first: (case0, _result(argv0, alone.wait(timeout=300), log0))}
        done = _result(cases, shared.wait(timeout=300), logs / "shared")
    finally:
        for proc in (alone, shared):
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert done.returncode == 0, done.stderr[-2000:]
    statuses = json.loads(done.stdout.strip().splitlines()[-1])
    assert len(statuses) == len(rest)
    for (name, (case, argv, log)), status in zip(rest, statuses):
        runs[name] = (case, _result(argv, status, log))
    return runs


@pytest.mark.parametrize("name", list(_ERRORS))
def test_user_error_is_one_line_exit_2(error_runs, name):
    case, r = error_runs[name]
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert "Traceback" not in r.stderr
    lines = r.stderr.splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("uah-jax: error: ")
    for needle in _ERRORS[name][1]:
        assert needle in lines[0]
    assert not list(case.rglob("*.png"))
    assert not [p for p in case.rglob("*") if p.name.startswith(".") and p.is_file()]


def test_argparse_usage_errors_still_exit_2(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["show", "map1", "--n", "abc"])
    assert e.value.code == 2
    assert "invalid int value" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        cli.main([])
    assert e.value.code == 2


def test_console_script_entry_point():
    from importlib.metadata import entry_points

    (ep,) = [e for e in entry_points(group="console_scripts") if e.name == "uah-jax"]
    assert ep.value == "uah_jax.cli:main" and ep.load() is cli.main
    assert [c.__name__ for c in cli.COMMANDS] == [
        "uah_jax.cli.scenario", "uah_jax.cli.show", "uah_jax.cli.forecast", "uah_jax.cli.plan",
        "uah_jax.cli.bench", "uah_jax.cli.export"]


def test_show_map1_prints_the_library_cost_and_writes_png(tmp_path, capsys):
    out_dir = tmp_path / "out"  # created by the command
    assert cli.main(["show", "map1", "--out", str(out_dir), "--n", "5"]) == 0
    out = capsys.readouterr().out
    problem = uah_jax.make_problem(uah_jax.scenarios.map1(), n_waypoints=5)
    E = uah_jax.straight_line(problem)
    terms = uah_jax.cost_terms(problem, E)
    printed = {m.group(1).strip(): [float(v) for v in m.group(2).split()]
               for m in re.finditer(r"^([a-z][a-z0-9 ()]+?)\s{2,}([-\d. ]+)$", out, re.M)}
    w = [float(v) for v in problem.weights]
    for row, value, weight in [("f1 length (km)", terms.f1, w[0]), ("f2 threat", terms.f2, w[1]),
                               ("f3 altitude (m)", terms.f3, w[2]),
                               ("g1 yaw penalty", terms.g1, 1.0),
                               ("g2 pitch penalty", terms.g2, 1.0),
                               ("g3 collision penalty", terms.g3, 1.0)]:
        assert printed[row] == pytest.approx([float(value), weight, weight * float(value)],
                                             abs=0.006), row
    total = float(re.search(r"^total J \(eq\. 19\)\s+([-\d.]+)$", out, re.M).group(1))
    assert total == round(float(uah_jax.path_cost(problem, E)), 2)
    assert "n = 5 waypoints" in out
    png = out_dir / "map1_show.png"
    assert f"wrote {png}" in out
    with open(png, "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in out_dir.iterdir()) == ["map1_show.png"]  # no temp files


def test_show_from_json(tmp_path, capsys):
    path = tmp_path / "m2.json"
    uah_jax.scenarios.map2().to_json(path)
    # --n 5, as in the map1 test above: the cost's and the assessment's operations then
    # have their shapes and are already compiled (the printed scenario does not depend on n)
    assert cli.main(["show", str(path), "--out", str(tmp_path), "--n", "5"]) == 0
    assert "scenario map2: 6 threats" in capsys.readouterr().out
    assert os.path.exists(tmp_path / "map2_show.png")


def test_forecast_runs_once_and_writes_three_pngs(tmp_path, capsys, monkeypatch):
    calls = []
    from uah_jax.threats.forecast import api as forecast_api

    real = forecast_api.forecast
    monkeypatch.setattr(forecast_api, "forecast",
                        lambda *a, **k: calls.append(k) or real(*a, **k))
    assert cli.main(["forecast", "map1", "--out", str(tmp_path), "--particles", "32",
                     "--horizon", "0.2"]) == 0
    assert len(calls) == 1 and calls[0]["particles"] == 32 and calls[0]["horizon_h"] == 0.2
    out = capsys.readouterr().out
    assert len(re.findall(r"^forecast: [\d.]+ s \(compilation included\)$", out, re.M)) == 1
    assert "scenario map1: 4 threats" in out
    assert "wrote" in out and "map1_zones.png" in out
    for k, kind in enumerate(("radar", "missile", "gun", "missile")):
        assert re.search(rf"^{k + 1}: {kind}\s+\d+\s+\d+\s+[\d.]+$", out, re.M)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["map1_diffusion.png", "map1_tracks.png", "map1_zones.png"]


def test_show_reports_every_no_fly_zone_after_the_threats(tmp_path, capsys):
    """The assessment's closest approaches run over threats then zones; ``show`` prints
    both (it used to stop at the threats). The straight line crosses the square zone."""
    from uah_jax.scenario import NoFlyZone, Scenario, TerrainSpec, Threat

    square = ((40.0, 30.0), (60.0, 30.0), (60.0, 70.0), (40.0, 70.0), (40.0, 30.0))
    sc = Scenario("zoned", bounds=(0, 100, 0, 100, 0, 1000), start=(5, 50, 100),
                  target=(95, 50, 100), cell_km=2.0, terrain=TerrainSpec(style="flat"),
                  threats=(Threat("radar", 50.0, 95.0, radius_km=10.0),),
                  zones=(NoFlyZone(polygons=((square,),), name="blk", margin_km=2.0),))
    path = tmp_path / "zoned.json"
    sc.to_json(path)
    assert cli.main(["show", str(path), "--out", str(tmp_path / "o"), "--n", "5"]) == 0
    out = capsys.readouterr().out
    threat = re.search(r"radar\s+at \(50, 95\) km: closest approach \+([\d.]+) km", out)
    assert threat and float(threat.group(1)) == pytest.approx(45.0 - 10.0, abs=0.6)
    zone = re.search(r"zone blk\s+\(gun\): closest approach (-[\d.]+) km from its margin, "
                     r"(\d+) points inside", out)
    assert zone, out
    assert float(zone.group(1)) == pytest.approx(-2.0, abs=1e-3)  # inside: d_b = 0, minus R
    assert int(zone.group(2)) > 0


def test_forecast_command_rejects_a_bad_option_in_one_line(capsys):
    assert cli.main(["forecast", "map1", "--particles", "0"]) == 2
    assert "particles" in capsys.readouterr().err
