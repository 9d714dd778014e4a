"""Plan quality: how often each method finds a safe, flyable path, and at what cost.

For Map 1 (static threats), Map 2 (static) and Map 2 with the exact forecast field
(``forecast(jax.random.key(0), map2()).field()``), over ``--seeds`` seeds (100; 10 with
``--quick``), every row reports: the **success** rate by ``uah_jax.assess``'s
whole-path verdict (feasible: g1 = g2 = g3 = 0 and no point of any segment below terrain
+ H_safe; clear: no point of the flown path within R_max of a threat), beside it the
**sampled** success (the same verdict at the cost's evaluation points only), the median
exact J (eq. 19) and its IQR, the gap of the median to the best-known J
(``benchmarks/best_known/<problem>.json``, from ``benchmarks/best_known.py``), the
evaluations spent, the wall time per seed of one batched run over all seeds and of one
single solve (both after compilation; single: median of 3).

Rows:
  * ``paper``: every registry algorithm at the paper's budget (SN 50, 200 iterations,
    eq. 38's uniform colony over E of eq. 1, Table 4's limit 5; ``+refine``: 100 Adam
    steps on the smooth surrogate, temperature 1 -> 0.01).
  * ``20k``: ABC and the CTS-ABCs at exactly 20,000 evaluations (equal budgets).
  * ``enc``: each colony algorithm on the planner's encoding (5 sine harmonics,
    terrain-following altitude, the whole-path objective) at 20,000 evaluations, its
    best path repaired by ``lift_path`` like the planner's, so the search rules compare
    on equal ground; ``limit`` 5 (Table 4) and 50 (the planner's).
  * ``peer``: evosax CMA-ES, DE, PSO (population 50) at 20,000 evaluations on E and on
    the encoding (skipped with a note when evosax is missing: ``pip install -e '.[bench]'``).
  * ``planner``: ``uah_jax.plan_paths`` with its defaults; on the forecast problem also
    searching the forecast's ``disc_field()`` and re-evaluating on the exact field.

Usage:
    python benchmarks/bench_quality.py                      # 100 seeds, all problems
    python benchmarks/bench_quality.py --quick              # 10 seeds
    python benchmarks/bench_quality.py --problems map2-forecast --seeds 20
    python benchmarks/bench_quality.py --rows planner enc   # only rows whose label
                                                             # contains one of these
Results merge into ``benchmarks/results/bench_quality.json`` (one entry per problem and
row, so partial runs add up).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from best_known import build  # noqa: E402  (same folder: one place for the problems)

import uah_jax
from uah_jax import optim
from uah_jax.plan import Encoding, decode_theta, encode, encoded_objective, lift_path
from uah_jax.study.problems import best_known

HERE = Path(__file__).parent
RESULTS = HERE / "results" / "bench_quality.json"
PROBLEMS = ("map1", "map2", "map2-forecast")
SN, ITERS, EVALS, N_WAYPOINTS = 50, 200, 20_000, 20
ENC = Encoding(5, "terrain")
TEMPERATURE = (1.0, 0.01)


@jax.jit
def _decode_and_lift(x, data):
    """E of each search vector, repaired like the planner's (``lift_path``)."""
    return jax.vmap(lambda t: lift_path(data.problem, decode_theta(t, data)))(x)


# ------------------------------------------------------------------------------ rows
# Each row is (label, group, batch(keys) -> (E [N, 2n], n_evals [N]), single(key)).


def registry_row(name, problem, encoded, **cfg):
    if encoded:
        data = encode(problem, ENC)
        obj, lo, hi = encoded_objective, data.lower, data.upper
    else:
        data, obj, lo, hi = problem, uah_jax.path_objective, problem.lower, problem.upper
    if name.endswith("+refine"):
        cfg.update(smooth=uah_jax.smooth_path_objective, temperature=TEMPERATURE,
                   refine_steps=100)
    dec = _decode_and_lift

    def batch(keys):
        r = optim.solve_many(name, keys, obj, lo, hi, data=data, colony_size=SN, **cfg)
        E = dec(r.best_x, data) if encoded else r.best_x
        return E, r.n_evals

    def single(key):
        return optim.solve(name, key, obj, lo, hi, data=data, colony_size=SN, **cfg).best_f

    return batch, single


