"""Regenerate the best-known J of each benchmark problem (long runs), stored with its path.

The "gap to best-known" of ``bench_quality.py`` compares medians with the lowest exact J
(eq. 19) ever found on a problem by any method and budget. This script searches long:
the planner (``uah_jax.plan_paths``) with 3, 5 and 8 sine harmonics, terrain-following
altitude, ``--evals`` evaluations per seed (default 200,000, 10x the paper's budget)
split over 4 restarts, then a 20,000-evaluation local polish, on several seeds. On the
forecast problem the search runs on the forecast's ``disc_field()`` and the polish and
every reported cost on the exact ``field()``. A stored value is only ever replaced by a
lower one (``--force`` rewrites it). Output: ``benchmarks/best_known/<problem>.json``
(``best_J``, the path ``E`` and its waypoints, the method, the assessment).

Usage:
    python benchmarks/best_known.py                 # all three problems
    python benchmarks/best_known.py --problems map1 --seeds 4 --evals 100000
"""

from __future__ import annotations

import argparse
import datetime
import json
import time
from pathlib import Path

import jax
import numpy as np

import uah_jax
from uah_jax.plan import Encoding

OUT = Path(__file__).parent / "best_known"
PROBLEMS = ("map1", "map2", "map2-forecast")
N_WAYPOINTS = 20


def build(name):
    """``(problem, search_problem)`` of a benchmark problem (search_problem may be None)."""
    scenario = uah_jax.scenarios.get(name.removesuffix("-forecast"))
    if name.endswith("-forecast"):
        fc = uah_jax.forecast(jax.random.key(0), scenario)
        return (uah_jax.make_problem(scenario, field=fc.field(), n_waypoints=N_WAYPOINTS),
                uah_jax.make_problem(scenario, field=fc.disc_field(), n_waypoints=N_WAYPOINTS))
    return uah_jax.make_problem(scenario, n_waypoints=N_WAYPOINTS), None


def load(name):
    path = OUT / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


def summary(a):
    return dict(success=bool(a.success), feasible=bool(a.feasible), clear=bool(a.clear),
                closest_km=[float(v) for v in np.asarray(a.closest) if np.isfinite(v)],
                terms={k: float(v) for k, v in a.terms._asdict().items()})


def search(name, seeds, evals, harmonics):
    problem, search_problem = build(name)
    keys = jax.random.split(jax.random.key(12345), seeds)
    best = None
    for h in harmonics:
        t0 = time.perf_counter()
        r = uah_jax.plan_paths(keys, problem, search_problem=search_problem,
                               encoding=Encoding(h, "terrain"), max_evals=evals + 20_000,
                               restarts=4, polish_evals=20_000, chunk_size=4)
        cost = np.asarray(r.cost)
        i = int(np.argmin(cost))
        print(f"  {name}: harmonics={h}: min J {cost[i]:.2f}, median {np.median(cost):.2f} "
              f"({seeds} seeds, {time.perf_counter() - t0:.0f} s)", flush=True)
        if best is None or cost[i] < best[0]:
            method = (f"plan_paths(encoding=Encoding({h}, 'terrain'), max_evals={evals + 20_000}"
                      f", restarts=4, polish_evals=20000)"
                      + (", search_problem=disc_field" if search_problem is not None else ""))
            best = (float(cost[i]), r, i, method)
    return problem, best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", nargs="+", default=list(PROBLEMS), choices=PROBLEMS)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--evals", type=int, default=200_000)
    ap.add_argument("--harmonics", type=int, nargs="+", default=[3, 5, 8])
    ap.add_argument("--force", action="store_true", help="replace even a lower stored J")
    args = ap.parse_args(argv)
    OUT.mkdir(parents=True, exist_ok=True)
    for name in args.problems:
        problem, (J, r, i, method) = search(name, args.seeds, args.evals, args.harmonics)
        old = load(name)
        if old is not None and not args.force and old["best_J"] <= J:
            print(f"{name}: stored best-known {old['best_J']:.2f} <= {J:.2f}: kept")
            continue
        a = jax.tree_util.tree_map(lambda v, i=i: v[i], r.assessment)
        record = dict(
            problem=name, best_J=J, method=method, n_waypoints=N_WAYPOINTS,
            seeds=args.seeds, evals_per_seed=int(r.n_evals[i]),
            E=[float(v) for v in np.asarray(r.E[i])],
            waypoints=np.asarray(r.waypoints[i]).round(4).tolist(), assessment=summary(a),
            previous_J=None if old is None else old["best_J"],
            date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        )
        (OUT / f"{name}.json").write_text(json.dumps(record, indent=1) + "\n")
        was = "none" if old is None else f"{old['best_J']:.2f}"
        print(f"{name}: best-known J {J:.2f} written (was {was})")


if __name__ == "__main__":
    main()
