"""``uah-jax show SCENARIO [--out DIR] [--n N]``: the cost of the straight S→T line and a
picture of the scenario.

Prints the scenario's size, then the cost breakdown (eq. 19: f1, f2, f3 and the
penalties g1–g3, each with its weight) of the straight S→T line with ``N`` waypoints
(:func:`uah_jax.straight_line`) and whether it is safe and flyable
(:func:`uah_jax.assess`: violations, closest approach to each threat), and writes
``DIR/<name>_show.png``: the terrain, the threats' R_max circles, S, T, the line and its
altitude profile (:func:`uah_jax.plot.plot_scenario`). The cost model is described in
``docs/model.md`` §5.
"""

from __future__ import annotations

import os

import jax
import numpy as np

from uah_jax.cli._common import (
    CliError,
    add_out_option,
    check_out_dir,
    command_parser,
    format_terms,
    load_scenario,
    write_png,
)
from uah_jax.cost.problem import decode, make_problem, straight_line
from uah_jax.cost.terms import cost_terms, path_cost
from uah_jax.plan import assess
from uah_jax.plot import plot_scenario

__all__ = ["add_parser", "run"]


@jax.jit
def _evaluate(problem, E):
    """The straight line's terms, J and assessment in one compiled program (run op by op
    they cost a small compilation per primitive, several seconds per scenario)."""
    return cost_terms(problem, E), path_cost(problem, E), assess(problem, E)


def add_parser(subparsers):
    """Adds ``show`` to ``subparsers`` (:func:`~uah_jax.cli._common.command_parser`)."""
    p = command_parser(subparsers, "show", __doc__,
                       help="cost of the straight S->T line and a picture")
    add_out_option(p, "out")
    p.add_argument("--n", type=int, default=20, help="number of waypoints (default: 20)")
    return p


def run(args) -> int:
    """Runs ``show`` for parsed ``args`` (``scenario``, ``out``, ``n``).

    Returns:
        0 on success.

    Raises:
        CliError: a bad ``--n``, scenario or output folder.
    """
    if args.n < 1:
        raise CliError(f"--n must be >= 1 (got {args.n})")
    scenario = load_scenario(args.scenario)
    check_out_dir(args.out)
    problem = make_problem(scenario, n_waypoints=args.n)
    E = straight_line(problem)
    terms, total, a = _evaluate(problem, E)
    print(f"scenario {scenario.name}: {len(scenario.threats)} threats, map "
          f"{scenario.extent[0]:g} x {scenario.extent[1]:g} km, terrain "
          f"{scenario.grid_shape[1]} x {scenario.grid_shape[0]} nodes")
    print(f"straight S->T line, n = {args.n} waypoints, "
          f"segment_samples = {problem.segment_samples}:")
    print(format_terms(problem, terms, total))
    verdict = "safe and flyable" if bool(a.success) else "NOT safe"
    print(f"assessment: {verdict} (feasible: {bool(a.feasible)}, clear of every R_max: "
          f"{bool(a.clear)}; yaw/pitch/collision violations: {int(a.yaw_violations)}/"
          f"{int(a.pitch_violations)}/{int(a.collisions)} points)")
    closest, hits = np.asarray(a.closest), np.asarray(a.intrusions)
    for t, gap, n in zip(scenario.threats, closest, hits):
        print(f"  {t.kind:<8} at ({t.x:g}, {t.y:g}) km: closest approach "
              f"{gap:+.1f} km from R_max {t.radius_km:g} km, {int(n)} points inside")
    nz = len(scenario.zones)  # the no-fly zones come after the threats' slots
    for i, (z, gap, n) in enumerate(zip(scenario.zones, closest[len(closest) - nz:],
                                        hits[len(hits) - nz:])):
        print(f"  zone {z.name or i!s:<4} ({z.kind}): closest approach {gap:+.1f} km from "
              f"its margin, {int(n)} points inside")
    waypoints = np.asarray(decode(problem, E))
    fig = plot_scenario(scenario, paths=[waypoints], labels=["straight S→T line"])
    path = write_png(fig, os.path.join(args.out, f"{scenario.name}_show.png"))
    print(f"wrote {path}")
    return 0