def planner_row(problem, search_problem=None, **options):
    def batch(keys):
        r = uah_jax.plan_paths(keys, problem, search_problem=search_problem, **options)
        return r.E, r.n_evals

    def single(key):
        return uah_jax.plan_path(key, problem, search_problem=search_problem, **options).cost

    return batch, single


def evosax_row(peer, problem, encoded):
    from uah_jax.study import algorithms as study_algorithms
    from uah_jax.study.problems import StudyProblem

    if encoded:
        data = encode(problem, ENC)
        sp = StudyProblem("enc", encoded_objective, data.lower, data.upper, data, None,
                          problem)
    else:
        data = problem
        sp = StudyProblem("E", uah_jax.path_objective, problem.lower, problem.upper, problem,
                          None, problem)
    dec = _decode_and_lift

    def batch(keys):
        b = study_algorithms.run_algorithm(peer, sp, keys, EVALS)
        x = jnp.asarray(b.best_x)
        return (dec(x, data) if encoded else x), jnp.asarray(b.n_evals)

    def single(key):
        return batch(key[None])[0]

    return batch, single


def rows_for(name, problem, disc, have_evosax):
    rows = [("planner (default)", "planner", *planner_row(problem))]
    if disc is not None:
        rows.append(("planner (search disc_field, exact J)", "planner",
                     *planner_row(problem, disc)))
    for algo in optim.ALGORITHMS:
        rows.append((f"{algo} [paper: SN 50, 200 it]", "paper",
                     *registry_row(algo, problem, False, max_iter=ITERS)))
    for algo in ("abc", "cts-abc", "cts-abc-anchored"):
        rows.append((f"{algo} [20k evals]", "20k",
                     *registry_row(algo, problem, False, max_evals=EVALS)))
    for algo, limit in (("abc", 5), ("abc", 50), ("cts-abc", 5), ("cts-abc", 50),
                        ("cts-abc-anchored", 5), ("cts-abc-anchored", 50)):
        rows.append((f"{algo} [enc, limit {limit}, 20k]", "enc",
                     *registry_row(algo, problem, True, max_evals=EVALS, limit=limit)))
    if have_evosax:
        for peer in ("evosax-cmaes", "evosax-de", "evosax-pso"):
            for encoded in (False, True):
                tag = "enc" if encoded else "E"
                rows.append((f"{peer} [{tag}, 20k]", "peer",
                             *evosax_row(peer, problem, encoded)))
    return rows


# --------------------------------------------------------------------------- measure


def _block(x):
    return jax.block_until_ready(x)


def measure(problem, batch, single, keys, repeats):
    _block(batch(keys))  # compile (same shapes)
    t0 = time.perf_counter()
    E, n_evals = _block(batch(keys))
    per_seed = (time.perf_counter() - t0) / keys.shape[0]
    _block(single(keys[0]))
    ts = []
    for i in range(repeats):
        t0 = time.perf_counter()
        _block(single(keys[(i + 1) % keys.shape[0]]))
        ts.append(time.perf_counter() - t0)
    a = uah_jax.assess_many(problem, E)
    return a, np.asarray(n_evals), per_seed, statistics.median(ts)


def summarise(label, group, a, n_evals, per_seed, single_s, best):
    J = np.asarray(a.cost, np.float64)
    q25, q50, q75 = np.percentile(J, [25, 50, 75])
    return dict(
        label=label, group=group, seeds=int(J.shape[0]),
        success=float(np.mean(a.success)), feasible=float(np.mean(a.feasible)),
        clear=float(np.mean(a.clear)), sampled_success=float(np.mean(a.sampled_success)),
        median_J=float(q50), q25=float(q25), q75=float(q75),
        iqr=float(q75 - q25), min_J=float(J.min()),
        gap=None if best is None else float(q50 / best - 1.0),
        evals_median=float(np.median(n_evals)), evals_max=int(np.max(n_evals)),
        batch_s_per_seed=float(per_seed), single_s=float(single_s),
    )


