"""The exposure–length trade-off of the strategies: does replanning buy efficiency at
equal safety?

    python benchmarks/bench_tradeoff.py                                 # Map 1, Map 2, crossing
    python benchmarks/bench_tradeoff.py --worlds 200 --coverages 0.5 0.8 0.95 0.99
    python benchmarks/bench_tradeoff.py --truth pursuit                 # a forecast that is wrong
    python benchmarks/bench_tradeoff.py --quick                 # a smoke run (*_quick files)

For each scenario (``map1``, ``map2``, ``crossing``: Map 1 with threats driving across
the corridor, :func:`uah_jax.scenarios.worlds.crossing`) it flies, in the same
``--worlds`` true worlds (:func:`uah_jax.mission.fly_many`, the driver's defaults):

* ``predict`` and ``replan`` at every forecast coverage of ``--coverages`` (the no-fly
  zones' probability mass, sec. 3.2.4: a lower coverage means smaller zones, shorter
  paths and more exposure);
* ``static`` and ``static-replan`` once (they plan against no forecast).

Per cell: the mean true exposure (minutes within R_max of a true threat, along the path
flown) and the mean length flown, each with its standard error, the replans, the share
of worlds whose every plan was a success, and the seconds per world. Then the question of
the paper: against ``predict`` at coverage 0.95, is there a ``replan`` setting whose
exposure is not higher (a paired Wilcoxon signed-rank test, Holm-corrected over the
settings, finds no significant increase, and the mean is not higher by more than one
standard error) and whose length is significantly shorter? The answer is printed with
its numbers.

``--truth`` flies worlds the forecast gets wrong (``"faster"``, ``"persistent"``,
``"pursuit"``; :data:`uah_jax.mission.TRUTHS`).

Resumable: each cell is written to ``--out`` (default
``benchmarks/results/tradeoff/``) as soon as it is flown, with the settings it was flown
with; a rerun with the same settings reads it back, a changed setting flies it again.
Writes ``benchmarks/results/bench_tradeoff.json`` (every cell) and one picture per
scenario, ``tradeoff_<scenario>_<truth>.png`` (length against exposure with 95 %
intervals; a line per strategy through its coverages).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax
import numpy as np

import uah_jax
from uah_jax.mission import (
    ManyMissions,
    fly_many,
    paired_comparison,
    truth_of,
    world_keys,
)
from uah_jax.study.timing import machine, write_json

HERE = os.path.dirname(__file__)
RESULTS = os.path.join(HERE, "results", "bench_tradeoff.json")
CELLS = os.path.join(HERE, "results", "tradeoff")
SCENARIOS = ("map1", "map2", "crossing")
REFERENCE = 0.95  # predict at the paper's coverage


def scenario(name: str):
    if name == "crossing":
        from uah_jax.scenarios import worlds

        return worlds.crossing()
    return uah_jax.scenarios.get(name)


def _settings(name, truth, strategy, coverage, worlds, seed) -> dict:
    return dict(scenario=name, truth=truth, strategy=strategy, coverage=coverage,
                worlds=worlds, seed=seed, version=1)


def _cell_path(folder, s: dict) -> str:
    cov = "none" if s["coverage"] is None else f"{s['coverage']:.3f}"
    return os.path.join(folder, f"{s['scenario']}_{s['truth']}_{s['strategy']}_{cov}.json")


def cell(folder, name, truth, strategy, coverage, worlds, seed) -> ManyMissions:
    """One cell, flown or read back (same settings)."""
    s = _settings(name, truth, strategy, coverage, worlds, seed)
    path = _cell_path(folder, s)
    if os.path.exists(path):
        with open(path) as f:
            d = json.load(f)
        if d.get("settings") == s:
            return ManyMissions.from_dict(d["result"])
    fopts = {**uah_jax.mission.default_forecast_options(),
             **({} if coverage is None else {"coverage": coverage})}
    t = time.perf_counter()
    r = fly_many(jax.random.key(seed), scenario(name), world_keys(seed, worlds),
                 strategy=strategy, forecast_options=fopts,
                 truth=None if truth == "model" else truth,
                 progress=lambda st, mx, done, n: (sys.stderr.write(
                     f"\r{name} {truth} {strategy} {coverage}: step {st}/{mx}, "
                     f"{done}/{n} arrived"), sys.stderr.flush()))
    sys.stderr.write(f"  ({time.perf_counter() - t:.0f} s)\n")
    os.makedirs(folder, exist_ok=True)
    write_json(path, dict(settings=s, result=r.to_dict()))
    return r


def _mean_se(v) -> tuple[float, float]:
    v = np.asarray(v, np.float64)
    return float(v.mean()), float(v.std(ddof=1) / np.sqrt(v.size)) if v.size > 1 else 0.0


def answer(cells: dict) -> dict:
    """Whether a replan setting matches predict@0.95's exposure with a shorter path."""
    ref = cells.get(("predict", REFERENCE))
    if ref is None:
        return dict(text=f"no predict cell at coverage {REFERENCE}")
    reps = {c: r for (s, c), r in cells.items() if s == "replan"}
    pw = {"predict@0.95": ref.per_world(),
          **{f"replan@{c:g}": r.per_world() for c, r in sorted(reps.items())}}
    cmp = paired_comparison(pw, baselines=["predict@0.95"],
                            metrics=["exposure_min", "length_km"])
    e_ref, e_se = _mean_se(ref.per_world()["exposure_min"])
    l_ref, _ = _mean_se(ref.per_world()["length_km"])
    found = []
    rows = []
    for c, r in sorted(reps.items()):
        e, se = _mean_se(r.per_world()["exposure_min"])
        ln, _ = _mean_se(r.per_world()["length_km"])
        te = cmp.comparison(f"replan@{c:g}", "predict@0.95", "exposure_min")
        tl = cmp.comparison(f"replan@{c:g}", "predict@0.95", "length_km")
        worse = (te["p_holm"] < 0.05 and e > e_ref) or e > e_ref + max(se, e_se)
        shorter = tl["p_holm"] < 0.05 and ln < l_ref
        rows.append(dict(coverage=c, exposure_min=e, length_km=ln,
                         exposure_p_holm=te["p_holm"], length_p_holm=tl["p_holm"],
                         not_worse=not worse, shorter=shorter))
        if not worse and shorter:
            found.append(c)
    if found:
        c = max(found)
        r = next(x for x in rows if x["coverage"] == c)
        text = (f"yes: replan at coverage {c:g} flies {l_ref - r['length_km']:.1f} km shorter "
                f"({r['length_km']:.1f} vs {l_ref:.1f} km, Holm p={r['length_p_holm']:.2g}) "
                f"at an exposure of {r['exposure_min']:.3f} min against predict@0.95's "
                f"{e_ref:.3f} (p={r['exposure_p_holm']:.2g})")
    else:
        text = (f"no: no replan setting flies significantly shorter than predict@0.95 "
                f"({l_ref:.1f} km) without more exposure ({e_ref:.3f} min)")
    return dict(text=text, rows=rows, found=found)


