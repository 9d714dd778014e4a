"""Throughput of the study's algorithms: time per seed and evaluations per second at 100
and 1000 seeds, and the speed-up from 2 forced host devices (issue: the comparison study).

    python benchmarks/bench_study.py                 # full (~10 min on 2 cores)
    python benchmarks/bench_study.py --quick         # a smoke run

Per problem (default ``rastrigin`` D = 30 at 100 and 1000 seeds, ``map1`` with n = 20
at 100 seeds) and algorithm (the registry entries and the planner, which runs on paths
only), the seeds run as one compiled batch at the study's
budget (20 000 evaluations, colony 50) through :func:`uah_jax.study.algorithms.run_algorithm`
(the study's own runner, which times a run after an untimed one); 1000 seeds run in
chunks of 100 (``chunk_size``). Times are medians of ``--repeats`` such runs. The
2-device figure runs in a subprocess with
``XLA_FLAGS=--xla_force_host_platform_device_count=2``: the same batch unsharded and
sharded over the two host devices, side by side in one process.

Prints a table and writes ``benchmarks/results/bench_study.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

RESULTS = os.path.join(os.path.dirname(__file__), "results", "bench_study.json")
ALGOS = ("abc", "cts-abc", "cts-abc-anchored", "abc+refine", "cts-abc-anchored+refine",
         "planner")


def measure(problem_name, algo, seeds, evals, repeats, devices=None):
    """``(median s per batch, evaluations per seed)`` of one batch of ``seeds``."""
    import jax

    from uah_jax.study.algorithms import available, run_algorithm
    from uah_jax.study.problems import get_problem

    problem = get_problem(problem_name)
    if available(algo, problem) is not None:
        return None
    keys = jax.random.split(jax.random.key(0), seeds)
    chunk = 100 if seeds > 100 and algo != "planner" else None
    secs, evals_done = [], None
    for _ in range(repeats):  # each run_algorithm call compiles (cached) then times a run
        b = run_algorithm(algo, problem, keys, evals, devices=devices, chunk_size=chunk)
        secs.append(b.seconds)
        evals_done = float(b.n_evals.mean())
    return statistics.median(secs), evals_done


def devices_part(problem_name, algo, seeds, evals, repeats):
    """Runs in the 2-device subprocess: unsharded vs sharded over 2 host devices."""
    one = measure(problem_name, algo, seeds, evals, repeats)
    two = measure(problem_name, algo, seeds, evals, repeats, devices=2)
    print(json.dumps(dict(one_s=one[0], two_s=two[0])))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--problems", nargs="+", default=["rastrigin", "map1"])
    ap.add_argument("--algos", nargs="+", default=list(ALGOS))
    ap.add_argument("--seeds", nargs="+", type=int, default=[100, 1000])
    ap.add_argument("--map-seeds", nargs="+", type=int, default=[100],
                    help="seed counts on the map problems (default 100: a map1 seed costs "
                         "~0.1-0.7 s, so 1000 seeds x 6 algorithms would take most of an hour)")
    ap.add_argument("--evals", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=2,
                    help="measured runs per figure (each after an untimed one)")
    ap.add_argument("--devices-algo", default="cts-abc-anchored")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--_devices", nargs=4, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a._devices:
        p, algo, seeds, evals = a._devices
        devices_part(p, algo, int(seeds), int(evals), a.repeats)
        return
    if a.quick:
        a.problems, a.algos, a.seeds, a.evals, a.repeats = (["rastrigin"], ["abc", "cts-abc"],
                                                            [10], 2000, 1)
    from uah_jax.study.timing import machine, write_json

    res = dict(machine=machine(), args=vars(a), rows=[], devices={})
    print(f"{'problem':<11}{'algorithm':<26}{'seeds':>6}{'s/batch':>9}{'ms/seed':>9}"
          f"{'evals/s':>11}")
    for p in a.problems:
        for algo in a.algos:
            for n in (a.map_seeds if p.startswith("map") else a.seeds):
                m = measure(p, algo, n, a.evals, a.repeats)
                if m is None:
                    continue
                sec, ev = m
                row = dict(problem=p, algo=algo, seeds=n, seconds=sec, ms_per_seed=1e3 * sec / n,
                           evals_per_s=n * ev / sec)
                res["rows"].append(row)
                print(f"{p:<11}{algo:<26}{n:>6}{sec:>9.2f}{row['ms_per_seed']:>9.2f}"
                      f"{row['evals_per_s']:>11.3g}", flush=True)
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    for p in a.problems:
        n = max(a.map_seeds if p.startswith("map") else a.seeds)
        t = time.perf_counter()
        out = subprocess.run([sys.executable, __file__, "--repeats", str(a.repeats),
                              "--_devices", p, a.devices_algo, str(n), str(a.evals)],
                             env=env, capture_output=True, text=True, check=True)
        d = json.loads(out.stdout.strip().splitlines()[-1])
        d.update(seeds=n, algo=a.devices_algo, speedup=d["one_s"] / d["two_s"],
                 wall_s=time.perf_counter() - t)
        res["devices"][p] = d
        print(f"2 forced host devices, {p} x {a.devices_algo}, {n} seeds: "
              f"{d['one_s']:.2f} s on one, {d['two_s']:.2f} s sharded over two: "
              f"speed-up {d['speedup']:.2f}x", flush=True)
    write_json(RESULTS, res)
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
