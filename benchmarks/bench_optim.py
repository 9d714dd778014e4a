"""Benchmark the optimisers: Map 1 path planning and peers (issue #4).

Parts:
  1. Map 1 (static threats, n = 20 waypoints, SN = 50, 200 iterations), every registry
     algorithm: compile time, wall time of one solve after compilation, time per seed at
     1, 10, 100, 1000 seeds (``solve_many``; 1000 in chunks of 100), final exact cost
     over 100 seeds, and the cost alone at the same number of evaluations.
  2. Python peers on the same Map 1 cost and budget: mealpy ``OriginalABC`` and NiaPy
     ``ArtificialBeeColonyAlgorithm`` (the cost is one jitted single-path call from NumPy).
  3. pygmo ``bee_colony`` (C++) vs our ``"abc"`` on Rosenbrock and Rastrigin D = 30 at
     equal evaluations and equal ``limit``: median and IQR over 25 seeds, time per run.

Timings are medians of several runs. Peers are optional (``pip install .[bench]``); a
missing one is recorded in the JSON and skipped.

Usage:
    python benchmarks/bench_optim.py            # full
    python benchmarks/bench_optim.py --quick    # fewer seeds/repeats, no 1000-seed batch
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import uah_jax
from uah_jax import optim, testfns
from uah_jax.study.timing import machine, quantiles, write_json
from uah_jax.study.timing import timed as _timed

RESULTS = Path(__file__).parent / "results" / "bench_optim.json"
SN, ITERS, N_WAYPOINTS = 50, 200, 20
TEMPERATURE = (1.0, 0.01)  # annealed surrogate temperature for the "+refine" entries


# The library's adapters in the optimisers' ``objective(x, data)`` order.
map_cost = uah_jax.path_objective
map_smooth = uah_jax.smooth_path_objective


def timed(repeats, fn, *args, **kwargs):
    """Median wall time (s) of ``fn(*args, **kwargs)`` over ``repeats`` runs (blocked), and
    the runs (the shared :func:`uah_jax.study.timing.timed`, no warm-up here: callers
    compile first)."""
    t = _timed(fn, *args, repeats=repeats, warmup=0, **kwargs)
    return t.median, t.runs


# ---------------------------------------------------------------------------- Map 1


def map1_config(name):
    cfg = dict(colony_size=SN, max_iter=ITERS)
    if name.endswith("+refine"):
        cfg.update(smooth=map_smooth, temperature=TEMPERATURE, refine_steps=100)
    return cfg


def bench_map1(quick):
    problem = uah_jax.make_problem(uah_jax.scenarios.map1(), n_waypoints=N_WAYPOINTS)
    lo, hi = problem.lower, problem.upper
    single = jax.jit(map_cost)
    straight = None
    try:
        # the straight S-T line at mid-box as a reference cost
        straight = float(single(0.5 * (lo + hi), problem))
    except Exception:  # noqa: BLE001 - reference only
        pass
    out = {"problem": dict(n_waypoints=N_WAYPOINTS, dim=int(lo.shape[0]), colony_size=SN,
                           max_iter=ITERS, mid_box_cost=straight), "algorithms": {}}
    out["cost_floor"] = cost_floor(problem, quick)
    print(f"  cost floor: {out['cost_floor']['evals']} evaluations in batches of {SN}: "
          f"{1e3 * out['cost_floor']['per_seed_s']['1']:.1f} ms for one seed, "
          f"{1e3 * out['cost_floor']['per_seed_s']['100']:.2f} ms per seed at 100 seeds "
          f"({out['cost_floor']['evals_per_s_at_100']:.3g} evaluations/s)", flush=True)
    repeats = 3
    for name in optim.ALGORITHMS:
        # 1000 seeds for the colony algorithms only (a ~1 min run each on 2 cores)
        big = not quick and not name.endswith("+refine")
        batches = (1, 10, 100, 1000) if big else (1, 10, 100)
        cfg = map1_config(name)
        key = jax.random.key(0)
        t0 = time.perf_counter()
        r = optim.solve(name, key, map_cost, lo, hi, data=problem, **cfg)
        jax.block_until_ready(r)
        first = time.perf_counter() - t0
        run_s, runs = timed(repeats, optim.solve, name, jax.random.key(1), map_cost, lo, hi,
                            data=problem, **cfg)
        row = dict(compile_s=first - run_s, solve_s=run_s, solve_runs_s=runs,
                   n_evals=int(r.n_evals), n_grads=int(r.n_grads),
                   converged_at=int(r.converged_at), per_seed_s={})
        for b in batches:
            keys = jax.random.split(jax.random.key(2), b)
            bcfg = dict(cfg, chunk_size=100) if b > 100 else cfg  # bounded memory
            jax.block_until_ready(optim.solve_many(name, keys, map_cost, lo, hi,
                                                   data=problem, **bcfg))  # compile
            t, _ = timed(1 if b >= 1000 else repeats, optim.solve_many, name, keys, map_cost,
                         lo, hi, data=problem, **bcfg)
            row["per_seed_s"][str(b)] = t / b
        keys = jax.random.split(jax.random.key(3), 100)
        many = optim.solve_many(name, keys, map_cost, lo, hi, data=problem, **cfg)
        row["final_cost_100_seeds"] = quantiles(many.best_f)
        row["converged_at_100_seeds"] = quantiles(many.converged_at)
        row["n_evals_100_seeds"] = quantiles(many.n_evals)
        out["algorithms"][name] = row
        print(f"  map1 {name:24s} compile {row['compile_s']:6.2f} s  solve "
              f"{1e3 * run_s:7.1f} ms  per seed @100 {1e3 * row['per_seed_s']['100']:6.2f} ms  "
              f"cost median {row['final_cost_100_seeds']['median']:.4g} "
              f"IQR {row['final_cost_100_seeds']['iqr']:.3g}", flush=True)
    return out, problem, single


def cost_floor(problem, quick):
    """Time of the cost alone: one canonical-ABC solve's evaluations (SN init + 2 SN per
    iteration) as a scan of ``[SN, D]`` batches, with no optimiser around them. Each
    batch is a fixed random colony nudged by the iteration index (so nothing is hoisted
    out of the loop and no random numbers are drawn inside it)."""
    lo, hi = problem.lower, problem.upper
    n_batches = 2 * ITERS + 1

    def one(key):
        x0 = lo[None, :] + jax.random.uniform(key, (SN, lo.shape[0])) * (hi - lo)[None, :]

        def body(acc, t):
            x = jnp.clip(x0 + 1e-3 * t, lo[None, :], hi[None, :])
            f = jax.vmap(map_cost, in_axes=(0, None))(x, problem)
            return acc + jnp.sum(f), None

        ts = jnp.arange(n_batches, dtype=jnp.float32)
        return jax.lax.scan(body, jnp.zeros(()), ts)[0]

    many = jax.jit(jax.vmap(one))
    out = dict(evals=n_batches * SN, per_seed_s={})
    for b in (1, 100):
        keys = jax.random.split(jax.random.key(9), b)
        jax.block_until_ready(many(keys))
        t, _ = timed(3 if quick else 5, many, keys)
        out["per_seed_s"][str(b)] = t / b
    out["evals_per_s_at_100"] = out["evals"] / out["per_seed_s"]["100"]
    return out


def bench_python_peers(problem, single, quick):
    """mealpy and NiaPy ABCs on the Map 1 cost at SN = 50, 200 iterations."""
    lo = np.asarray(problem.lower, dtype=float)
    hi = np.asarray(problem.upper, dtype=float)
    calls = {"n": 0}

    def cost_np(x):
        calls["n"] += 1
        return float(single(jnp.asarray(x, jnp.float32), problem))

    cost_np(0.5 * (lo + hi))  # compile
    out = {}
    runs = 1 if quick else 2

    # mealpy
    try:
        from mealpy import ABC, FloatVar

        times, costs, evals = [], [], []
        for s in range(runs):
            calls["n"] = 0
            prob = {"obj_func": cost_np, "bounds": FloatVar(lb=lo.tolist(), ub=hi.tolist()),
                    "minmax": "min", "log_to": None}
            model = ABC.OriginalABC(epoch=ITERS, pop_size=SN, n_limits=5)
            t0 = time.perf_counter()
            g = model.solve(prob, seed=s)
            times.append(time.perf_counter() - t0)
            costs.append(float(g.target.fitness))
            evals.append(calls["n"])
        out["mealpy.OriginalABC"] = dict(solve_s=statistics.median(times), runs_s=times,
                                         cost=costs, n_evals=evals)
    except Exception as e:  # noqa: BLE001 - optional peer
        out["mealpy.OriginalABC"] = dict(skipped=f"{type(e).__name__}: {e}")

    # NiaPy
    try:
        from niapy.algorithms.basic import ArtificialBeeColonyAlgorithm
        from niapy.problems import Problem
        from niapy.task import Task

        class MapProblem(Problem):
            def __init__(self):
                super().__init__(dimension=lo.shape[0], lower=lo, upper=hi)

            def _evaluate(self, x):
                return cost_np(x)

        times, costs, evals = [], [], []
        for s in range(runs):
            calls["n"] = 0
            task = Task(problem=MapProblem(), max_iters=ITERS)
            algo = ArtificialBeeColonyAlgorithm(population_size=2 * SN, limit=5, seed=s)
            t0 = time.perf_counter()
            _, best = algo.run(task)
            times.append(time.perf_counter() - t0)
            costs.append(float(best))
            evals.append(calls["n"])
        out["niapy.ArtificialBeeColonyAlgorithm"] = dict(
            solve_s=statistics.median(times), runs_s=times, cost=costs, n_evals=evals,
            note="population_size = 2 SN (NiaPy splits it into SN food sources)")
    except Exception as e:  # noqa: BLE001 - optional peer
        out["niapy.ArtificialBeeColonyAlgorithm"] = dict(skipped=f"{type(e).__name__}: {e}")
    for k, v in out.items():
        if "skipped" in v:
            print(f"  {k}: skipped ({v['skipped']})")
        else:
            print(f"  {k:36s} solve {v['solve_s']:.2f} s  evals {v['n_evals']}  "
                  f"cost {v['cost']}", flush=True)
    return out


# ---------------------------------------------------------------------------- pygmo

PYGMO_LIMIT = 100


def bench_pygmo(quick):
    seeds = 10 if quick else 25
    dim, gen = 30, ITERS
    try:
        import pygmo as pg
    except Exception as e:  # noqa: BLE001 - optional peer
        print(f"  pygmo: skipped ({type(e).__name__}: {e})")
        return dict(skipped=f"{type(e).__name__}: {e}")
    out = {"dim": dim, "pop_size": SN, "gen": gen, "limit": PYGMO_LIMIT, "seeds": seeds,
           "functions": {}}
    for fname, udp, lo_v, hi_v in (("rosenbrock", pg.rosenbrock(dim), -5.0, 10.0),
                                   ("rastrigin", pg.rastrigin(dim), -5.12, 5.12)):
        prob_bounds = pg.problem(udp).get_bounds()
        assert np.allclose(prob_bounds[0], lo_v) and np.allclose(prob_bounds[1], hi_v)
        fvals, times, evals = [], [], []
        for s in range(seeds):
            prob = pg.problem(udp)
            algo = pg.algorithm(pg.bee_colony(gen=gen, limit=PYGMO_LIMIT, seed=s))
            t0 = time.perf_counter()
            pop = pg.population(prob, size=SN, seed=s)
            pop = algo.evolve(pop)
            times.append(time.perf_counter() - t0)
            fvals.append(float(pop.champion_f[0]))
            evals.append(int(pop.problem.get_fevals()))
        budget = int(np.median(evals))
        lo, hi = lo_v * jnp.ones(dim), hi_v * jnp.ones(dim)
        keys = jax.random.split(jax.random.key(5), seeds)
        cfg = dict(colony_size=SN, limit=PYGMO_LIMIT, max_evals=budget)
        fn = testfns.FUNCTIONS[fname]
        jax.block_until_ready(optim.solve_many("abc", keys, fn, lo, hi, **cfg))
        t_batch, _ = timed(3, optim.solve_many, "abc", keys, fn, lo, hi, **cfg)
        ours = optim.solve_many("abc", keys, fn, lo, hi, **cfg)
        jax.block_until_ready(optim.solve("abc", keys[0], fn, lo, hi, **cfg))
        t_one, _ = timed(5, optim.solve, "abc", keys[1], fn, lo, hi, **cfg)
        keys100 = jax.random.split(jax.random.key(6), 100)
        jax.block_until_ready(optim.solve_many("abc", keys100, fn, lo, hi, **cfg))
        t_100, _ = timed(3, optim.solve_many, "abc", keys100, fn, lo, hi, **cfg)
        ours_q, theirs_q = quantiles(ours.best_f), quantiles(fvals)
        row = dict(
            pygmo=dict(quality=theirs_q, time_per_run_s=statistics.median(times),
                       n_evals=quantiles(evals)),
            ours=dict(quality=ours_q, time_per_seed_batched_s=t_batch / seeds,
                      time_per_seed_at_100_s=t_100 / 100, time_single_s=t_one,
                      n_evals=quantiles(ours.n_evals)),
        )
        row["quality_ok"] = bool(ours_q["median"] <= theirs_q["median"] + theirs_q["iqr"])
        row["speed_ok"] = bool(t_batch / seeds <= 0.5 * statistics.median(times))
        row["speed_ok_at_100"] = bool(t_100 / 100 <= 0.5 * statistics.median(times))
        out["functions"][fname] = row
        print(f"  pygmo {fname:10s} evals {budget}: pygmo median {theirs_q['median']:.4g} "
              f"IQR {theirs_q['iqr']:.3g} {1e3 * statistics.median(times):.1f} ms/run | ours "
              f"median {ours_q['median']:.4g} IQR {ours_q['iqr']:.3g} "
              f"{1e3 * t_batch / seeds:.2f} ms/seed batched ({seeds}), "
              f"{1e3 * t_100 / 100:.2f} ms/seed (100), {1e3 * t_one:.1f} ms single",
              flush=True)
    return out


# ---------------------------------------------------------------------------- main


def targets(res):
    t = {}
    m = res.get("map1", {}).get("algorithms", {})
    peers = res.get("python_peers", {})
    for name, row in m.items():
        t[name] = dict(
            solve_le_50ms=row["solve_s"] <= 0.050,
            per_seed_at_100_le_10ms=row["per_seed_s"]["100"] <= 0.010,
        )
        for peer, p in peers.items():
            if "solve_s" in p:
                one = p["solve_s"] / row["solve_s"]
                batched = p["solve_s"] / row["per_seed_s"]["100"]
                t[name][f"speedup_vs_{peer}"] = dict(single_solve=one, per_seed_at_100=batched)
                t[name][f"ge_200x_{peer}"] = dict(single_solve=one >= 200,
                                                   per_seed_at_100=batched >= 200)
    pg = res.get("pygmo", {})
    for fname, row in pg.get("functions", {}).items():
        t[f"pygmo_{fname}"] = dict(quality_ok=row["quality_ok"], speed_ok=row["speed_ok"],
                                   speed_ok_at_100=row["speed_ok_at_100"])
    return t


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer seeds and repeats")
    ap.add_argument("--skip-peers", action="store_true", help="skip mealpy/NiaPy/pygmo")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args()
    res = dict(
        machine=machine(),
        quick=args.quick,
    )
    print("Map 1 (static threats):", flush=True)
    res["map1"], problem, single = bench_map1(args.quick)
    if not args.skip_peers:
        print("Python peers on the Map 1 cost:", flush=True)
        res["python_peers"] = bench_python_peers(problem, single, args.quick)
        print("pygmo bee_colony vs our abc:", flush=True)
        res["pygmo"] = bench_pygmo(args.quick)
    res["targets"] = targets(res)
    print(json.dumps(res["targets"], indent=1))
    write_json(args.out, res)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
