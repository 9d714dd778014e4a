"""Helpers shared by several test folders (importable from every test file: this folder
is on ``sys.path``, see ``conftest.py``)."""

import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
from jax import lax

from uah_jax.scenario import MotionParams, MotionTable, Scenario, TerrainSpec, Threat

#: A fast gun that keeps its heading (Table 3's factors near 1, 60 km/h mean): drives
#: straight onto a path, for the mission tests.
FAST_GUN = MotionTable(gun=MotionParams(0.98, 0.97, 0.99, 0.45, 0.99, 50.0, 60.0))
#: A small, cheap forecast for the mission tests (16 particles, 40-cell crops) with the
#: paper's slice and width pinned: the derived ones (docs/model.md §11) follow these small
#: worlds' fast threats, and the replanning the tests check was set up for the paper's.
SMALL_FORECAST = dict(particles=16, crop_cells=40, distance_rows=40, dt_h=2.0 / 60.0,
                      sigma=2.0)
#: A fast gun driving north onto the S -> T line of a 60 x 60 km flat map, and a
#: stationary radar: most worlds replan (the step API's and the many-world driver's tests).
CROSS_WITH_RADAR = Scenario(
    name="cross", bounds=(0.0, 60.0, 0.0, 60.0, 0.0, 1000.0), start=(2.0, 30.0, 300.0),
    target=(58.0, 30.0, 300.0), cell_km=1.0, terrain=TerrainSpec(style="flat"),
    motion=FAST_GUN,
    threats=(Threat("gun", 40.0, 16.0, heading_deg=90, speed_kmh=60.0, radius_km=12.0),
             Threat("radar", 20.0, 50.0, speed_kmh=0.0, radius_km=6.0)))


def jittered_line_planner(traces: dict, jitters: int = 48):
    """A cheap planner for mission tests: the best of ``jitters`` random jitters of the
    straight line (0.5 km in y, 5 m in z), ``planner(key, problem) -> PlanOutcome``.
    Each trace adds 1 to ``traces["n"]``, so a test can count compilations."""
    import uah_jax
    from uah_jax.mission import PlanOutcome

    def planner(key, problem):
        traces["n"] += 1
        n = problem.n_waypoints
        line = uah_jax.straight_line(problem)
        scale = jnp.concatenate([jnp.full(n, 0.5), jnp.full(n, 5.0)])
        x = jnp.clip(line[None] + scale[None] * jax.random.normal(key, (jitters, 2 * n)),
                     problem.lower[None], problem.upper[None])
        f = jax.vmap(lambda e: uah_jax.path_cost(problem, e))(x)
        return PlanOutcome(x[jnp.argmin(f)], lax.cummin(f), jnp.int32(1), jnp.int32(jitters))

    return planner


def no_jax():
    """A context that fails on any host-to-device copy, i.e. on any JAX computation on
    NumPy data (the pictures must draw from NumPy alone)."""
    return jax.transfer_guard_host_to_device("disallow")


def run_with_cpu_devices(script: str, n_devices: int = 2, timeout: float = 300) -> dict:
    """Runs ``script`` in a fresh interpreter with ``n_devices`` host CPU devices and
    returns the JSON it prints on a line starting with ``RESULT``."""
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "")
                        + f" --xla_force_host_platform_device_count={n_devices}")
    env["JAX_PLATFORMS"] = "cpu"
    proc = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                          text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT"))
    return json.loads(line[len("RESULT"):])


def check_optimiser_clears_the_zone(scenario, problem, out, max_iter: int) -> None:
    """CTS-ABC plans around the scenario's zone: ``assess`` calls the path clear and a
    success, and it exports without ``force`` (every export check passes). Shared by the
    real-DEM test and its GeoTIFF twin."""
    import numpy as np

    import uah_jax

    res = uah_jax.optim.solve("cts-abc-anchored", jax.random.key(0), uah_jax.path_objective,
                              problem.lower, problem.upper, data=problem, max_iter=max_iter)
    a = jax.jit(uah_jax.assess)(problem, res.best_x)
    assert bool(a.clear), np.asarray(a.closest)
    assert bool(a.success)
    wp = np.asarray(uah_jax.decode(problem, res.best_x))
    uah_jax.export(wp, out / "m.plan", scenario=scenario)
    assert (out / "m.plan").stat().st_size > 0


def check_plan_path_clears_the_zone(scenario, problem, out, max_evals: int) -> None:
    """``plan_path`` clears the scenario's zone, and its result exports as is to a
    ``.waypoints`` whose items are home, the take-off at S (22), then a NAV_WAYPOINT (16)
    per further point among the speed and end items. Shared by the real-DEM test and its
    GeoTIFF twin."""
    import numpy as np

    import uah_jax

    r = uah_jax.plan_path(jax.random.key(1), problem, max_evals=max_evals)
    assert bool(r.assessment.clear), np.asarray(r.assessment.closest)
    assert bool(r.assessment.success)
    uah_jax.export(r, out / "m.waypoints", scenario=scenario)
    lines = (out / "m.waypoints").read_text().splitlines()
    assert lines[0] == "QGC WPL 110"
    commands = [int(line.split("\t")[3]) for line in lines[1:]]
    assert commands[1] == 22
    assert commands[2:].count(16) == len(np.asarray(r.waypoints)) - 1
