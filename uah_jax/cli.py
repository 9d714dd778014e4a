"""The ``uah-jax`` command line.

Subcommands:

* ``uah-jax show SCENARIO [--out DIR] [--n N]``: cost breakdown of the straight S→T line
  and a PNG of the terrain, threats, S, T and that line.
* ``uah-jax forecast SCENARIO [--out DIR] [--seed S] [--particles P] [--horizon H]``:
  Monte Carlo threat forecast; writes the diffusion sequence (paper Fig. 19), the no-fly
  zone boundaries (Fig. 20) and sampled particle tracks.

``SCENARIO`` is a preset name (``map1``, ``map2``) or a scenario JSON file.
"""

from __future__ import annotations

import argparse
import os
import sys

__all__ = ["main", "load_scenario"]


def load_scenario(spec: str):
    """A preset by name, or a scenario JSON file by path."""
    from uah_jax import scenarios
    from uah_jax.scenario import Scenario

    if spec in scenarios.PRESETS:
        return scenarios.get(spec)
    if spec.endswith(".json") or os.path.exists(spec):
        if not os.path.exists(spec):
            raise SystemExit(f"uah-jax: scenario file not found: {spec}")
        return Scenario.from_json(spec)
    raise SystemExit(f"uah-jax: unknown scenario {spec!r}: use one of "
                     f"{sorted(scenarios.PRESETS)} or a .json file")


def straight_line(problem):
    """E of the straight S→T line (y and z linear in x)."""
    import jax.numpy as jnp

    n = problem.n_waypoints
    fr = jnp.arange(1, n + 1, dtype=jnp.float32) / (n + 1)
    s, t = problem.start, problem.target
    return jnp.concatenate([s[1] + fr * (t[1] - s[1]), s[2] + fr * (t[2] - s[2])])


def format_terms(problem, terms, total) -> str:
    """A small table: each term, its weight and its weighted contribution."""
    w = [float(v) for v in problem.weights] + [1.0, 1.0, 1.0]
    rows = [("f1 length (km)", terms.f1), ("f2 threat", terms.f2), ("f3 altitude (m)", terms.f3),
            ("g1 yaw penalty", terms.g1), ("g2 pitch penalty", terms.g2),
            ("g3 collision penalty", terms.g3)]
    out = [f"{'term':<22}{'value':>14}{'weight':>9}{'weighted':>14}", "-" * 59]
    for (name, v), wi in zip(rows, w):
        out.append(f"{name:<22}{float(v):>14.2f}{wi:>9.2f}{wi * float(v):>14.2f}")
    out.append("-" * 59)
    out.append(f"{'total J (eq. 19)':<22}{'':>14}{'':>9}{float(total):>14.2f}")
    return "\n".join(out)


def _show(args) -> int:
    import uah_jax
    from uah_jax.plot_paths import plot_scenario

    scenario = load_scenario(args.scenario)
    problem = uah_jax.make_problem(scenario, n_waypoints=args.n)
    E = straight_line(problem)
    terms = uah_jax.cost_terms(problem, E)
    total = uah_jax.path_cost(problem, E)
    print(f"scenario {scenario.name}: {len(scenario.threats)} threats, map "
          f"{scenario.extent[0]:g} x {scenario.extent[1]:g} km, terrain "
          f"{scenario.grid_shape[1]} x {scenario.grid_shape[0]} nodes")
    print(f"straight S->T line, n = {args.n} waypoints, "
          f"segment_samples = {problem.segment_samples}:")
    print(format_terms(problem, terms, total))
    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, f"{scenario.name}_show.png")
    fig = plot_scenario(scenario, paths=[uah_jax.decode(problem, E)],
                        labels=["straight S→T line"])
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="uah-jax", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    show = sub.add_parser("show", help="cost of the straight S->T line and a picture")
    show.add_argument("scenario", help="map1, map2 or a scenario .json file")
    show.add_argument("--out", default="out", help="output folder (default: out)")
    show.add_argument("--n", type=int, default=20, help="number of waypoints (default: 20)")
    show.set_defaults(func=_show)
    from uah_jax.threats.cli_forecast import add_forecast_parser

    add_forecast_parser(sub)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "show" and args.n < 1:
        raise SystemExit(f"uah-jax: --n (={args.n}) must be >= 1")
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
