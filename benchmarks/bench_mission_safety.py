"""Are the plans of whole missions safe along their whole flown path?

Flies ``--seeds`` missions per map with the driver's defaults (``strategy="replan"``, the
recommended planner, n = 16) and, for every pre-plan and replan, reports ``assess``'s
whole-path verdict (against the forecast field the plan was made on) beside an
independent dense terrain check of its waypoints (``tests/reference.py``: every half
cell, bilinear heights in NumPy), then the flown track's lowest height above the ground
and the true exposure.

    python benchmarks/bench_mission_safety.py                 # seeds 0-3, Map 1 and Map 2
    python benchmarks/bench_mission_safety.py --seeds 8 --maps map2

Prints a table and writes ``benchmarks/results/bench_mission_safety.json``.
"""

from __future__ import annotations

import argparse
import os
import sys

import jax
import numpy as np

import uah_jax
from uah_jax.study.timing import machine, write_json

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tests"))
from reference import bilinear_ref, ref_dense_check  # noqa: E402

RESULTS = os.path.join(HERE, "results", "bench_mission_safety.json")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--maps", nargs="+", default=["map1", "map2"])
    args = ap.parse_args(argv)
    out = {"machine": machine(), "maps": {}}
    print(f"{'map':<6}{'seed':>5}{'plans':>6}{'success':>9}{'terrain min m':>15}"
          f"{'track min m':>13}{'exposure min':>14}")
    for name in args.maps:
        sc = uah_jax.scenarios.get(name)
        h = np.asarray(sc.heights(), np.float64)
        cell, x0, y0 = sc.cell_km, sc.bounds[0], sc.bounds[2]
        rows = []
        for seed in range(args.seeds):
            m = uah_jax.fly(jax.random.key(seed), sc, strategy="replan")
            dense = [ref_dense_check(h, cell, x0, y0, np.asarray(p.waypoints), sc.uah.h_safe,
                                     sc.uah.speed_kmh, p.t0_h)["clearance"].min()
                     for p in m.plans]
            track = min(z - bilinear_ref(h, cell, x0, y0, x, y)
                        for x, y, z in np.asarray(m.track_xyz))
            row = dict(seed=seed, plans=len(m.plans),
                       success=[bool(p.success) for p in m.plans],
                       dense_terrain_min_m=float(min(dense)), track_min_above_ground_m=track,
                       exposure_min=60.0 * float(m.exposure.get("time_h", 0.0)))
            rows.append(row)
            print(f"{name:<6}{seed:>5}{row['plans']:>6}"
                  f"{sum(row['success']):>5}/{row['plans']:<3}"
                  f"{row['dense_terrain_min_m']:>15.2f}{track:>13.1f}"
                  f"{row['exposure_min']:>14.2f}", flush=True)
        n = sum(r["plans"] for r in rows)
        ok = sum(sum(r["success"]) for r in rows)
        out["maps"][name] = dict(rows=rows, plans=n, successes=ok)
        print(f"{name}: {ok} of {n} plans whole-path safe; lowest dense terrain clearance "
              f"{min(r['dense_terrain_min_m'] for r in rows):.2f} m above H_safe")
    write_json(RESULTS, out)
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
