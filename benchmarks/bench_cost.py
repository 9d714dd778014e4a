"""Exact path-cost throughput with static threat fields (issue: foundation), and with an
exact forecast field, with and without its column form (``Problem.columns``).

For Map 1 and Map 2 (n = 20, default segment sampling) measures evaluations per second of
``uah_jax.path_cost``: one jitted call, ``vmap`` over 50 paths, ``vmap`` over 100 × 50
paths; the compile time; XLA's cost analysis per evaluation (flops, transcendentals,
bytes); and the same computation as a straightforward NumPy loop over paths (each path
vectorised over its points), in the same run. Then, for the study's ``map1-forecast`` and
``map2-forecast`` problems (the exact forecast field of ``forecast(key(0), scenario)``),
the cost of 2000 paths with the column form (the default) and without
(``make_problem(columns=False)``: four-corner table reads), alternating in one run, and
their largest difference. Prints tables, writes JSON.

    python benchmarks/bench_cost.py [--repeats 7] [--quick] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

import uah_jax
from uah_jax.study.timing import machine, timed, write_json


def _time(fn, repeats, min_time=0.2):
    """Median seconds per call over ``repeats`` rounds of >= ``min_time`` each."""
    t = timed(fn, repeats=repeats, warmup=1, min_time=min_time)
    return t.median, t.runs


def numpy_cost(scenario, problem, E):
    """Straightforward NumPy version of path_cost for one path (vectorised over points)."""
    n, m = problem.n_waypoints, problem.segment_samples
    c, u = scenario.cost, scenario.uah
    S, T = np.asarray(problem.start, np.float64), np.asarray(problem.target, np.float64)
    xs = np.asarray(problem.xs, np.float64)
    wp = np.vstack([S, np.stack([xs, E[:n], E[n:]], 1), T])
    d = np.diff(wp, axis=0)
    seg = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2 + (d[:, 2] / 1e3) ** 2)
    f1 = seg.sum()
    fr = np.arange(1, m + 1) / (m + 1)
    pts = np.vstack([wp[1:-1], (wp[:-1, None] + fr[None, :, None] * d[:, None]).reshape(-1, 3)])
    w = np.concatenate([np.ones(n), np.full((n + 1) * m, 1.0 / m)])
    h = np.asarray(scenario.heights(), np.float64)
    cell = scenario.cell_km
    uu = np.clip(pts[:, 0] / cell, 0, h.shape[1] - 1)
    vv = np.clip(pts[:, 1] / cell, 0, h.shape[0] - 1)
    j = np.minimum(np.floor(uu).astype(int), h.shape[1] - 2)
    i = np.minimum(np.floor(vv).astype(int), h.shape[0] - 2)
    a, b = uu - j, vv - i
    ht = ((1 - a) * (1 - b) * h[i, j] + a * (1 - b) * h[i, j + 1] + (1 - a) * b * h[i + 1, j]
          + a * b * h[i + 1, j + 1])
    z = pts[:, 2]
    f3 = np.where(z[:n] - ht[:n] - u.h_safe <= u.h_con, u.h_con, z[:n] - ht[:n]).sum()
    g3 = c.lambda_collision * (w * (z < ht + u.h_safe)).sum()
    fld = problem.field
    txy, th = np.asarray(fld.xy, np.float64), np.asarray(fld.height, np.float64)
    R, kind = np.asarray(fld.radius, np.float64), np.asarray(fld.kind)
    cv = np.array([c.cv_radar, c.cv_missile, c.cv_gun])[kind]
    db = np.maximum(np.hypot(pts[:, :1] - txy[:, 0], pts[:, 1:2] - txy[:, 1]),
                    float(problem.d_min))
    do = np.sqrt(db**2 + ((z[:, None] - th) / 1e3) ** 2)
    inner = np.where(kind == 0, 1 / (1 + c.kappa1 * (db**2 / c.rcs) ** c.kappa2),
                     np.where(kind == 1, R**4 / (do**4 + R**4), 1 / db))
    f2 = (w[:, None] * cv * np.where(db > R, 1 / db, 1 + inner)).sum()
    hl = np.hypot(d[:, 0], d[:, 1])
    cosphi = (d[:-1, 0] * d[1:, 0] + d[:-1, 1] * d[1:, 1]) / (hl[:-1] * hl[1:])
    v = u.speed_kmh / 3.6
    phimax = np.minimum(9.81 * u.n_max / v**2 * hl[:-1] * 1e3, np.radians(u.max_turn_deg))
    g1 = c.lambda_yaw * (np.arccos(np.clip(cosphi, -1, 1)) > phimax).sum()
    g2 = c.lambda_pitch * (np.abs(d[:, 2] / 1e3 / hl) > np.tan(np.radians(u.max_pitch_deg))).sum()
    return c.w1 * f1 + c.w2 * f2 + c.w3 * f3 + g1 + g2 + g3


def bench_map(name, repeats, quick):
    scenario = uah_jax.scenarios.get(name)
    problem = uah_jax.make_problem(scenario, n_waypoints=20)
    lo, hi = np.asarray(problem.lower), np.asarray(problem.upper)
    rng = np.random.default_rng(0)
    pop = lo + rng.uniform(size=(5000, lo.size)) * (hi - lo)
    pop_j = jnp.asarray(pop, jnp.float32)

    one = jax.jit(uah_jax.path_cost)
    many = jax.jit(jax.vmap(uah_jax.path_cost, in_axes=(None, 0)))

    t0 = time.perf_counter()
    compiled = many.lower(problem, pop_j[:50]).compile()
    compile_s = time.perf_counter() - t0
    ca = compiled.cost_analysis()
    ca = ca[0] if isinstance(ca, (list, tuple)) else ca
    ca = {k: float(v) / 50 for k, v in (ca or {}).items()
          if k in ("flops", "transcendentals", "bytes accessed")}

    e1 = pop_j[0]
    b50 = pop_j[:50]
    b5000 = pop_j
    rows = {}
    t, _ = _time(lambda: one(problem, e1).block_until_ready(), repeats)
    rows["one call"] = dict(paths=1, seconds=t, evals_per_s=1 / t)
    t, _ = _time(lambda: many(problem, b50).block_until_ready(), repeats)
    rows["vmap 50"] = dict(paths=50, seconds=t, evals_per_s=50 / t)
    t, _ = _time(lambda: many(problem, b5000).block_until_ready(), repeats)
    rows["vmap 100 x 50"] = dict(paths=5000, seconds=t, evals_per_s=5000 / t)

    k = 50 if quick else 300
    ref = np.array([numpy_cost(scenario, problem, p) for p in pop[:20]])
    got = np.asarray(many(problem, pop_j[:20]))
    max_rel = float(np.max(np.abs(ref - got) / np.abs(ref)))
    t, _ = _time(lambda: [numpy_cost(scenario, problem, p) for p in pop[:k]], max(3, repeats // 2))
    rows["numpy loop"] = dict(paths=k, seconds=t, evals_per_s=k / t)
    speedup = rows["vmap 100 x 50"]["evals_per_s"] / rows["numpy loop"]["evals_per_s"]
    return dict(compile_s=compile_s, cost_analysis_per_eval=ca, rows=rows,
                numpy_agreement_max_rel=max_rel, speedup_vs_numpy=speedup,
                points_per_path=20 + 21 * problem.segment_samples, threats=len(scenario.threats))


def bench_forecast(name, repeats, paths=2000):
    """Cost of ``paths`` random paths on the exact forecast field of ``name``: the column
    form against the four-corner reads, timed in alternation."""
    scenario = uah_jax.scenarios.get(name)
    field = uah_jax.forecast(jax.random.key(0), scenario).field()
    problems = {mode: uah_jax.make_problem(scenario, field=field, n_waypoints=20,
                                           columns=(mode == "columns"))
                for mode in ("columns", "corners")}
    p = problems["columns"]
    lo, hi = np.asarray(p.lower), np.asarray(p.upper)
    pop = jnp.asarray(lo + np.random.default_rng(0).uniform(size=(paths, lo.size)) * (hi - lo),
                      jnp.float32)
    many = jax.jit(jax.vmap(uah_jax.path_cost, in_axes=(None, 0)))
    out = {mode: np.asarray(many(pr, pop)) for mode, pr in problems.items()}  # compiles
    secs = {mode: [] for mode in problems}
    for _ in range(repeats):  # alternate, so both see the same machine load
        for mode, pr in problems.items():
            t, _ = _time(lambda pr=pr: many(pr, pop).block_until_ready(), 1)
            secs[mode].append(t)
    med = {mode: float(np.median(v)) for mode, v in secs.items()}
    rel = float(np.max(np.abs(out["columns"] - out["corners"]) / np.abs(out["corners"])))
    table = field.table
    return dict(paths=paths, table_shape=list(table.shape), table_dtype=str(table.dtype),
                seconds=med, evals_per_s={m: paths / t for m, t in med.items()},
                speedup=med["corners"] / med["columns"], max_rel_difference=rel)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--quick", action="store_true", help="fewer repeats and NumPy paths")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results",
                                                  "bench_cost.json"))
    args = ap.parse_args()
    repeats = 3 if args.quick else args.repeats
    results = dict(machine=dict(machine(), backend=jax.default_backend()), repeats=repeats,
                   maps={})
    for name in ("map1", "map2"):
        results["maps"][name] = r = bench_map(name, repeats, args.quick)
        print(f"\n{name}: {r['threats']} static threats, n = 20, "
              f"{r['points_per_path']} points/path, compile {r['compile_s']:.2f} s")
        ca = r["cost_analysis_per_eval"]
        if ca:
            print(f"  XLA cost analysis per evaluation: {ca.get('flops', 0):.0f} flops, "
                  f"{ca.get('transcendentals', 0):.0f} transcendentals, "
                  f"{ca.get('bytes accessed', 0):.0f} bytes")
        print(f"  {'mode':<16}{'paths':>8}{'median s':>12}{'evals/s':>14}")
        for mode, row in r["rows"].items():
            print(f"  {mode:<16}{row['paths']:>8}{row['seconds']:>12.2e}"
                  f"{row['evals_per_s']:>14,.0f}")
        print(f"  batched / NumPy loop: {r['speedup_vs_numpy']:.0f}x "
              f"(NumPy agrees to {r['numpy_agreement_max_rel']:.1e} relative)")
    results["forecast"] = {}
    for name in ("map1", "map2"):
        results["forecast"][name] = r = bench_forecast(name, repeats)
        print(f"\n{name}-forecast: table {r['table_shape']} {r['table_dtype']}, "
              f"{r['paths']} paths")
        print(f"  {'reads':<16}{'median s':>12}{'evals/s':>14}")
        for mode in ("columns", "corners"):
            print(f"  {mode:<16}{r['seconds'][mode]:>12.3f}{r['evals_per_s'][mode]:>14,.0f}")
        print(f"  columns / corners: {r['speedup']:.2f}x faster (costs agree to "
              f"{r['max_rel_difference']:.1e} relative)")
    write_json(args.out, results)
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
