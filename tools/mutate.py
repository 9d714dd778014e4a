"""Light mutation testing: plant one plausible bug at a time, run the matching tests.

Each mutation is ``(name, file, old text, new text, test files)``. On a scratch clone of
the repository's committed HEAD (so work in progress in the working tree is neither
used nor touched), the script checks every mutation's old text occurs exactly once in
its file (a refactor that moves the text makes the script fail loudly instead of
silently planting nothing), runs the mutations' test files once unmutated (they must
pass), then for each mutation writes the new text, runs its test files with
``pytest -x -q`` under a timeout, restores the file and records which test, if any,
failed. It prints a table and the kill rate, and can write the results as JSON.

Usage::

    .venv/bin/python tools/mutate.py                     # all mutations
    .venv/bin/python tools/mutate.py --only yaw-outgoing missile-d_o-2d
    .venv/bin/python tools/mutate.py --list
    .venv/bin/python tools/mutate.py --timeout 900 --json mutants.json

Not a test: it is outside the default test run and takes a while (one pytest run per
mutation; ``--timeout`` seconds at most each).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Mutation:
    name: str
    file: str
    old: str
    new: str
    tests: tuple[str, ...]
    what: str


M = Mutation
_COST = ("tests/cost/test_cost.py",)
_MOVES = ("tests/optim/test_optim_moves.py",)
_MOTION = ("tests/threats/test_motion_steps.py", "tests/threats/test_motion.py")

MUTATIONS: tuple[Mutation, ...] = (
    # --- cost (eqs. 19-37) ---------------------------------------------------------
    M("missile-d_o-2d", "uah_jax/cost/terms.py",
      "do2 = d2 + dz * dz", "do2 = d2 + 0.0 * dz * dz", _COST,
      "eq. 26: d_o from the horizontal distance only"),
    M("yaw-outgoing", "uah_jax/cost/terms.py",
      "phi_max = jnp.minimum(problem.turn_coef * h_len[:-1], problem.max_turn_rad)",
      "phi_max = jnp.minimum(problem.turn_coef * h_len[1:], problem.max_turn_rad)", _COST,
      "eq. 32: phi_max from the outgoing segment"),
    M("pitch-no-abs", "uah_jax/cost/terms.py",
      "return yaw, jnp.abs(dz) * 1e-3 - lim, lim", "return yaw, dz * 1e-3 - lim, lim", _COST,
      "eq. 34: |alpha| without the absolute value (descents never violate)"),
    M("f1-drops-last-segment", "uah_jax/cost/terms.py",
      "f1 = jnp.sum(q.seg)", "f1 = jnp.sum(q.seg[:-1])", _COST,
      "eq. 21: sum over k = 1..n segments (drops the last)"),
    M("E-y-z-swapped", "uah_jax/cost/problem.py",
      "wy = jnp.concatenate([s[1:2], E[:n], g[1:2]])\n"
      "    wz = jnp.concatenate([s[2:3], E[n:], g[2:3]])",
      "wy = jnp.concatenate([s[1:2], E[n:], g[1:2]])\n"
      "    wz = jnp.concatenate([s[2:3], E[:n], g[2:3]])", _COST,
      "eq. 1: y and z halves of E swapped"),
    M("d_min-clamp-missing", "uah_jax/cost/terms.py",
      "d2 = jnp.maximum(d2raw, problem.d_min**2)", "d2 = d2raw + 0.0 * problem.d_min", _COST,
      "eqs. 25-27: no lower clamp of d_b (1/d_b blows up inside a zone)"),
    M("f3-threshold-without-h_safe", "uah_jax/cost/terms.py",
      "above = step(z_wp - h_wp - problem.h_safe - problem.h_con, _ALT_SCALE_M)",
      "above = step(z_wp - h_wp - problem.h_con, _ALT_SCALE_M)", _COST,
      "eq. 29: threshold z - H_t <= H_con (H_safe dropped)"),
    # --- motion (eqs. 2-16) ---------------------------------------------------------
    M("position-cos-sin-swapped", "uah_jax/threats/motion.py",
      "nx = x + v * cos8[h_new] * params.dt\n    ny = y + v * sin8[h_new] * params.dt",
      "nx = x + v * sin8[h_new] * params.dt\n    ny = y + v * cos8[h_new] * params.dt",
      _MOTION, "eq. 16 (second): cos and sin swapped"),
    M("turn-probs-swapped", "uah_jax/threats/motion.py",
      "raw = jnp.stack([q / 6.0, q / 3.0, p, q / 3.0, q / 6.0])",
      "raw = jnp.stack([q / 3.0, q / 6.0, p, q / 6.0, q / 3.0])", _MOTION,
      "eq. 2: (1-p)/3 and (1-p)/6 swapped between 45 and 90 degrees"),
    M("motion-roulette-side", "uah_jax/threats/motion.py",
      "idx = jnp.minimum(jnp.sum((cum_n <= u).astype(jnp.int32)), 4)",
      "idx = jnp.minimum(jnp.sum((cum_n < u).astype(jnp.int32)), 4)", _MOTION,
      "eq. 12: roulette counts cum < u (a zero-probability candidate at its boundary)"),
    M("xi_t-sign", "uah_jax/threats/motion.py",
      "xi_t = (math.pi - jnp.arctan2(dh_km, v * params.dt)) / math.pi",
      "xi_t = (math.pi + jnp.arctan2(dh_km, v * params.dt)) / math.pi", _MOTION,
      "eq. 16 (first): Xi_t with the slope's sign flipped (uphill speeds up)"),
    M("pi_v-swapped", "uah_jax/threats/motion.py",
      "pi_v = jnp.where(v >= params.mean_speed, params.tau1, params.tau2)",
      "pi_v = jnp.where(v >= params.mean_speed, params.tau2, params.tau1)", _MOTION,
      "eqs. 6-8: tau1 / tau2 swapped"),
    # --- forecast, diffusion, distances ---------------------------------------------
    M("forecast-t-frozen", "uah_jax/threats/forecast/stages.py",
      "t = t0 + s.astype(jnp.float32) * params.dt[0]",
      "t = t0 + 0.0 * s.astype(jnp.float32) * params.dt[0]",
      ("tests/threats/test_forecast_tracks.py",),
      "eq. 16: every simulated step sees t = t0"),
    M("kernel-manhattan", "uah_jax/threats/diffusion.py",
      "return xp.hypot(i[:, None], i[None, :]) * cell_km",
      "return (xp.abs(i[:, None]) + xp.abs(i[None, :])) * cell_km",
      ("tests/threats/test_forecast_kernels.py", "tests/threats/test_forecast_params.py"),
      "eq. 18: diagonal step length |i| + |j| instead of sqrt(i^2 + j^2)"),
    M("kernel-normalised-by-max", "uah_jax/threats/diffusion.py",
      "g = g / jnp.sum(g, axis=(-2, -1), keepdims=True)",
      "g = g / jnp.max(g, axis=(-2, -1), keepdims=True)",
      ("tests/threats/test_forecast_kernels.py", "tests/threats/test_forecast_params.py"),
      "eq. 17: per-slice kernel scaled to peak 1 instead of sum 1"),
    M("distance-exact-off-by-one", "uah_jax/threats/distance.py",
      "exact = (r1 < r0) | ((r0 >= a) & (r1 < a + win))",
      "exact = (r1 < r0) | ((r0 >= a) & (r1 <= a + win))",
      ("tests/threats/test_distance.py",),
      "windowed distance transform: exactness flag off by one row"),
    M("zone-table-exact-off-by-one", "uah_jax/threats/distance.py",
      "exact = (zr1 < zr0) | ((zr0 >= a) & (zr1 < a + wr))",
      "exact = (zr1 < zr0) | ((zr0 >= a) & (zr1 <= a + wr))",
      ("tests/threats/test_distance.py",),
      "forecast distance table: exactness flag off by one row"),
    # --- optimisers (eqs. 38-49) ----------------------------------------------------
    M("abc-k-may-equal-i", "uah_jax/optim/abc.py",
      "k = bits.other(src, sn)", "k = bits.randint(src.shape, sn)", _MOVES,
      "eq. 40: neighbour k drawn with k = i allowed"),
    M("abc-scout-strict", "uah_jax/optim/abc.py",
      "& (state.trials[s] >= params.limit)", "& (state.trials[s] > params.limit)",
      _MOVES, "eq. 45 (ABC): scout when trials > limit"),
    M("cts-scout-strict", "uah_jax/optim/cts_abc.py",
      "fired = state.trials >= params.limit", "fired = state.trials > params.limit",
      _MOVES, "eq. 45 (CTS-ABC): scout when trials > limit"),
    M("cts-omega-plus-one", "uah_jax/optim/cts_abc.py",
      "omega = t.astype(dtype) / config.n_iter",
      "omega = (t.astype(dtype) + 1) / config.n_iter", _MOVES,
      "eq. 42: omega = (t + 1)/T"),
    M("cts-scout-unclipped", "uah_jax/optim/cts_abc.py",
      "new = colony.clip(scout_move(x_vir, state.x[other], phi), lower, upper)",
      "new = scout_move(x_vir, state.x[other], phi)",
      _MOVES, "eq. 20: scouts' new sources not clipped"),
    M("roulette-side-left", "uah_jax/optim/colony.py",
      'side="right")', 'side="left")', _MOVES,
      "eq. 44: roulette may pick a zero-fitness source"),
    M("greedy-le", "uah_jax/optim/colony.py",
      "better = allowed & (fv < state.f)", "better = allowed & (fv <= state.f)", _MOVES,
      "greedy selection accepts ties (resets the trial counter)"),
    # --- planner quality --------------------------------------------------------------
    M("assess-clear-waypoints-only", "uah_jax/plan/_assess.py",
      "clear = ~jnp.any(inside)",
      "clear = ~jnp.any(inside[:, :problem.n_waypoints])",
      ("tests/plan/test_assess_segments.py", "tests/plan/test_assess.py"),
      "assess: 'clear' ignores the points inside segments"),
    M("encoding-harmonics-from-0", "uah_jax/plan/encodings.py",
      "np.sin(np.pi * np.arange(1, H + 1)[:, None] * s[None, :])",
      "np.sin(np.pi * np.arange(0, H)[:, None] * s[None, :])", ("tests/plan/test_plan.py",),
      "sine encoding: harmonics h = 0..H-1 (h = 0 is a dead coefficient)"),
    # --- replanning driver ----------------------------------------------------------
    M("warning-inside-the-zone-only", "uah_jax/mission/driver.py",
      "conflict = (m_new <= 0.0) & valid[None, :]",
      "conflict = (m_new <= -1.0) & valid[None, :]",
      ("tests/mission/test_mission.py",),
      "warning check: the rest of the plan warns only 1 km inside R_max"),
)


def _check_unique(root: Path, muts) -> None:
    bad = []
    for m in muts:
        text = (root / m.file).read_text()
        n = text.count(m.old)
        if n != 1:
            bad.append(f"{m.name}: old text found {n} times in {m.file} (must be exactly 1)")
        if m.old == m.new:
            bad.append(f"{m.name}: old and new text are equal")
        for t in m.tests:
            if not (root / t).is_file():
                bad.append(f"{m.name}: test file {t} does not exist")
    if bad:
        raise SystemExit("mutate: mutation list out of date:\n  " + "\n  ".join(bad))


_FAILED = re.compile(r"^(?:FAILED|ERROR) (\S+)", re.M)


def _run_tests(root: Path, python: str, tests, timeout: float):
    env = dict(os.environ, PYTHONPATH=str(root), JAX_PLATFORMS="cpu",
               PYTHONDONTWRITEBYTECODE="1")
    cmd = [python, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests]
    t0 = time.time()
    try:
        proc = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True,
                              timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", "", time.time() - t0
    out = proc.stdout + proc.stderr
    if proc.returncode == 0:
        return "passed", "", time.time() - t0
    hit = _FAILED.findall(out)
    return "failed", (hit[0] if hit else out.strip().splitlines()[-1][:120]), time.time() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repo", default=str(REPO), help="repository to clone (its HEAD)")
    ap.add_argument("--python", default=None, help="interpreter (default: the repo's .venv)")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per pytest run")
    ap.add_argument("--only", nargs="*", default=None, help="mutation names to run")
    ap.add_argument("--list", action="store_true", help="list the mutations and exit")
    ap.add_argument("--no-baseline", action="store_true",
                    help="skip the unmutated run of the test files")
    ap.add_argument("--json", default=None, help="write the results to this file")
    args = ap.parse_args(argv)

    muts = MUTATIONS
    if args.only:
        names = {m.name for m in MUTATIONS}
        unknown = sorted(set(args.only) - names)
        if unknown:
            raise SystemExit(f"mutate: unknown mutation(s) {unknown}")
        muts = tuple(m for m in MUTATIONS if m.name in args.only)
    if args.list:
        for m in muts:
            print(f"{m.name:30s} {m.file:32s} {m.what}")
        return 0
    repo = Path(args.repo).resolve()
    python = args.python or str(repo / ".venv" / "bin" / "python")

    with tempfile.TemporaryDirectory(prefix="uah_mutate_") as tmp:
        root = Path(tmp) / "repo"
        subprocess.run(["git", "clone", "--quiet", "--no-hardlinks", str(repo), str(root)],
                       check=True)
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, check=True,
                              capture_output=True, text=True).stdout.strip()
        _check_unique(root, muts)
        probe = subprocess.run([python, "-c", "import uah_jax; print(uah_jax.__file__)"],
                               cwd=root, env=dict(os.environ, PYTHONPATH=str(root)),
                               capture_output=True, text=True, check=True).stdout.strip()
        if not Path(probe).resolve().is_relative_to(root.resolve()):
            raise SystemExit(f"mutate: the clone's uah_jax is not the one imported ({probe})")
        print(f"mutate: scratch clone of {repo} at {head} in {root}", flush=True)

        if not args.no_baseline:
            files = sorted({t for m in muts for t in m.tests})
            status, test, secs = _run_tests(root, python, files, args.timeout * 2)
            print(f"baseline ({len(files)} files): {status} in {secs:.0f}s {test}", flush=True)
            if status != "passed":
                raise SystemExit("mutate: the unmutated tests do not pass; fix that first")

        rows = []
        for m in muts:
            path = root / m.file
            original = path.read_text()
            path.write_text(original.replace(m.old, m.new, 1))
            try:
                status, test, secs = _run_tests(root, python, m.tests, args.timeout)
            finally:
                path.write_text(original)
            result = {"passed": "survived", "failed": "killed", "timeout": "timeout"}[status]
            rows.append(dict(name=m.name, file=m.file, what=m.what, result=result,
                             test=test, seconds=round(secs, 1)))
            print(f"  {m.name:30s} {result:9s} {secs:6.0f}s  {test}", flush=True)
        clean = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=root, capture_output=True, text=True).stdout.strip()
        if clean:
            raise SystemExit(f"mutate: the clone was not restored:\n{clean}")

    killed = sum(r["result"] == "killed" for r in rows)
    print()
    print("| mutation | file | result | by |\n|---|---|---|---|")
    for r in rows:
        print(f"| {r['name']} ({r['what']}) | {r['file']} | {r['result']} | {r['test'] or '—'} |")
    print(f"\nkilled {killed} of {len(rows)} ({100.0 * killed / max(len(rows), 1):.0f} %) "
          f"at {head}; survivors: "
          + (", ".join(r["name"] for r in rows if r["result"] != "killed") or "none"))
    if args.json:
        Path(args.json).write_text(json.dumps(dict(head=head, rows=rows), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
