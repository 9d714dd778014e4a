"""Benchmark of whole missions (the predict–plan–warn–replan driver) on Map 1 and Map 2.

    python benchmarks/bench_mission.py                      # full run
    python benchmarks/bench_mission.py --worlds 40          # more worlds per strategy
    python benchmarks/bench_mission.py --quick              # a smoke run
    python benchmarks/bench_mission.py --battery --seeds 3  # the worlds that are not the paper's
    python benchmarks/bench_mission.py --confirm --seeds 10 # the warning rule, crossing threats
    python benchmarks/bench_mission.py --many 10 100 1000   # many worlds at once (fly_many)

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

With ``--battery``: every world of :data:`uah_jax.scenarios.worlds.WORLDS` (due north,
due west, 20 km at 50 m, a 600 km theatre, threats at 100–120 km/h, a 5 m island; the
shared real DEM's island too when ``--dem`` names it) flown with every default for
``--seeds`` seeds: wall time (compilation included in the first seed's), control steps,
plans, replans, first-step replans, plan success and the true exposure, and the options
:func:`uah_jax.defaults_for` chose. Written to ``benchmarks/results/bench_worlds.json``.

With ``--confirm``: :func:`uah_jax.scenarios.worlds.crossing` (Map 1 with threats
driving across the corridor) flown with ``warn_confirm=1`` (a warning at the first
conflict) and 2 (the default: two checks in a row) on the same ``--seeds`` worlds:
replans, replans at the first control step, plan success and true exposure. Written to
``benchmarks/results/bench_confirm.json``.

With ``--many N [N ...]``: :func:`uah_jax.mission.fly_many` flies ``"replan"`` in the first
N worlds of ``world_keys(0, .)`` on each map after a warm-up run that compiles it:
seconds per world, the peak resident memory of the run, replans and the success rates;
beside it, ``fly`` one world at a time over the first ``--one-by-one`` worlds (default
10) in the same process, so the ratio is measured side by side. Written to
``benchmarks/results/bench_many.json``.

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
WORLDS_RESULTS = os.path.join(os.path.dirname(__file__), "results", "bench_worlds.json")
CONFIRM_RESULTS = os.path.join(os.path.dirname(__file__), "results", "bench_confirm.json")
MANY_RESULTS = os.path.join(os.path.dirname(__file__), "results", "bench_many.json")


def _peak_rss_reset() -> None:
    """Resets the kernel's peak resident set of this process (Linux; else nothing)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass


