"""Forecast and forecast-field benchmarks (issue 3): prints a table, writes JSON.

    python benchmarks/bench_forecast.py            # full run (~3-4 min on 2 cores)
    python benchmarks/bench_forecast.py --quick    # a smoke run (~1 min)

Measures, on whatever CPU runs it (medians of several runs, after compilation):

* forecast wall time and compile time for Map 1 and Map 2 at the defaults, and the
  split into simulate / histogram / diffuse / zones / distance (+ pack), each stage
  jitted on its own (so the stages sum to a bit more than the fused program);
* peak memory (``ru_maxrss``) and the bytes of the forecast's arrays;
* scaling in particles (128 … 4096) and in grid size (101 … 401 nodes a side, Map 2
  with 4, 2 and 1 km cells);
* path-cost throughput on Map 2 (n = 20, default ``segment_samples=4``, batches of 5000
  paths near the S→T line, ``jit(vmap(path_cost))``) with the static field, the
  forecast's exact ``GridField`` (float16 and float32 tables) and the approximate
  ``DiscField`` (with its distance error against the grid field).

Results go to ``benchmarks/results/bench_forecast.json``.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

import uah_jax
from uah_jax.study.timing import machine, write_json
from uah_jax.study.timing import timed as _timed
from uah_jax.threats.diffusion import diffuse
from uah_jax.threats.forecast import stages
from uah_jax.threats.forecast.inputs import forecast_inputs
from uah_jax.threats.zones import no_fly_zones

RESULTS = os.path.join(os.path.dirname(__file__), "results", "bench_forecast.json")


def timed(fn, *args, reps=5):
    """(compile+first run s, median run s) of ``fn(*args)`` (blocking), with the shared
    :func:`uah_jax.study.timing.timed`."""
    t = _timed(fn, *args, repeats=reps, warmup=1)
    return t.first, t.median


def forecast_timing(scenario, reps, **options):
    keys = iter(jax.random.split(jax.random.key(0), 100))
    t = time.perf_counter()
    fc = jax.block_until_ready(uah_jax.forecast(next(keys), scenario, **options))
    first = time.perf_counter() - t
    runs = []
    for _ in range(reps):
        t = time.perf_counter()
        fc = jax.block_until_ready(uah_jax.forecast(next(keys), scenario, **options))
        runs.append(time.perf_counter() - t)
    return first, statistics.median(runs), fc


def stage_split(scenario, reps, **options):
    """Each pipeline stage jitted on its own, on the real data of the previous one."""
    inp = forecast_inputs(scenario, **options)
    cfg, n_slices, active = inp.options.config, inp.n_slices, inp.active
    kernel = inp.kernel if inp.kernel.ndim == 2 else inp.kernel[-1]  # the last slice's
    terrain = scenario.terrain_model()
    h, w = terrain.heights.shape
    crop = min(cfg.crop_cells, h, w)
    rows = min(cfg.distance_rows, crop)
    reach = (kernel.shape[0] - 1) // 2
    out = {}

    sim = jax.jit(lambda k: stages.simulate(k, inp.init, inp.step_params, terrain, 0.0,
                                            n_slices, cfg.particles))
    c, r = timed(sim, jax.random.key(0), reps=reps)
    out["simulate"] = (c, r)
    tracks = sim(jax.random.key(0))

    def hist(tr):
        row, col, origin, fits = stages.crop_origins(tr, terrain, crop, reach)
        return stages.occupancy_crops(row, col, origin, active, crop), origin

    hist_j = jax.jit(hist)
    out["histogram"] = timed(hist_j, tracks, reps=reps)
    occ, origin = hist_j(tracks)
    dif = jax.jit(lambda o: diffuse(o, kernel, normalize=cfg.normalize_kernel))
    out["diffuse"] = timed(dif, occ, reps=reps)
    prob = dif(occ)
    coverage = inp.options.params.coverage
    zon = jax.jit(lambda p: no_fly_zones(p, coverage, batch_size=p.shape[0] * p.shape[1])[0])
    out["zones"] = timed(zon, prob, reps=reps)
    zones = zon(prob)
    k, s = zones.shape[:2]

    # The table as the forecast builds it: the keys and the decoding as two programs.
    out["distance+pack"] = timed(
        lambda z, o: stages.table_stage(z, o, terrain, rows=rows, field_dtype="float32")[0],
        zones, origin, reps=reps)
    return out, n_slices


def cost_throughput(scenario, field, batch, reps):
    pb = uah_jax.make_problem(scenario, field=field)
    n = pb.n_waypoints
    rng = np.random.default_rng(0)
    y_line = np.linspace(scenario.start[1], scenario.target[1], n + 2)[1:-1]
    ys = y_line[None] + rng.normal(0, 20.0, (batch, 1)) + rng.normal(0, 5.0, (batch, n))
    zs = rng.uniform(300, 900, (batch, n))
    es = jnp.asarray(np.concatenate([ys, zs], axis=1), jnp.float32)
    f = jax.jit(jax.vmap(uah_jax.path_cost, in_axes=(None, 0)))
    first, run = timed(f, pb, es, reps=reps)
    return first, batch / run / 1e6


def disc_error(scenario, fc, disc, n=20000):
    """|d_disc - d_grid| (km) at random points and times of the horizon."""
    rng = np.random.default_rng(0)
    x0, x1, y0, y1 = scenario.bounds[:4]
    x = jnp.asarray(rng.uniform(x0, x1, n), jnp.float32)
    y = jnp.asarray(rng.uniform(y0, y1, n), jnp.float32)
    t = jnp.asarray(rng.uniform(float(fc.times[0]), float(fc.times[-1]), n), jnp.float32)
    dg = np.sqrt(np.asarray(fc.field().sample(x, y, t)[0]))
    dd = np.sqrt(np.asarray(disc.sample(x, y, t)[0]))
    e = np.abs(dg - dd)
    return {"max_abs_err_km": float(e.max()), "mean_abs_err_km": float(e.mean())}


def nbytes(tree):
    return int(sum(np.asarray(x).nbytes for x in jax.tree.leaves(tree)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions and sizes")
    args = ap.parse_args(argv)
    reps = 3 if args.quick else 7
    res = {"machine": machine(), "quick": args.quick}

    print("== forecast at the defaults (512 particles, 2 min slices, 1.5 x flight) ==")
    res["forecast"] = {}
    fcs = {}
    for name in ("map1", "map2"):
        sc = uah_jax.scenarios.get(name)
        first, run, fc = forecast_timing(sc, reps)
        fcs[name] = (sc, fc)
        split, n_slices = stage_split(sc, reps)
        k = len(sc.threats)
        row = {"wall_s": run, "compile_plus_first_s": first, "threats": k,
               "slices": n_slices, "grid": list(sc.grid_shape),
               "stages_s": {s: v[1] for s, v in split.items()},
               "stage_compile_s": {s: v[0] for s, v in split.items()},
               "bytes": {"table_f32": int(fc.table.nbytes), "all_stored": nbytes(fc)},
               "fits": bool(np.all(np.asarray(fc.fits))),
               "exact": bool(np.all(np.asarray(fc.exact)))}
        res["forecast"][name] = row
        stages = "  ".join(f"{s} {v[1] * 1e3:.0f}" for s, v in split.items())
        print(f"{name}: K={k} S={n_slices} grid={sc.grid_shape}  wall {run:.3f} s "
              f"(compile+first {first:.1f} s)  stages ms: {stages}  "
              f"table {fc.table.nbytes / 2**20:.0f} MiB")

    print("\n== scaling in particles (Map 2) ==")
    sc2 = uah_jax.scenarios.map2()
    parts = (128, 512, 2048) if args.quick else (128, 256, 512, 1024, 2048, 4096)
    res["particles"] = {}
    for p in parts:
        first, run, _ = forecast_timing(sc2, max(2, reps // 2), particles=p)
        res["particles"][p] = {"wall_s": run, "compile_plus_first_s": first}
        print(f"particles {p:5d}: {run:.3f} s")

    print("\n== scaling in grid size (Map 2 with 4 / 2 / 1 km cells) ==")
    res["grid"] = {}
    cells = (4.0, 2.0) if args.quick else (4.0, 2.0, 1.0)
    for cell in cells:
        sc = sc2.replace(cell_km=cell)
        # On the terrain's own grid (the derived default would coarsen 401 nodes to 201);
        # crops and distance rows follow the cell (uah_jax.defaults_for).
        opts = {"grid_cell_km": cell}
        first, run, fc = forecast_timing(sc, max(2, reps // 2), **opts)
        res["grid"][sc.grid_shape[0]] = {"wall_s": run, "compile_plus_first_s": first,
                                         "cell_km": cell, "slices": int(fc.times.shape[0]),
                                         "options": opts,
                                         "fits": bool(np.all(np.asarray(fc.fits))),
                                         "exact": bool(np.all(np.asarray(fc.exact)))}
        print(f"grid {sc.grid_shape[0]:3d}^2 (cell {cell} km): {run:.3f} s")

    print("\n== path-cost throughput, Map 2, n = 20, segment_samples = 4 ==")
    batch = 2000 if args.quick else 5000
    sc, fc = fcs["map2"]
    res["cost"] = {"batch": batch}
    fc16 = uah_jax.forecast(jax.random.key(0), sc, field_dtype="float16")
    fc32 = uah_jax.forecast(jax.random.key(0), sc)  # same key: same zones
    for nm, fld in (("static", uah_jax.static_field(sc)), ("forecast_f32", fc.field()),
                    ("forecast_f16", fc16.field())):
        first, meps = cost_throughput(sc, fld, batch, reps)
        res["cost"][nm] = {"M_evals_per_s": meps, "compile_plus_first_s": first}
        print(f"{nm:14s}: {meps:.3f} M paths/s  (compile+first {first:.1f} s)")
    t = time.perf_counter()
    disc = fc.disc_field()
    fit_s = time.perf_counter() - t
    first, meps = cost_throughput(sc, disc, batch, reps)
    err = disc_error(sc, fc, disc)
    res["cost"]["disc"] = {"M_evals_per_s": meps, "compile_plus_first_s": first,
                           "fit_s": fit_s, "fit_error_km": float(disc.fit_error_km), **err}
    print(f"{'disc (approx.)':14s}: {meps:.3f} M paths/s  (fit {fit_s * 1e3:.0f} ms; |d_disc - "
          f"d_grid| max {err['max_abs_err_km']:.2f} km, mean {err['mean_abs_err_km']:.2f} km)")
    # f16 table against the float32 one (the cost's rounding).
    rng = np.random.default_rng(1)
    pts = [jnp.asarray(rng.uniform(0, 400, 20000), jnp.float32) for _ in range(2)]
    tt = jnp.asarray(rng.uniform(0, float(fc.times[-1]), 20000), jnp.float32)
    d16 = np.sqrt(np.asarray(fc16.field().sample(pts[0], pts[1], tt)[0]))
    d32 = np.sqrt(np.asarray(fc32.field().sample(pts[0], pts[1], tt)[0]))
    res["cost"]["f16_vs_f32_max_abs_err_km"] = float(np.max(np.abs(d16 - d32)))
    res["cost"]["f16_vs_f32_max_rel_err"] = float(np.max(np.abs(d16 - d32) / np.maximum(d32, 1)))
    c = res["cost"]
    print(f"float16 table vs float32: max |d16 - d32| {c['f16_vs_f32_max_abs_err_km']:.3f} km, "
          f"max relative {c['f16_vs_f32_max_rel_err']:.1e}")

    res["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\npeak RSS {res['peak_rss_mib']:.0f} MiB")
    write_json(RESULTS, res)
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
