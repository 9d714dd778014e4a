"""Light mutation testing: plant one plausible bug at a time, run the matching tests.

Each mutation is ``(name, file, old text, new text, tests)``, the tests files or pytest
node ids (``file::test``, to leave a file's slow tests out). On a scratch clone of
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
_WORLDS = ("tests/test_worlds.py",)
# test_planes' geometry tests (its planner runs are left out: minutes, and not needed)
_PLANES_QUICK = tuple(f"tests/plan/test_planes.py::{t}" for t in (
    "test_decode_st_is_a_rotation", "test_st_box_per_plane", "test_path_to_e_round_trip",
    "test_planes_option_and_refusals", "test_st_cost_equals_x_cost_along_plus_x"))
_TRACK = ("tests/mission/test_mission.py",)
_MANY = ("tests/mission/test_fly_many.py",)
# what the fly_many tests leave unpinned (its worlds are never exposed, none stops short)
_MANY_PINNED = ("tests/mission/test_fly_many_mutants.py", *_MANY)
_PAIRED = ("tests/mission/test_paired.py",)
_NEAR = ("tests/threats/test_near_zones.py",)
_NEAR_PINNED = ("tests/threats/test_near_zones_mutants.py", *_NEAR)  # points at slice times
_TRUTH = ("tests/mission/test_world_truth.py",)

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
      "wx, wy = waypoint_xy(problem, E[:n])\n"
      "    wz = jnp.concatenate([s[2:3], E[n:], g[2:3]])",
      "wx, wy = waypoint_xy(problem, E[n:])\n"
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
      "return colony.clip(scout_move(x_vir, state.x[other], phi), lower, upper), order",
      "return scout_move(x_vir, state.x[other], phi), order",
      _MOVES, "eq. 20: scouts' new sources not clipped"),
    M("roulette-side-left", "uah_jax/optim/colony.py",
      'side="right", method="compare_all")', 'side="left", method="compare_all")', _MOVES,
      "eq. 44: roulette may pick a zero-fitness source"),
    M("greedy-le", "uah_jax/optim/colony.py",
      "better = f_win < state.f", "better = f_win <= state.f", _MOVES,
      "greedy selection accepts ties (resets the trial counter)"),
    # --- planner quality --------------------------------------------------------------
    M("assess-clear-waypoints-only", "uah_jax/plan/_assess.py",
      "clear = sampled_clear & ~jnp.any(inside)", "clear = sampled_clear",
      ("tests/plan/test_assess_segments.py", *(
          f"tests/plan/test_assess_whole_path.py::test_a_{w}_clipped_between_two_samples"
          "_is_not_clear" for w in ("threat", "polygon"))),
      "assess: 'clear' reads only the sampled points, not the whole segments between them"),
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
    # --- scale-derived defaults (docs/model.md §11) ------------------------------------
    M("defaults-grid-cell-floor", "uah_jax/defaults.py",
      "by_nodes = math.ceil((max(h_nodes, w_nodes) - 1) / FORECAST_NODES)",
      "by_nodes = math.floor((max(h_nodes, w_nodes) - 1) / FORECAST_NODES)", _WORLDS,
      "defaults_for: the grid factor rounded down (more than FORECAST_NODES nodes a side)"),
    M("defaults-max-sigma-uncapped", "uah_jax/defaults.py",
      "lambda: float(sigma) * (min(math.sqrt((n_slices - 1) * dt), 1.0)",
      "lambda: float(sigma) * (math.sqrt((n_slices - 1) * dt)", _WORLDS,
      "defaults_for: the widest slice's sigma grows past 1 h (sigma is the 1 h width)"),
    M("defaults-crop-one-reach", "uah_jax/defaults.py",
      "need = (_CLOUD_PER_DISTANCE * fastest * horizon + 4.0 * obs) / gc + 2 * reach",
      "need = (_CLOUD_PER_DISTANCE * fastest * horizon + 4.0 * obs) / gc + reach", _WORLDS,
      "defaults_for: the crop grows by one kernel radius, not one each side"),
    # --- the rotated frame (eq. 1 on planes perpendicular to S→T, docs/model.md §2.2) ---
    M("planes-auto-45-excluded", "uah_jax/cost/problem.py",
      'return "x" if dx > 0 and abs(dy) <= dx else "st"',
      'return "x" if dx > 0 and abs(dy) < dx else "st"', _PLANES_QUICK,
      "resolve_planes: S→T at exactly 45 degrees from +x gets the st frame"),
    M("st-normal-mirrored", "uah_jax/cost/problem.py",
      "return problem.start[0] + a * ux - v * uy, problem.start[1] + a * uy + v * ux",
      "return problem.start[0] + a * ux + v * uy, problem.start[1] + a * uy - v * ux",
      _PLANES_QUICK, "eq. 1 rotated: offset along n = (u_y, -u_x) (the mirrored frame)"),
    M("st-path-to-e-offset-sign", "uah_jax/cost/problem.py",
      "along, h = rel @ u, rel @ np.array([-u[1], u[0]])",
      "along, h = rel @ u, rel @ np.array([u[1], -u[0]])", _PLANES_QUICK,
      "path_to_e (st frame): the offset read along -n (a carried plan flips sides)"),
    # --- the recorded track (mission driver) ------------------------------------------
    M("track-samples-floor", "uah_jax/mission/driver.py",
      "n = max(1, int(math.ceil((s1 - s0) / step_km - 1e-9)))",
      "n = max(1, int((s1 - s0) / step_km))", _TRACK,
      "Polyline.samples: points up to 2 track steps apart (count rounded down)"),
    M("track-samples-no-vertices", "uah_jax/mission/driver.py",
      "s = np.unique(np.concatenate([s, v]))", "s = np.unique(s)", _TRACK,
      "Polyline.samples: the waypoints passed are not on the track (corners cut)"),
    M("track-last-time-step-end", "uah_jax/mission/driver.py",
      "flown_t[-1] = state.t + (remaining / v if arrive else cfg.control_h)",
      "flown_t[-1] = state.t + cfg.control_h", _TRACK,
      "fly_step: the arrival at T timed at the end of the control step"),
    # --- the many-world driver --------------------------------------------------------
    M("many-world-key-shared", "uah_jax/mission/many.py",
      "worlds = [_World(state0._replace(world_key=wk), info0) for wk in wkeys]",
      "worlds = [_World(state0, info0) for wk in wkeys]", _MANY,
      "fly_many: every world of a chunk flies world 0's truth (key not replaced)"),
    M("many-replan-key-index", "uah_jax/mission/many.py",
      "keys.append(fl.plan_key(key, state.n_plans))",
      "keys.append(fl.plan_key(key, state.n_plans - 1))", _MANY,
      "fly_many: a replan solved with the previous plan's key (fly uses plan index n_plans)"),
    M("many-exposure-min-in-hours", "uah_jax/mission/many.py",
      "exposure_min=np.asarray(self.time_h, np.float64) * 60.0,",
      "exposure_min=np.asarray(self.time_h, np.float64),", _MANY_PINNED,
      "ManyMissions.per_world: exposure_min in hours (x 60 dropped)"),
    M("many-step-limit-complete", "uah_jax/mission/many.py",
      'w.status = "interrupted" if stop.is_set() else "step-limit"',
      'w.status = "interrupted" if stop.is_set() else "complete"', _MANY_PINNED,
      "fly_many: a world that ran out of control steps reported complete"),
    M("many-chunks-reversed", "uah_jax/mission/many.py",
      "                worlds.extend(results[ci])",
      "                worlds[:0] = results[ci]", _MANY,
      "fly_many: the chunks collected in reverse (world i's results under another key)"),
    M("paired-holm-skipped", "uah_jax/mission/paired.py",
      "adjusted = dict(zip(pair_list, holm([done[k][0].pvalue for k in pair_list])))",
      "adjusted = dict(zip(pair_list, [done[k][0].pvalue for k in pair_list]))", _PAIRED,
      "paired_comparison: p_holm is the raw p (no Holm correction)"),
    M("paired-ties-are-wins", "uah_jax/mission/paired.py",
      "wins=int(np.sum(d < -tol[m]))", "wins=int(np.sum(d <= tol[m]))", _PAIRED,
      "paired_comparison: ties counted as wins"),
    M("paired-z-orientation", "uah_jax/mission/paired.py",
      "z=r.z if x == s else -r.z", "z=r.z", _PAIRED,
      "paired_comparison: z of the pair's first orientation shown for both"),
    M("paired-se-ddof0", "uah_jax/mission/paired.py",
      "return float(np.std(a, ddof=1) / math.sqrt(a.size)) if a.size > 1 else 0.0",
      "return float(np.std(a, ddof=0) / math.sqrt(a.size)) if a.size > 1 else 0.0", _PAIRED,
      "paired_comparison: standard error from the population std (ddof=0)"),
    # --- the check's near pairs (forecast stages) -------------------------------------
    M("near-box-without-reach", "uah_jax/threats/forecast/stages.py",
      "r_lo = jnp.maximum(jnp.min(lr, axis=-1) - reach, o_lo[..., 0])\n"
      "        r_hi = jnp.minimum(jnp.max(lr, axis=-1) + reach, o_hi[..., 0])\n"
      "        c_lo = jnp.maximum(jnp.min(lc, axis=-1) - reach, o_lo[..., 1])\n"
      "        c_hi = jnp.minimum(jnp.max(lc, axis=-1) + reach, o_hi[..., 1])",
      "r_lo = jnp.maximum(jnp.min(lr, axis=-1), o_lo[..., 0])\n"
      "        r_hi = jnp.minimum(jnp.max(lr, axis=-1), o_hi[..., 0])\n"
      "        c_lo = jnp.maximum(jnp.min(lc, axis=-1), o_lo[..., 1])\n"
      "        c_hi = jnp.minimum(jnp.max(lc, axis=-1), o_hi[..., 1])", _NEAR,
      "near_pairs: the particles' box not grown by the kernel's reach"),
    M("near-no-slack-cell", "uah_jax/threats/forecast/stages.py",
      "close = (lb <= jnp.asarray(radius, f32)[:, None, None] + cell) & window[None]",
      "close = (lb <= jnp.asarray(radius, f32)[:, None, None]) & window[None]", _NEAR,
      "near_pairs: no one-cell slack on R_max (equivalent but for float32 round-off: the "
      "box distance is a lower bound of the zone's, so only a rounding tie can differ)"),
    M("near-window-one-slice", "uah_jax/threats/forecast/stages.py",
      "ts[None, :]) < 2.0) & valid[None, :]", "ts[None, :]) < 1.0) & valid[None, :]", _NEAR_PINNED,
      "near_pairs: slices within 1 (not 2) of a point's time"),
    M("near-distance-interp-flipped", "uah_jax/threats/forecast/stages.py",
      "d = jnp.where(both, d0 + fs[pi] * (d1 - d0), jnp.inf)",
      "d = jnp.where(both, d1 + fs[pi] * (d0 - d1), jnp.inf)", _NEAR,
      "_near_distance: the time interpolation weights swapped between the two slices"),
    # --- the true world (Truth) -------------------------------------------------------
    M("truth-pursuit-stream-1", "uah_jax/mission/world.py",
      "jax.random.uniform(jax.random.fold_in(sub, 2), (k,), jnp.float32) < truth.pursue",
      "jax.random.uniform(jax.random.fold_in(sub, 1), (k,), jnp.float32) < truth.pursue",
      _TRUTH, "Truth: pursuit drawn from the observation noise's stream (1, not 2)"),
    M("truth-turn-factor-unclipped", "uah_jax/threats/motion.py",
      "q_new = jnp.clip(q * turn_factor, 0.0, 1.0)", "q_new = q * turn_factor", _TRUTH,
      "Truth: turn probability (1 - p) x turn_factor not clipped to [0, 1]"),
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
            if not (root / t.split("::")[0]).is_file():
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
