"""``uah-jax plan`` through a subprocess: success, each bad input, Ctrl-C mid-flight."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from uah_jax.mission import Mission
from uah_jax.scenario import Scenario, TerrainSpec, Threat

FAST = ["--algo", "cts-abc-anchored", "--particles", "16", "--n-waypoints", "4", "--colony",
        "8", "--max-iter", "8"]


def _scenario(path, size_x=60.0, cell=1.0):
    sc = Scenario(name="tinycli", bounds=(0.0, size_x, 0.0, 60.0, 0.0, 1000.0),
                  start=(2.0, 30.0, 300.0), target=(size_x - 2, 30.0, 300.0), cell_km=cell,
                  terrain=TerrainSpec(style="flat"),
                  threats=(Threat("gun", size_x / 2, 18.0, heading_deg=90, radius_km=8.0),))
    sc.to_json(path)
    return str(path)


def _run(args, timeout=600):
    return subprocess.run([sys.executable, "-m", "uah_jax.cli", "plan", *args],
                          capture_output=True, text=True, timeout=timeout)


def test_plan_writes_record_and_pictures(tmp_path):
    sc = _scenario(tmp_path / "s.json")
    out = tmp_path / "out"
    r = _run([sc, "--out", str(out), "--worlds", "1", *FAST, "--forecast", "particles=12",
              "--forecast", "sigma=1.5"])
    assert r.returncode == 0, r.stderr
    assert "Pre-planning" in r.stdout and "Collision warning point" in r.stdout
    assert "frac exposed" in r.stdout and "static-replan" in r.stdout
    assert "flying: step" in r.stderr
    assert "UserWarning" not in r.stderr  # warnings come as `warning: ...` lines
    m = Mission.load(out)
    assert m.status == "complete" and m.plans
    # --forecast particles= wins over FAST's --particles 16
    assert m.options["forecast_options"]["particles"] == 12
    assert m.options["forecast_options"]["sigma"] == 1.5
    names = sorted(os.listdir(out))
    for suffix in ("mission3d", "replanning", "convergence", "exposure"):
        assert f"tinycli_{suffix}.png" in names
    assert "strategies.json" in names and not [n for n in names if n.startswith(".")]


@pytest.mark.parametrize("case, match", [
    ("missing", "cannot read scenario file"),
    ("invalid", "not valid JSON"),
    ("algo", "unknown algorithm 'nope'"),
    ("strategy", "unknown strategy 'sideways'"),
    ("out", "is an existing file"),
    ("export-format", "cannot tell the export format"),
    ("export-geo", "--export needs a georeferenced scenario"),
    ("truth", "--truth 'psychic'"),
    ("truth-value", "--truth 'pursue=2'"),
])
def test_plan_bad_input_one_line_exit_2(tmp_path, case, match):
    sc = _scenario(tmp_path / "s.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    (tmp_path / "file").write_text("x")
    args = {"missing": [str(tmp_path / "nope.json")], "invalid": [str(bad)],
            "algo": [sc, "--algo", "nope"], "strategy": [sc, "--strategy", "sideways"],
            "out": [sc, "--out", str(tmp_path / "file")],
            "export-format": [sc, "--export", str(tmp_path / "m.gpx")],
            "export-geo": [sc, "--export", str(tmp_path / "m.plan")],
            "truth": [sc, "--truth", "psychic"], "truth-value": [sc, "--truth", "pursue=2"]}[case]
    if case != "out":
        args += ["--out", str(tmp_path / "o")]
    r = _run(args, timeout=120)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("uah-jax: error:") and match in lines[0]
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "o" / "mission.json").exists()


def _cli_with(patch: str, args):
    """``uah-jax plan`` in a subprocess with ``patch`` (Python source) run first: the
    tests use it to slow the flight's steps or to send the signal at a chosen moment, so
    that they do not race the flight (steps take milliseconds)."""
    code = ("import sys, os, signal, time\n" + patch +
            "\nfrom uah_jax.cli import main\nsys.exit(main(sys.argv[1:]))\n")
    return subprocess.Popen([sys.executable, "-c", code, "plan", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def test_ctrl_c_mid_flight_leaves_a_loadable_record(tmp_path):
    # ~150 control steps, each slowed to 0.1 s by the progress line, so the flight is
    # still on when the signal arrives
    sc = _scenario(tmp_path / "s.json", size_x=1000.0, cell=5.0)
    out = tmp_path / "out"
    slow = ("import uah_jax.cli.plan as P\n_p = P._progress\n"
            "P._progress = lambda *a: (_p(*a), time.sleep(0.1))")
    p = _cli_with(slow, [sc, "--out", str(out), *FAST])
    os.set_blocking(p.stderr.fileno(), False)
    seen, t_end = b"", time.time() + 300
    while b"step    3" not in seen and time.time() < t_end and p.poll() is None:
        chunk = p.stderr.read()
        seen += chunk or b""
        time.sleep(0.05)
    assert p.poll() is None, seen.decode()
    p.send_signal(signal.SIGINT)
    out_s, err_s = p.communicate(timeout=120)
    assert p.returncode == 130, (out_s, err_s)
    assert b"Traceback" not in err_s
    m = Mission.load(out)
    assert m.status == "interrupted"
    assert 3 <= len(m.track_t) and m.track_t[-1] < 996.0 / 200.0
    assert len(m.plans) >= 1


def test_ctrl_c_while_the_record_is_finished_still_writes_it(tmp_path):
    """The signal lands after the last step, while the driver computes the exposure (the
    CI once sent it there): the record is still written, marked interrupted."""
    sc = _scenario(tmp_path / "s.json")
    out = tmp_path / "out"
    late = ("import uah_jax.mission.driver as D\n_e = D.exposure_of\n"
            "def late(m, _sent=[]):\n"
            "    if not _sent:\n"
            "        _sent.append(1); os.kill(os.getpid(), signal.SIGINT); time.sleep(0.5)\n"
            "    return _e(m)\n"
            "D.exposure_of = late")
    p = _cli_with(late, [sc, "--out", str(out), *FAST])
    out_s, err_s = p.communicate(timeout=300)
    assert p.returncode == 130, (out_s, err_s)
    assert b"Traceback" not in err_s
    m = Mission.load(out)
    assert m.status == "interrupted" and m.plans
    assert np.isclose(m.track_xyz[-1, 0], 58.0)  # the whole flight was flown and kept
    assert np.isfinite(m.exposure["time_h"])


def test_plan_export_writes_a_qgroundcontrol_plan(tmp_path):
    """``--export FILE.plan`` on a georeferenced scenario writes the flown route."""
    import json

    from uah_jax.geo import Geo

    path = tmp_path / "geo.json"
    sc = Scenario(name="tinygeo", bounds=(0.0, 60.0, 0.0, 60.0, 0.0, 1000.0),
                  start=(2.0, 30.0, 300.0), target=(58.0, 30.0, 300.0), cell_km=1.0,
                  terrain=TerrainSpec(style="flat", geo=Geo.local(47.0, 8.0, at_km=(30, 30))),
                  threats=(Threat("gun", 30.0, 18.0, heading_deg=90, radius_km=8.0),))
    sc.to_json(path)
    plan = tmp_path / "m.plan"
    r = _run([str(path), "--out", str(tmp_path / "out"), "--worlds", "0", "--export",
              str(plan), *FAST])
    assert r.returncode == 0, r.stderr
    data = json.loads(plan.read_text())
    assert data["fileType"] == "Plan"
    items = data["mission"]["items"]
    # takeoff, the speed item at the UAH's speed, the waypoints, and the default end:
    # land at T (MAV_CMD_NAV_TAKEOFF 22, DO_CHANGE_SPEED 178, NAV_WAYPOINT 16, NAV_LAND 21)
    cmds = [i["command"] for i in items]
    assert cmds[:2] == [22, 178] and cmds[-1] == 21 and set(cmds[2:-1]) == {16}
    assert items[1]["params"][1] == pytest.approx(sc.uah.speed_kmh / 3.6)
    lat, lon = items[-1]["params"][4:6]
    assert abs(lat - 47.0) < 0.5 and abs(lon - 8.0) < 0.5  # near the map's centre
