"""The predict–plan–warn–replan loop of the paper's Fig. 2 (sec. 3, sec. 5).

:func:`fly` is a thin Python loop over simulated time around jitted pure functions
(the forecast, the planner's solve, ``assess``, the world step, the warning check):

1. **pre-plan**: predict the threats from their states at ``t = 0`` (the scenario's
   threats) and plan S → T;
2. **fly** one control step (default one forecast slice, 2 simulated minutes) at the
   UAH's constant speed along the plan; the true threats move (one realisation of the
   motion model from a separate world key, :mod:`uah_jax.mission.world`);
3. **observe** them (position noise ``obs_sigma_km``, intentions known) and refresh the
   forecast's zones from the observation every ``predict_every`` steps, with the same
   number of slices as the pre-plan's (its horizon reaches past the pre-plan's arrival
   at T), computed only up to just past the plan's arrival (``forecast_zones(live_h=)``;
   a replan first extends it to the whole horizon, same key); the distance table is
   computed only when a plan is made;
4. **warn**: if a point of the rest of the plan, timed at the UAH's speed, comes within
   a threat's R_max (or a no-fly zone's margin) of the newest forecast's zones
   (``d_b <= R_max`` at its arrival time) within ``lookahead_h`` (default: the whole
   rest) — with ``warn="new"`` (default) only where that conflict is new or deeper than
   in the field the plan was made against (the plan "meets a changed zone") — record a
   collision warning point at the current position and **replan** from it to T with the
   same n: the new forecast, start and time reach the compiled solve as data, so
   nothing recompiles;
5. stop at T (or at ``max_steps``); the :class:`~uah_jax.mission.Mission` record holds
   every plan, warning, cost breakdown, the flown track, the true threat tracks and the
   **true exposure** (:mod:`uah_jax.mission._exposure`).

A scenario's static no-fly zones (``Scenario.zones``, ``docs/model.md`` §10.5) are part
of every field a plan is made against and the warning check reads (``add_zones`` on the
forecast's or the static threats' field, the same polygon arrays at every refresh, so
the shapes stay fixed), and of the true exposure; the record's per-threat arrays run
over the K threats and then the Z zones (``docs/model.md`` §7).

Strategies (same world key → same true threats):
``"static"``: plan once against the threats' initial positions as static threats;
``"predict"``: plan once against the forecast; ``"replan"``: the paper (forecast +
warnings + replanning); ``"static-replan"``: static threats at the newest observation,
replanning whenever the rest of the plan enters one.

The planner is a parameter: any ``planner(key, problem) -> PlanOutcome`` (see
:func:`recommended_planner`, the default, around :func:`uah_jax.plan_path`, and
:func:`optim_planner` around :func:`uah_jax.optim.solve`).
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from uah_jax import optim
from uah_jax._clock import CompileClock
from uah_jax.cost import decode, make_problem, path_objective
from uah_jax.mission import world as _world
from uah_jax.mission._exposure import exposure as _exposure
from uah_jax.mission.record import Mission, PlanRecord
from uah_jax.plan import assess
from uah_jax.scenario import THREAT_KINDS, Scenario
from uah_jax.threats import _forecast
from uah_jax.threats.field import StaticField
from uah_jax.threats.motion import ThreatState, initial_states
from uah_jax.threats.polygons import PolygonField, polygon_field, stack_fields, zone_edges
from uah_jax.threats.slots import threat_slots

__all__ = ["fly", "STRATEGIES", "WARNINGS", "PlanOutcome", "optim_planner",
           "recommended_planner", "default_forecast_options"]

#: The strategies :func:`fly` compares (``docs/model.md``, replanning driver).
STRATEGIES = ("static", "predict", "replan", "static-replan")


class PlanOutcome(NamedTuple):
    """What a planner returns.

    Attributes:
        E: ``[2n]`` the plan (eq. 1).
        history: ``[T]`` best-so-far cost per iteration.
        converged_at: iterations to converge.
        n_evals: objective evaluations.
    """

    E: Any
    history: Any
    converged_at: Any
    n_evals: Any


def optim_planner(algo: str = "cts-abc-anchored", *, objective=path_objective,
                  **options) -> Callable:
    """A planner around :func:`uah_jax.optim.solve` (any registry algorithm).

    Args:
        algo: a name of :data:`uah_jax.optim.ALGORITHMS`.
        objective: the ``objective(E, problem)`` to minimise (module-level function).
        **options: the algorithm's options (``colony_size``, ``max_iter``, ``limit``, ...).

    Returns:
        ``planner(key, problem) -> PlanOutcome``.
    """
    if algo not in optim.ALGORITHMS:
        raise ValueError(f"`algo` (={algo!r}) must be one of {sorted(optim.ALGORITHMS)}")

    def planner(key, problem):
        r = optim.solve(algo, key, objective, problem.lower, problem.upper, data=problem,
                        **options)
        return PlanOutcome(r.best_x, r.history, r.converged_at, r.n_evals)

    planner.algo = algo
    planner.options = dict(options)
    return planner


def recommended_planner(**options) -> Callable:
    """A planner around the recommended :func:`uah_jax.plan_path` (its options:
    ``colony_size``, ``max_evals``, ``restarts``, ...).

    Returns:
        ``planner(key, problem) -> PlanOutcome`` (iterations to converge from its
        history, as :func:`uah_jax.optim.converged_at`).
    """
    from uah_jax.plan import plan_path

    def planner(key, problem):
        r = plan_path(key, problem, **options)
        return PlanOutcome(r.E, r.history, optim.converged_at(r.history), r.n_evals)

    planner.algo = "plan_path"
    planner.options = dict(options)
    return planner


def default_forecast_options() -> dict:
    """The forecast options :func:`fly` uses unless told otherwise."""
    return dict(particles=256)


_assess = jax.jit(assess)


@jax.jit
def _field_margins(field, x, y, t):
    """``[K + Z, P]`` km: ``d_b - R_max`` of every slot of a threat field at the points
    (+inf for inactive slots)."""
    d2, _ = field.sample(x, y, t)
    margin = jnp.sqrt(d2) - field.radius[:, None]
    return jnp.where(field.active[:, None], margin, jnp.inf)


@jax.jit
def _forecast_margins(fc, zone_f, x, y, t):
    """``[K + Z, P]`` km: ``d_b - R_max`` against a forecast's zones (exact point-to-zone
    distances, :meth:`~uah_jax.threats.Forecast.distance_at`; no distance table) and the
    scenario's polygon zones (``zone_f``, or ``None``)."""
    m = fc.distance_at(x, y, t) - fc.radius[:, None]
    if zone_f is not None:
        m = jnp.concatenate([m, _field_margins(zone_f, x, y, t)], axis=0)
    return m