def table(name, best, rows):
    head = (f"{'row':<44}{'success':>8}{'sampled':>8}{'median J':>11}{'IQR':>9}{'gap':>8}"
            f"{'evals':>8}{'s/seed':>8}{'single':>8}")
    out = [f"\n{name}  (best-known J: {'n/a' if best is None else f'{best:.1f}'})", head,
           "-" * len(head)]
    for r in rows:
        gap = "n/a" if r["gap"] is None else f"{100 * r['gap']:+.1f}%"
        sampled = r.get("sampled_success")
        sampled = "n/a" if sampled is None else f"{100 * sampled:.0f}%"
        out.append(f"{r['label']:<44}{100 * r['success']:>7.0f}%{sampled:>8}"
                   f"{r['median_J']:>11.0f}"
                   f"{r['iqr']:>9.0f}{gap:>8}{r['evals_median']:>8.0f}"
                   f"{r['batch_s_per_seed']:>8.3f}{r['single_s']:>8.3f}")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--quick", action="store_true", help="10 seeds")
    ap.add_argument("--problems", nargs="+", default=list(PROBLEMS), choices=PROBLEMS)
    ap.add_argument("--rows", nargs="*", default=None,
                    help="keep rows whose label or group contains one of these strings")
    ap.add_argument("--repeats", type=int, default=3, help="single solves timed (median)")
    args = ap.parse_args(argv)
    seeds = 10 if args.quick else args.seeds
    try:
        import evosax  # noqa: F401

        have_evosax = True
    except ImportError:
        have_evosax = False
        print("note: evosax is not installed (pip install -e '.[bench]'): peer rows skipped")
    keys = jax.random.split(jax.random.key(2026), seeds)
    results = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    results.setdefault("problems", {})
    for name in args.problems:
        problem, disc = build(name)
        best = best_known(name)
        done = []
        for label, group, batch, single in rows_for(name, problem, disc, have_evosax):
            if args.rows and not any(s in label or s == group for s in args.rows):
                continue
            try:
                a, n_evals, per_seed, single_s = measure(problem, batch, single, keys,
                                                         args.repeats)
            except Exception as e:  # a failing peer must not lose the other rows
                print(f"  {name}: {label}: FAILED: {type(e).__name__}: {e}", flush=True)
                continue
            row = summarise(label, group, a, n_evals, per_seed, single_s, best)
            done.append(row)
            entry = results["problems"].setdefault(name, {"best_known": best, "rows": {}})
            entry["best_known"] = best
            entry["rows"][label] = row
            save(results)
            print(f"  {name}: {label}: success {100 * row['success']:.0f}%, median J "
                  f"{row['median_J']:.0f}, {row['batch_s_per_seed']:.3f} s/seed, single "
                  f"{row['single_s']:.3f} s", flush=True)
            if best is not None and row["min_J"] < best - 1e-3:
                print(f"  note: {label} found J {row['min_J']:.2f} below the best-known "
                      f"{best:.2f}: rerun benchmarks/best_known.py")
        print(table(name, best, done), flush=True)
    print(f"\nwrote {RESULTS}")


def save(results):
    """Writes the merged results atomically (after every row, so partial runs count)."""
    results["machine"] = dict(platform=platform.platform(), cpus=os.cpu_count(),
                              jax=jax.__version__, device=str(jax.devices()[0]))
    results["date"] = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    tmp = RESULTS.with_suffix(".tmp")
    tmp.write_text(json.dumps(results, indent=1) + "\n")
    tmp.replace(RESULTS)


if __name__ == "__main__":
    main()