def _peak_rss_mib() -> float:
    """The peak resident set since the last reset, MiB (Linux ``VmHWM``; else NaN)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def many_rows(maps, sizes, one_by_one: int) -> dict:
    """fly_many at each size against fly one world at a time (module docstring)."""
    from uah_jax.mission import fly_many

    out = {}
    key = jax.random.key(0)
    for name in maps:
        sc = uah_jax.scenarios.get(name)
        wk = world_keys(0, max(max(sizes), one_by_one))
        fly_many(key, sc, wk[:2], max_steps=3)  # compiles the driver's programs
        fly(key, sc, world_key=wk[0], max_steps=3)
        rows = []
        t = time.perf_counter()
        singles = [fly(key, sc, world_key=wk[i]) for i in range(one_by_one)]
        single_s = (time.perf_counter() - t) / max(one_by_one, 1)
        for n in sizes:
            _peak_rss_reset()
            t = time.perf_counter()
            r = fly_many(key, sc, wk[:n], progress=lambda st, mx, d, w, n=n, name=name: (
                sys.stderr.write(f"\r{name} {n} worlds: step {st}/{mx}, {d}/{w} arrived"),
                sys.stderr.flush()))
            wall = time.perf_counter() - t
            sys.stderr.write("\n")
            same = all(r.time_h[i] == m.exposure["time_h"] and r.replans[i] == m.n_replans
                       for i, m in enumerate(singles[:n]))
            s = r.summary()
            rows.append(dict(worlds=n, wall_s=wall, s_per_world=wall / n,
                             peak_rss_mib=_peak_rss_mib(), compile_s=r.timings["compile"],
                             forecast_s=r.timings["forecast"], solve_s=r.timings["solve"],
                             check_s=r.timings["check"], replans=int(r.replans.sum()),
                             arrived=s["arrived"], plans_ok=s["plans_ok"],
                             exposure_min=s["exposure_min"], frac_exposed=s["frac_exposed"],
                             same_as_fly=bool(same)))
        out[name] = dict(fly_s_per_world=single_s, one_by_one=one_by_one, rows=rows)
        print(f"== {name}: 'replan' in many worlds (fly_many), fly one by one "
              f"{single_s:.2f} s per world (first {one_by_one}) ==")
        print(f"{'worlds':>7}{'s/world':>9}{'vs fly':>8}{'peak RSS MiB':>14}{'replans':>9}"
              f"{'arrived':>9}{'plans ok':>10}{'exposed':>9}{'= fly':>7}")
        for x in rows:
            print(f"{x['worlds']:>7d}{x['s_per_world']:>9.3f}"
                  f"{single_s / x['s_per_world']:>7.1f}x{x['peak_rss_mib']:>14.0f}"
                  f"{x['replans']:>9d}{x['arrived']:>9.0%}{x['plans_ok']:>10.0%}"
                  f"{x['frac_exposed']:>9.0%}{str(x['same_as_fly']):>7}")
        sys.stdout.flush()
    return out


def confirm_rows(seeds: int) -> dict:
    """``warn_confirm`` 1 against 2 on the crossing world (see the module docstring)."""
    from uah_jax.scenarios import worlds

    sc = worlds.crossing()
    out = {}
    for confirm in (1, 2):
        runs = []
        for seed in range(seeds):
            m = fly(jax.random.key(seed), sc, world_key=world_keys(seed, 1)[0],
                    warn_confirm=confirm)
            step1 = sum(1 for p in m.plans[1:] if abs(p.t0_h - m.threat_t[1]) < 1e-12)
            runs.append(dict(seed=seed, replans=m.n_replans, first_step_replans=step1,
                             success=float(np.mean([p.success for p in m.plans])),
                             exposure_min=m.exposure["time_h"] * 60))
            sys.stderr.write(f"\rwarn_confirm={confirm}: seed {seed + 1}/{seeds}")
            sys.stderr.flush()
        out[confirm] = runs
    sys.stderr.write("\n")
    print(f"{'warn_confirm':<13}{'replans':>9}{'@step1':>8}{'success':>9}"
          f"{'exposure min (mean)':>21}{'exposed worlds':>16}")
    for confirm, runs in out.items():
        r = lambda k, runs=runs: np.asarray([x[k] for x in runs], np.float64)  # noqa: E731
        print(f"{confirm:<13}{r('replans').sum():>9.0f}{r('first_step_replans').sum():>8.0f}"
              f"{r('success').mean():>9.0%}{r('exposure_min').mean():>21.3f}"
              f"{(r('exposure_min') > 0).mean():>16.0%}")
    return out


def battery(seeds: int, dem: str | None, folder: str) -> dict:
    """The battery's rows (see the module docstring)."""
    from uah_jax.scenarios import worlds

    builders = dict(worlds.WORLDS)
    builders["island"] = lambda: worlds.island(None, folder)
    if dem:
        builders["island-dem"] = lambda: worlds.island(dem, folder)
    rows = {}
    print(f"{'world':<15}{'seed':>5}{'wall s':>8}{'steps':>7}{'plans':>7}{'replans':>8}"
          f"{'@step1':>7}{'success':>8}{'exposure min':>13}")
    for name, build in builders.items():
        sc = build()
        d = uah_jax.defaults_for(sc)
        runs = []
        for seed in range(seeds):
            t = time.perf_counter()
            m = fly(jax.random.key(seed), sc, world_key=world_keys(seed, 1)[0])
            wall = time.perf_counter() - t
            step1 = sum(1 for p in m.plans[1:] if abs(p.t0_h - m.threat_t[1]) < 1e-12)
            run = dict(seed=seed, wall_s=wall, steps=int(len(m.threat_t) - 1),
                       plans=len(m.plans), replans=m.n_replans, first_step_replans=step1,
                       success=float(np.mean([p.success for p in m.plans])),
                       exposure_min=m.exposure["time_h"] * 60, status=m.status)
            runs.append(run)
            print(f"{name:<15}{seed:>5}{wall:>8.1f}{run['steps']:>7}{run['plans']:>7}"
                  f"{run['replans']:>8}{step1:>7}{run['success']:>8.0%}"
                  f"{run['exposure_min']:>13.3f}")
            sys.stdout.flush()
        rows[name] = dict(defaults=d.to_dict(), runs=runs)
    return rows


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
                steps=int(len(m.threat_t) - 1), warnings=int(len(m.warning_points)),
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
    ap.add_argument("--battery", action="store_true",
                    help="fly the battery of worlds that are not the paper's instead")
    ap.add_argument("--seeds", type=int, default=3, help="seeds per world (--battery)")
    ap.add_argument("--confirm", action="store_true",
                    help="compare warn_confirm 1 and 2 on the crossing world instead")
    ap.add_argument("--dem", default=None,
                    help="a GeoTIFF for the battery's real-DEM island (e.g. the SPSO DEM)")
    ap.add_argument("--many", type=int, nargs="+", default=None, metavar="N",
                    help="fly_many over N worlds per map instead (e.g. 10 100 1000)")
    ap.add_argument("--one-by-one", type=int, default=10, dest="one_by_one",
                    help="worlds flown one at a time beside --many (default 10)")
    a = ap.parse_args(argv)
    if a.many:
        rows = many_rows(a.maps, a.many, a.one_by_one)
        write_json(MANY_RESULTS, dict(machine=machine(), args=vars(a), maps=rows))
        print(f"wrote {MANY_RESULTS}")
        return
    if a.confirm:
        rows = confirm_rows(a.seeds)
        write_json(CONFIRM_RESULTS, dict(machine=machine(), args=vars(a), runs=rows))
        print(f"wrote {CONFIRM_RESULTS}")
        return
    if a.battery:
        import tempfile

        with tempfile.TemporaryDirectory() as folder:
            rows = battery(a.seeds, a.dem, folder)
        write_json(WORLDS_RESULTS, dict(machine=machine(), args=vars(a), worlds=rows))
        print(f"wrote {WORLDS_RESULTS}")
        return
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