def picture(cells: dict, title: str, path: str) -> str:
    from uah_jax.plot.style import pyplot, save_figure

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.4), constrained_layout=True)
    cols = {"static": "tab:gray", "predict": "tab:blue", "replan": "tab:red",
            "static-replan": "tab:green"}
    for strat in ("static", "static-replan", "predict", "replan"):
        pts = sorted(((c if c is not None else -1), r) for (s, c), r in cells.items()
                     if s == strat)
        if not pts:
            continue
        xs, ys, xe, ye = [], [], [], []
        for c, r in pts:
            pw = r.per_world()
            m, se = _mean_se(pw["length_km"])
            e, ee = _mean_se(pw["exposure_min"])
            xs.append(m)
            ys.append(e)
            xe.append(1.96 * se)
            ye.append(1.96 * ee)
            if c >= 0:
                ax.annotate(f"{c:g}", (m, e), fontsize=7,
                            xytext=(3, 4) if strat == "predict" else (3, -11),
                            textcoords="offset points", color=cols[strat])
        ax.errorbar(xs, ys, xerr=xe, yerr=ye, fmt="o-" if len(xs) > 1 else "s",
                    color=cols[strat], label=strat, capsize=2, ms=4, lw=1)
    ax.set_xlabel("mean length flown (km)")
    ax.set_ylabel("mean true exposure (min within R_max)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    try:
        return save_figure(fig, path)
    finally:
        plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), choices=SCENARIOS)
    ap.add_argument("--coverages", nargs="+", type=float,
                    default=[0.5, 0.7, 0.8, 0.9, 0.95, 0.99])
    ap.add_argument("--worlds", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--truth", default="model",
                    help="how the true threats move: model, faster, persistent, pursuit")
    ap.add_argument("--out", default=CELLS, help="folder of the resumable cells")
    ap.add_argument("--quick", action="store_true", help="Map 1, 8 worlds, 0.8 and 0.95")
    a = ap.parse_args(argv)
    truth_of(None if a.truth == "model" else a.truth)  # a bad name fails before any work
    results, suffix = RESULTS, ""
    if a.quick:  # a smoke run: its own files, so it never overwrites the real figures
        a.scenarios, a.worlds, a.coverages = ["map1"], 8, [0.8, 0.95]
        results, suffix = RESULTS.replace(".json", "_quick.json"), "_quick"
        if a.out == CELLS:
            a.out = CELLS + "_quick"
    if REFERENCE not in a.coverages:
        a.coverages.append(REFERENCE)
    res = dict(machine=machine(), args=vars(a), scenarios={})
    for name in a.scenarios:
        cells = {}
        for strat in ("static", "static-replan"):
            cells[(strat, None)] = cell(a.out, name, a.truth, strat, None, a.worlds, a.seed)
        for cov in sorted(a.coverages):
            for strat in ("predict", "replan"):
                cells[(strat, cov)] = cell(a.out, name, a.truth, strat, cov, a.worlds, a.seed)
        ans = answer(cells)
        print(f"== {name} ({a.truth} worlds, {a.worlds} worlds per cell) ==")
        print(f"{'strategy':<14}{'coverage':>9}{'exposure min':>18}{'length km':>16}"
              f"{'replans':>9}{'plans ok':>10}{'s/world':>9}")
        rows = []
        for (strat, cov), r in cells.items():
            pw = r.per_world()
            e, ee = _mean_se(pw["exposure_min"])
            ln, le = _mean_se(pw["length_km"])
            s = r.summary()
            rows.append(dict(strategy=strat, coverage=cov, exposure_min=e, exposure_se=ee,
                             length_km=ln, length_se=le, replans=s["replans"],
                             plans_ok=s["plans_ok"], frac_exposed=s["frac_exposed"],
                             s_per_world=s["seconds_per_world"]))
            print(f"{strat:<14}{'-' if cov is None else f'{cov:g}':>9}"
                  f"{e:>10.3f} ± {ee:<5.3f}{ln:>9.1f} ± {le:<4.1f}{s['replans']:>9.2f}"
                  f"{s['plans_ok']:>10.0%}{s['seconds_per_world']:>9.2f}")
        print(ans["text"])
        png = picture(cells, f"{name}: {a.worlds} worlds ({a.truth}); labels: coverage",
                      os.path.join(HERE, "results", f"tradeoff_{name}_{a.truth}{suffix}.png"))
        print(f"wrote {png}")
        res["scenarios"][name] = dict(cells=rows, answer=ans)
        write_json(results, res)
        sys.stdout.flush()
    print(f"wrote {results}")


if __name__ == "__main__":
    main()
