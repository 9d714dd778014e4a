"""``uah-jax bench [--problems ...] [--algos ...] [--seeds N] [--evals E] [--out DIR]``:
the many-seed comparison study.

Runs every (problem, algorithm) cell with ``N`` seeds in one compiled batch at an equal
budget of ``E`` evaluations per seed (:func:`uah_jax.study.run`), showing one progress line
per cell, and writes into ``DIR`` the per-cell raw results (``cells/``), ``summary.md``,
``summary.csv``, ``pairwise.csv`` (Mann-Whitney U and Wilcoxon signed-rank with Holm
correction), ``results.json`` and the pictures (convergence bands, final-value box plots,
success rates, the best path of each algorithm). Rerunning the same command skips the
finished cells. Each batch of seeds is split over the devices: by default (``--devices
auto``) every visible device, and on a CPU one device per core (the process's CPU
affinity; XLA runs most of a program on one thread per device, so this is what uses all
cores). ``--devices 1`` runs on one device; ``XLA_FLAGS=--xla_force_host_platform_device_count=N``
set by the user is left alone.
"""

from __future__ import annotations

from uah_jax.cli._common import (
    CliError,
    add_out_option,
    check_out_dir,
    command_parser,
    load_scenario,
    one_line,
)

__all__ = ["add_parser", "run"]


def add_parser(subparsers):
    """Adds ``bench`` to ``subparsers`` (:func:`~uah_jax.cli._common.command_parser`)."""
    from uah_jax.study import DEFAULT_ALGORITHMS, DEFAULT_EVALS, DEFAULT_PROBLEMS, DEFAULT_SEEDS

    p = command_parser(subparsers, "bench", __doc__,
                       help="many-seed comparison study of the optimisers", scenario=False)
    p.add_argument("--problems", nargs="+", default=list(DEFAULT_PROBLEMS), metavar="P",
                   help="problems: " + ", ".join(DEFAULT_PROBLEMS) + " or scenario .json "
                   "files (default: all of those names)")
    p.add_argument("--algos", nargs="+", default=list(DEFAULT_ALGORITHMS), metavar="A",
                   help="algorithms: " + ", ".join(DEFAULT_ALGORITHMS) + " (default: all)")
    p.add_argument("--seeds", type=int, default=DEFAULT_SEEDS,
                   help=f"seeds per cell (default: {DEFAULT_SEEDS})")
    p.add_argument("--evals", type=int, default=DEFAULT_EVALS,
                   help=f"evaluations per seed (default: {DEFAULT_EVALS})")
    p.add_argument("--seed", type=int, default=0, help="base PRNG seed (default: 0)")
    p.add_argument("--n", type=int, default=20, help="waypoints of the path problems (20)")
    p.add_argument("--dim", type=int, default=30, help="dimension of the test functions (30)")
    p.add_argument("--devices", default="auto",
                   help="shard seeds over devices: 'auto' (default: all; on a CPU one per "
                   "core), 'all' or a number")
    p.add_argument("--no-pictures", action="store_true", help="tables only")
    add_out_option(p, "uah_bench")
    return p


def run(args) -> int:
    """Runs ``bench`` for parsed ``args``.

    Returns:
        0 on success.

    Raises:
        CliError: an unknown problem or algorithm, a bad size, or an output folder that
            cannot be written.
    """
    import os

    from uah_jax import study

    for name, v, lo in (("--seeds", args.seeds, 1), ("--evals", args.evals, 150),
                        ("--n", args.n, 1), ("--dim", args.dim, 2)):
        if v < lo:
            raise CliError(f"{name} must be >= {lo} (got {v})")
    known = set(study.DEFAULT_ALGORITHMS)
    bad = [a for a in args.algos if a not in known]
    if bad:
        raise CliError(f"unknown algorithm(s) {bad}: use any of {list(study.DEFAULT_ALGORITHMS)}")
    for p in args.problems:
        if p.endswith(".json"):
            if not os.path.isfile(p):
                raise CliError(f"problem file {p!r} not found")
            load_scenario(p)  # every file read and checked before any cell runs
        elif p not in study.DEFAULT_PROBLEMS:
            raise CliError(f"unknown problem {p!r}: use any of {list(study.DEFAULT_PROBLEMS)} "
                           "or a scenario .json file")
    devices = args.devices
    if devices == "auto":
        devices = _auto_devices()
    elif devices != "all":
        try:
            devices = int(devices)
        except ValueError:
            raise CliError(f"--devices must be 'auto', 'all' or a number "
                           f"(got {devices!r})") from None
        import jax

        if not 1 <= devices <= len(jax.devices()):
            raise CliError(f"--devices must be in [1, {len(jax.devices())}] (got {devices})")
    check_out_dir(args.out)
    try:
        result = study.run(args.problems, args.algos, seeds=args.seeds, evals=args.evals,
                           out=args.out, seed=args.seed, n_waypoints=args.n, dim=args.dim,
                           devices=devices, pictures=not args.no_pictures)
    except (OSError, ValueError, TypeError) as e:  # a scenario .json that does not load
        raise CliError(one_line(e)) from None
    print((result.out / "summary.md").read_text())
    for f in result.files:
        print(f"wrote {f}")
    return 0


def _auto_devices():
    """``"all"`` after giving the CPU backend one device per core (when JAX has not
    started yet and the user set no device count), or ``None`` with one device."""
    import os

    import jax
    from jax._src import xla_bridge

    flags = os.environ.get("XLA_FLAGS", "")
    if (not xla_bridge.backends_are_initialized()
            and "xla_force_host_platform_device_count" not in flags
            and jax.config.jax_num_cpu_devices in (-1, None)):
        try:
            cores = len(os.sched_getaffinity(0))
        except AttributeError:  # not on Linux
            cores = os.cpu_count() or 1
        jax.config.update("jax_num_cpu_devices", max(1, cores))
    return "all" if len(jax.devices()) > 1 else None