#: The collision-warning criteria of :func:`fly` (``docs/model.md`` §7).
WARNINGS = ("new", "any")


class _Path(NamedTuple):
    pts: np.ndarray  # [n+2, 3]
    cum: np.ndarray  # [n+2] 3-D arc length, km

    @property
    def length(self) -> float:
        return float(self.cum[-1])

    def at(self, s):
        """Points ``[..., 3]`` at arc lengths ``s`` km (clamped to the path)."""
        s = np.clip(np.asarray(s, np.float64), 0.0, self.length)
        i = np.clip(np.searchsorted(self.cum, s, side="right") - 1, 0, len(self.cum) - 2)
        seg = self.cum[i + 1] - self.cum[i]
        f = np.where(seg > 0, (s - self.cum[i]) / np.where(seg > 0, seg, 1.0), 0.0)
        return self.pts[i] + f[..., None] * (self.pts[i + 1] - self.pts[i])


def _path(waypoints) -> _Path:
    p = np.asarray(waypoints, np.float64)
    d = np.diff(p, axis=0) * np.array([1.0, 1.0, 1e-3])
    return _Path(p, np.concatenate([[0.0], np.cumsum(np.sqrt((d**2).sum(-1)))]))


def _zone_discs(fc) -> np.ndarray:
    """``[K, S, 3]`` (centre x, y km, equal-area radius km) of a forecast's zones."""
    zc = np.asarray(fc.zone_crop)
    org = np.asarray(fc.origin)
    cell = float(fc.cell_km)
    c = zc.shape[-1]
    ii, jj = np.mgrid[:c, :c]
    n = zc.sum(axis=(2, 3)).astype(np.float64)
    safe = np.maximum(n, 1.0)
    ci = (zc * ii).sum(axis=(2, 3)) / safe + org[..., 0]
    cj = (zc * jj).sum(axis=(2, 3)) / safe + org[..., 1]
    r = np.sqrt(n / np.pi) * cell
    return np.stack([float(fc.x_min) + cj * cell, float(fc.y_min) + ci * cell, r], axis=-1)


