"""Benchmark of whole missions (the predict–plan–warn–replan driver) on Map 1 and Map 2.

    python benchmarks/bench_mission.py                      # full run
    python benchmarks/bench_mission.py --worlds 40          # more worlds per strategy
    python benchmarks/bench_mission.py --quick              # a smoke run

Per map:

* **one mission** with the driver's defaults (``strategy="replan"``, a forecast every
  control step): compile time (a 2-step warm-up mission that compiles the forecast, the
  solve, ``assess`` and the warning check), then the end-to-end wall time of a full
  mission after compilation, split into forecasts, solves, checks and the rest; the
  number of warnings / replans and the solve time per replan;
* **the four strategies** on the same true worlds: true exposure (mean minutes within
  R_max, fraction of worlds with any exposure), path length and compute time; the
  replanning strategies fly ``--worlds`` worlds one by one (with ``--predict-every``),
  the fixed plans are scored over ``--fixed-worlds`` worlds in one vmapped program.

Prints tables and writes ``benchmarks/results/bench_mission.json``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import jax
import numpy as np

import uah_jax
from uah_jax.cli.plan import format_comparison
from uah_jax.mission import compare_strategies, fly, world_keys
from uah_jax.study.timing import machine, timed, write_json

RESULTS = os.path.join(os.path.dirname(__file__), "results", "bench_mission.json")


def one_mission(sc, seed, repeats=3):
    key = jax.random.key(seed)
    wk = world_keys(seed, 1)[0]
    t = time.perf_counter()
    fly(key, sc, world_key=wk, max_steps=2)  # compiles everything a mission runs
    compile_s = time.perf_counter() - t
    # The same mission `repeats` times (identical results): the median wall time; the
    # breakdown is the last run's.
    tmg = timed(fly, key, sc, world_key=wk, repeats=repeats, warmup=0)
    m, wall = tmg.value, tmg.median
    tm = m.timings
    solves = [p.solve_s for p in m.plans[1:]]
    return dict(compile_s=compile_s, wall_s=wall, wall_runs_s=list(tmg.runs),
                forecast_s=tm["forecast"],
                table_s=tm.get("table", 0.0), solve_s=tm["solve"], check_s=tm["check"],
                other_s=wall - tm["forecast"] - tm.get("table", 0.0) - tm["solve"]
                - tm["check"], plans_ok=float(np.mean([p.success for p in m.plans])),
                steps=int(len(m.track_t) - 1), warnings=int(len(m.warning_points)),
                replans=m.n_replans, status=m.status,
                solve_per_replan_s=float(np.mean(solves)) if solves else 0.0,
                preplan_solve_s=m.plans[0].solve_s,
                exposure_min=m.exposure["time_h"] * 60, path_length_km=m.path_length_km,
                table=m.table())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--maps", nargs="+", default=["map1", "map2"])
    ap.add_argument("--worlds", type=int, default=20,
                    help="worlds per replanning strategy (default 20)")
    ap.add_argument("--fixed-worlds", type=int, default=1000)
    ap.add_argument("--predict-every", type=int, default=1,
                    help="forecast refresh (control steps) in the strategy comparison "
                         "(default 1, the driver's)")
    ap.add_argument("--repeats", type=int, default=3,
                    help="timed runs of the one mission (median quoted; default 3)")
    ap.add_argument("--skip-mission", action="store_true")
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    if a.quick:
        a.worlds, a.fixed_worlds, a.maps, a.repeats = 1, 50, ["map1"], 1
    res = dict(machine=machine(), args=vars(a), maps={})
    for name in a.maps:
        sc = uah_jax.scenarios.get(name)
        r = {}
        if not a.skip_mission:
            r["mission"] = one_mission(sc, 0, a.repeats)
            mm = r["mission"]
            print(f"== {name}: one 'replan' mission (defaults) ==")
            print(mm["table"])
            print(f"compile {mm['compile_s']:.1f} s; mission {mm['wall_s']:.1f} s after "
                  f"compilation (median of {a.repeats}; last run: forecast zones "
                  f"{mm['forecast_s']:.1f}, distance tables "
                  f"{mm['table_s']:.1f}, solves {mm['solve_s']:.1f}, checks "
                  f"{mm['check_s']:.1f}, other {mm['other_s']:.1f}); {mm['steps']} steps, "
                  f"{mm['replans']} replans, {mm['solve_per_replan_s']:.2f} s per replan "
                  f"solve, plans ok {mm['plans_ok']:.0%}, true exposure "
                  f"{mm['exposure_min']:.2f} min")
            sys.stdout.flush()
        t = time.perf_counter()
        cmp = compare_strategies(
            jax.random.key(0), sc, worlds=a.worlds, fixed_worlds=a.fixed_worlds, seed=0,
            predict_every=a.predict_every,
            progress=lambda s, i, n, name=name: (sys.stderr.write(f"\r{name} {s}: world {i}/{n}"),
                                      sys.stderr.flush()))
        sys.stderr.write("\n")
        r["strategies"] = cmp
        r["strategies_wall_s"] = time.perf_counter() - t
        print(f"== {name}: strategies (replanning over {a.worlds} worlds, predict_every="
              f"{a.predict_every}; fixed plans over {a.fixed_worlds}) ==")
        print(format_comparison(cmp))
        sys.stdout.flush()
        res["maps"][name] = r
        write_json(RESULTS, res)  # atomic; rewritten after each map
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