def _static(xy, terrain, slots) -> StaticField:
    xy = jnp.asarray(xy, jnp.float32)
    return StaticField(xy, terrain.height(xy[:, 0], xy[:, 1]).astype(jnp.float32),
                       jnp.asarray(slots.radius), jnp.asarray(slots.kind),
                       jnp.asarray(slots.active))


def _check_int(name, v, lo):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
        raise ValueError(f"`{name}` (={v!r}) must be an integer >= {lo}")
    return int(v)


def fly(key, scenario: Scenario, *, strategy: str = "replan", world_key=None,
        planner: Callable | None = None, n_waypoints: int = 16, segment_samples: int = 4,
        control_slices: int = 1, predict_every: int = 1, obs_sigma_km: float = 0.5,
        lookahead_h: float | None = None, warn: str = "new", warn_tol_km: float | None = None,
        max_steps: int | None = None, max_replans: int | None = None,
        forecast_options: dict | None = None, progress: Callable | None = None) -> Mission:
    """Flies one mission (see the module docstring for the loop).

    Args:
        key: typed PRNG key of the helicopter's side (forecasts and solves).
        scenario: the :class:`~uah_jax.Scenario`.
        strategy: one of :data:`STRATEGIES`.
        world_key: typed key of the true world (threat motion and observation noise);
            default ``fold_in(key, 0x5EED)``. Give the same one to compare strategies.
        planner: ``planner(key, problem) -> PlanOutcome``; default
            :func:`recommended_planner` (``uah_jax.plan_path``, 20 000 evaluations).
        n_waypoints: n of every plan (fixed: the pre-plan and replans share one program).
        segment_samples: cost samples inside each segment.
        control_slices: forecast slices per control step (1: 2 simulated minutes).
        predict_every: refresh the forecast (or the static field) every this many control
            steps (>= 1).
        obs_sigma_km: position noise of the observations, km (>= 0); the refreshed
            forecasts start their particles with the same noise.
        lookahead_h: warning look-ahead, h; ``None``: the whole rest of the plan.
        warn: the collision-warning criterion (:data:`WARNINGS`, ``docs/model.md`` §7):
            ``"new"`` (default) warns when a checked point of the rest of the plan is
            within R_max of the newest field *and* at least ``warn_tol_km`` closer than
            it was in the field the plan was made against (a new or deeper conflict);
            ``"any"`` warns whenever a checked point is within R_max (then a plan that
            could not clear a zone warns, and replans, at every check).
        warn_tol_km: the "closer by" of ``warn="new"``, km (>= 0); default one terrain
            cell (the forecast's resolution).
        max_steps: control-step limit; default 4 × the straight S→T flight time.
        max_replans: stop replanning after this many (``None``: no limit).
        forecast_options: options of :func:`uah_jax.forecast` (default
            :func:`default_forecast_options`); the horizon is fixed by the driver.
        progress: called as ``progress(step, t_h, n_replans)`` after every control step.

    Returns:
        The :class:`~uah_jax.mission.Mission`. A ``KeyboardInterrupt`` during the flight
        ends it early with ``status="interrupted"`` and the record of what was flown
        (one that lands while the record is being finished marks it interrupted too).

    Raises:
        ValueError: an unknown strategy or a bad option.

    Examples:
        >>> m = uah_jax.fly(jax.random.key(0), uah_jax.scenarios.map1())
        >>> print(m.table())
    """
    if strategy not in STRATEGIES:
        raise ValueError(f"`strategy` (={strategy!r}) must be one of {STRATEGIES}")
    if not isinstance(scenario, Scenario):
        raise TypeError(f"`scenario` (={scenario!r}) must be a Scenario")
    control_slices = _check_int("control_slices", control_slices, 1)
    predict_every = _check_int("predict_every", predict_every, 1)
    n_waypoints = _check_int("n_waypoints", n_waypoints, 1)
    if not (math.isfinite(obs_sigma_km) and obs_sigma_km >= 0):
        raise ValueError(f"`obs_sigma_km` (={obs_sigma_km!r}) must be a finite number >= 0")
    if lookahead_h is not None and not (math.isfinite(lookahead_h) and lookahead_h > 0):
        raise ValueError(f"`lookahead_h` (={lookahead_h!r}) must be None or > 0")
    if warn not in WARNINGS:
        raise ValueError(f"`warn` (={warn!r}) must be one of {WARNINGS}")
    tol = scenario.cell_km if warn_tol_km is None else warn_tol_km
    if isinstance(tol, bool) or not (isinstance(tol, (int, float)) and math.isfinite(tol)
                                     and tol >= 0):
        raise ValueError(f"`warn_tol_km` (={warn_tol_km!r}) must be None or a number >= 0")
    if not scenario.threats:
        raise ValueError("`scenario` has no threats (nothing to fly against)")
    fopts = default_forecast_options() if forecast_options is None else dict(forecast_options)
    for bad in ("horizon_h", "t0", "states"):
        if bad in fopts:
            raise ValueError(f"`forecast_options` must not set {bad!r} (the driver does)")
    cfg, _ = _forecast._split_options(fopts)
    planner = planner if planner is not None else recommended_planner()
    world_key = jax.random.fold_in(key, 0x5EED) if world_key is None else world_key
    k_plan, k_fc = jax.random.split(key)

    dt = cfg.dt_h
    cdt = control_slices * dt
    v = scenario.uah.speed_kmh
    horizon = _forecast.default_horizon(scenario)
    straight_h = horizon / 1.5
    if max_steps is None:
        max_steps = int(math.ceil(4 * straight_h / cdt))
    max_steps = _check_int("max_steps", max_steps, 1)
    terrain = scenario.terrain_model()
    slots = threat_slots(scenario)
    # The no-fly zones (§10.5): one PolygonField stacked after the threats of every field.
    zone_f = polygon_field(scenario) if scenario.zones else None
    with_zones = (lambda f: f) if zone_f is None else (lambda f: stack_fields(f, zone_f))
    radius = np.concatenate([np.asarray(slots.radius, np.float64),
                             [scenario.zone_margin_km(z) for z in scenario.zones]])
    n_slots = len(radius)
    wparams = _world.world_params(scenario, dt_h=dt, t_total=horizon,
                                  speed_model=cfg.speed_model)
    predictive = strategy in ("predict", "replan")
    replanning = strategy in ("replan", "static-replan")
    target = np.asarray(scenario.target, np.float64)
    min_dx = 2.0 * v * cdt  # no replanning within two control steps of T's plane
    options = dict(strategy=strategy, n_waypoints=n_waypoints, segment_samples=segment_samples,
                   control_slices=control_slices, predict_every=predict_every,
                   obs_sigma_km=obs_sigma_km, lookahead_h=lookahead_h, warn=warn,
                   warn_tol_km=float(tol), max_steps=max_steps,
                   max_replans=max_replans, forecast_options=fopts, horizon_h=horizon,
                   planner=getattr(planner, "algo", getattr(planner, "__name__", "custom")),
                   planner_options=getattr(planner, "options", {}))
    mission = Mission(scenario=scenario.to_dict(), strategy=strategy, options=options,
                      status="interrupted", radius=radius,
                      kinds=[THREAT_KINDS[int(c)] for c in slots.kind]
                      + ["zone"] * len(scenario.zones))
    # Timers of the run, without JAX's compilation (counted apart in "compile").
    tm = dict(forecast=0.0, table=0.0, solve=0.0, check=0.0, world=0.0, assess=0.0,
              compile=0.0)
    clock = CompileClock()

    @contextlib.contextmanager
    def timer(name):
        with clock.section() as sec:
            yield sec
        tm[name] += sec.run_s
        tm["compile"] += sec.compile_s

    t_start = time.perf_counter()

    true = initial_states(scenario)
    obs = true
    threat_t, threat_xy, observed_xy = [0.0], [_xy(true)], [_xy(obs)]
    track_t, track = [0.0], [np.asarray(scenario.start, np.float64)]
    # state: the newest observation's forecast zones (or static field); "plan": the one
    # the current plan was made against (the baseline of warn="new").
    state = dict(field=None, fc=None, xy=None, plan=None, partial=None)

    def refresh(t, states, noise, idx, live_h=None):
        with timer("forecast"):
            if predictive:
                # Zones only (cheap): the warning check needs no distance table; the
                # table is added when a plan is made (`field_now`). A check-only refresh
                # computes the slices up to just past the plan's arrival (`live_h`); the
                # same key gives the same zones on them as the full forecast a replan
                # then makes (`full_now`).
                fc = _forecast.forecast_zones(jax.random.fold_in(k_fc, idx), scenario,
                                              t0=t, horizon_h=horizon, states=states,
                                              obs_sigma_km=noise, live_h=live_h, **fopts)
                jax.block_until_ready(fc.zone_crop)
                state["fc"], state["field"] = fc, None
                state["partial"] = None if live_h is None else (t, states, noise, idx)
            else:
                state["xy"] = _xy(states).astype(np.float32)
                state["fc"] = None
                state["field"] = jax.block_until_ready(
                    with_zones(_static(state["xy"], terrain, slots)))

    def full_now():
        """The newest forecast over the whole horizon (a replan needs it all)."""
        if state.get("partial") is not None:
            refresh(*state["partial"])

    def field_now():
        full_now()
        if state["field"] is None:
            with timer("table"):
                fc = _forecast.add_table(state["fc"], scenario,
                                         distance_rows=cfg.distance_rows,
                                         field_dtype=cfg.field_dtype, check=cfg.check)
                state["fc"] = fc
                state["field"] = jax.block_until_ready(with_zones(fc.field()))
        return state["field"]

    def margins(which, q, tq):
        x, y = jnp.asarray(q[:, 0], jnp.float32), jnp.asarray(q[:, 1], jnp.float32)
        tq = jnp.asarray(tq, jnp.float32)
        fc, field = which
        if fc is not None:  # zones only, so a forecast with or without its table is one program
            m = _forecast_margins(fc._replace(table=None, exact=None), zone_f, x, y, tq)
        else:
            m = _field_margins(field, x, y, tq)
        return np.asarray(jax.device_get(m), np.float64)

    def make_plan(index, start, t, warning, old_margin=None, old_path=None):
        problem = make_problem(scenario, field=field_now(), n_waypoints=n_waypoints,
                               segment_samples=segment_samples, t0=t, start=start)
        with timer("solve") as sec:
            out = planner(jax.random.fold_in(k_plan, index), problem)
            E = np.asarray(jax.block_until_ready(out.E))
        solve_s = sec.run_s  # the optimisation time, without compilation
        t1 = time.perf_counter()
        a = jax.device_get(_assess(problem, jnp.asarray(E)))
        kept, old_cost, old_intr = False, float("nan"), np.zeros(n_slots, np.int32)
        if old_path is not None:
            # The rest of the previous plan on the new planes: keep it if the new plan
            # is not better (J against the newest field), so a replan never makes the
            # plan worse than flying on.
            xs = np.asarray(problem.xs, np.float64)
            e_old = np.concatenate([np.interp(xs, old_path.pts[:, 0], old_path.pts[:, 1]),
                                    np.interp(xs, old_path.pts[:, 0], old_path.pts[:, 2])])
            e_old = np.clip(e_old, np.asarray(problem.lower), np.asarray(problem.upper))
            a_old = jax.device_get(_assess(problem, jnp.asarray(e_old, jnp.float32)))
            old_cost, old_intr = float(a_old.cost), np.asarray(a_old.intrusions)
            if not float(a.cost) <= old_cost:
                kept, E, a = True, e_old.astype(np.float32), a_old
        wps = np.asarray(decode(problem, jnp.asarray(E)), np.float64)
        tm["assess"] += time.perf_counter() - t1
        if state["fc"] is not None:
            zt, zd = np.asarray(state["fc"].times, np.float64), _zone_discs(state["fc"])
        else:
            xy = np.asarray(state["xy"], np.float64)
            zt = np.asarray([t])
            zd = np.concatenate([xy, np.zeros((xy.shape[0], 1))], axis=-1)[:, None, :]
        terms = {nm: float(getattr(a.terms, nm)) for nm in ("f1", "f2", "f3", "g1", "g2", "g3")}
        rec = PlanRecord(index=index, t0_h=float(t), start=np.asarray(start, np.float64),
                         E=E, waypoints=wps, terms=terms, cost=float(a.cost),
                         feasible=bool(a.feasible), clear=bool(a.clear),
                         success=bool(a.success), closest_km=np.asarray(a.closest),
                         intrusions=np.asarray(a.intrusions), iterations=int(out.converged_at),
                         n_evals=int(out.n_evals), solve_s=solve_s,
                         history=np.asarray(out.history, np.float64),
                         warning_point=None if warning is None else np.asarray(warning),
                         old_margin_km=np.full(n_slots, np.nan)
                         if old_margin is None else old_margin,
                         old_cost=old_cost, old_intrusions=old_intr, kept_previous=kept,
                         field_kind="forecast" if predictive else "static",
                         zone_times=zt, zone_disc=zd)
        mission.plans.append(rec)
        state["plan"] = (state["fc"], state["field"])
        return _path(wps)

    n_check = 8 * (n_waypoints + 1) + 1
    status = "step-limit"
    clock.__enter__()
    try:
        refresh(0.0, obs, 0.0, 0)
        path = make_plan(0, np.asarray(scenario.start, np.float64), 0.0, None)
        s_on, t, m = 0.0, 0.0, 0
        for step in range(1, max_steps + 1):
            remaining = path.length - s_on
            adv = v * cdt
            arrive = adv >= remaining
            prev = true
            with timer("world"):
                for _ in range(control_slices):
                    true = _world.world_step(world_key, m, true, wparams, terrain,
                                             jnp.asarray(m, jnp.float32) * wparams.dt[0])
                    m += 1
            if arrive:
                frac = remaining / adv if adv > 0 else 1.0
                t_arr = t + remaining / v
                track_t.append(t_arr)
                track.append(path.at(path.length))
                threat_t.append(t_arr)
                threat_xy.append((1 - frac) * _xy(prev) + frac * _xy(true))
                observed_xy.append(threat_xy[-1])
                status = "complete"
                if progress is not None:
                    progress(step, t_arr, mission.n_replans)
                break
            s_on += adv
            t = t + cdt
            pos = path.at(s_on)
            track_t.append(t)
            track.append(pos)
            obs = _world.observe(world_key, m, true, jnp.float32(obs_sigma_km), terrain)
            threat_t.append(t)
            threat_xy.append(_xy(true))
            observed_xy.append(_xy(obs))
            if replanning and (max_replans is None or mission.n_replans < max_replans):
                if step % predict_every == 0:
                    # The check reads the forecast up to the plan's arrival (or the
                    # look-ahead) until the next refresh; a slice of margin each side.
                    need = (path.length - s_on) / v
                    if lookahead_h is not None:
                        need = min(need, lookahead_h + (predict_every - 1) * cdt)
                    refresh(t, obs, obs_sigma_km, step, live_h=need + 2 * dt)
                with timer("check"):
                    s = s_on + (path.length - s_on) * np.linspace(0.0, 1.0, n_check)
                    q = path.at(s)
                    tq = t + (s - s_on) / v
                    valid = (np.ones(n_check, bool) if lookahead_h is None
                             else tq <= t + lookahead_h)
                    m_new = margins((state["fc"], state["field"]), q, tq)
                    conflict = (m_new <= 0.0) & valid[None, :]
                    if warn == "new" and np.any(conflict):
                        conflict &= m_new < margins(state["plan"], q, tq) - tol
                    hits = np.any(conflict, axis=1)
                    marg = np.min(np.where(valid[None, :], m_new, np.inf), axis=1)
                if np.any(hits) and target[0] - pos[0] > min_dx:
                    path = make_plan(len(mission.plans), pos, t, pos, np.asarray(marg), path)
                    s_on = 0.0
            if progress is not None:
                progress(step, t, mission.n_replans)
    except KeyboardInterrupt:
        status = "interrupted"
    finally:
        clock.__exit__(None, None, None)
    mission.status = status
    mission.track_t = np.asarray(track_t, np.float64)
    mission.track_xyz = np.asarray(track, np.float64).reshape((-1, 3))
    n = min(len(threat_t), len(track_t))
    mission.threat_t = np.asarray(threat_t[:n], np.float64)
    mission.threat_xy = np.swapaxes(np.asarray(threat_xy[:n], np.float64), 0, 1)
    mission.observed_xy = np.swapaxes(np.asarray(observed_xy[:n], np.float64), 0, 1)
    mission.track_t, mission.track_xyz = mission.track_t[:n], mission.track_xyz[:n]
    # a Ctrl-C that lands after the loop (the flight may be over by then) must not lose
    # the record: finish it anyway and mark it interrupted, as one inside the loop would
    for _attempt in range(3):
        try:
            mission.exposure = exposure_of(mission)
            break
        except KeyboardInterrupt:
            mission.status = "interrupted"
    else:  # a fourth Ctrl-C: the user insists
        mission.exposure = exposure_of(mission)
    tm["total"] = time.perf_counter() - t_start
    mission.timings = tm
    return mission


def _xy(states: ThreatState) -> np.ndarray:
    return np.stack([np.asarray(states.x, np.float64), np.asarray(states.y, np.float64)], -1)


def _mission_zones(mission: Mission):
    """The no-fly zones of a mission record (``mission.scenario["zones"]``) as a
    terrain-free :class:`~uah_jax.threats.PolygonField` (margins as
    ``Scenario.zone_margin_km``), or ``None`` without zones."""
    from uah_jax.scenario import NoFlyZone

    zones = [NoFlyZone(**z) for z in mission.scenario.get("zones", ())]
    if not zones:
        return None
    a, b = zone_edges(zones)
    cell = float(mission.scenario["cell_km"])
    margin = [cell if z.margin_km is None else z.margin_km for z in zones]
    return PolygonField(jnp.asarray(a, jnp.float32), jnp.asarray(b, jnp.float32), None,
                        jnp.asarray(margin, jnp.float32),
                        jnp.asarray([z.code for z in zones], jnp.int32),
                        jnp.ones(len(zones), bool))


_exposure_jit = jax.jit(_exposure, static_argnames=("substeps",))


def exposure_of(mission: Mission) -> dict:
    """The true exposure of a mission's flown track (host dict of floats and lists): to
    the true threats and to the scenario's no-fly zones (arrays ``[K + Z]``)."""
    k = np.asarray(mission.threat_xy).shape[0]
    if len(mission.track_t) < 2:
        n = len(mission.radius)
        return dict(time_h=0.0, distance_km=0.0, time_per_threat_h=np.zeros(n),
                    closest_km=np.full(n, np.inf), margin_km=np.full(n, np.inf))
    # Padded to a multiple of 64 points by repeating the last one (zero-length,
    # zero-time segments add nothing): one compiled program for missions of any length.
    n = len(mission.track_t)
    pad = (-n) % 64
    edge = lambda a, axis: np.concatenate(  # noqa: E731
        [a, np.repeat(np.take(a, [-1], axis=axis), pad, axis=axis)], axis=axis)
    e = _exposure_jit(edge(np.asarray(mission.track_t, np.float64), 0),
                      edge(np.asarray(mission.track_xyz, np.float64), 0),
                      edge(np.asarray(mission.threat_xy, np.float64), 1),
                      np.asarray(mission.radius)[:k], np.ones(k, bool),
                      zones=_mission_zones(mission))
    e = jax.device_get(e)
    return dict(time_h=float(e.time_h), distance_km=float(e.distance_km),
                time_per_threat_h=np.asarray(e.time_per_threat_h, np.float64),
                closest_km=np.asarray(e.closest_km, np.float64),
                margin_km=np.asarray(e.margin_km, np.float64))
