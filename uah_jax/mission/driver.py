"""The predict–plan–warn–replan loop of the paper's Fig. 2 (sec. 3, sec. 5).

A mission is a loop over an immutable :class:`FlightState`, in the shape of blackjax's
``run_inference_algorithm``: ``state, info = flight.init(key, world_key)``, then
``state, info = flight.step(key, state)`` once per control step until ``state.done``;
:func:`fly` runs that loop and folds the infos into a :class:`~uah_jax.mission.Mission`
record. One step is four small functions of explicit inputs:

1. **plan** (:meth:`Flight.plan`): the helicopter's picture of the threats
   (:class:`~uah_jax.threats.picture.ThreatPicture`: the forecast's no-fly zones or the
   threats as static discs, with the scenario's no-fly polygons) completed for planning,
   and a plan from the given start and time to T with the same n (the new picture, start
   and time reach the compiled solve as data, so nothing recompiles); a replan keeps the
   rest of the previous plan if the new one is not better against the newest picture;
2. **fly** one control step (default one forecast slice, 2 simulated minutes) at the
   UAH's constant speed along the plan; the true threats move (one realisation of the
   motion model from the world key, :mod:`uah_jax.mission.world`);
3. **observe** them (position noise ``obs_sigma_km``, intentions known) and refresh the
   picture every ``predict_every`` steps (a forecast with the pre-plan's number of
   slices, computed only up to just past the plan's arrival: the warning check needs no
   more, and a replan recomputes it whole with the same key);
4. **check** for a collision warning: a point of the rest of the plan, timed at the UAH's
   speed, within a threat's R_max (or a no-fly zone's margin) of the newest picture
   (``d_b <= R_max`` at its arrival time) within ``lookahead_h`` (default: the whole
   rest) — with ``warn="new"`` (default) only where that conflict is new or deeper than
   in the picture the plan was made against (the plan "meets a changed zone"). A warning
   records the current position as the warning point and replans from it (step 1).

The mission stops at T (or at ``max_steps``); the record holds every plan, warning, cost
breakdown, the flown track, the true threat tracks and the **true exposure**
(:mod:`uah_jax.mission._exposure`). The record's per-threat arrays run over the K threats
and then the Z zones (``docs/model.md`` §7).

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
import dataclasses
import math
import signal
import threading
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from uah_jax._checks import check_choice, check_float, check_int, check_optional_int
from uah_jax._clock import CompileClock
from uah_jax.cost.problem import decode, make_problem
from uah_jax.cost.terms import path_objective
from uah_jax.mission import world as _world
from uah_jax.mission._exposure import exposure as _exposure
from uah_jax.mission.record import Mission, PlanRecord
from uah_jax.optim.api import converged_at, solve
from uah_jax.optim.registry import ALGORITHMS
from uah_jax.plan import assess
from uah_jax.plan.planner import plan_path
from uah_jax.scenario import Scenario
from uah_jax.threats.motion import ThreatState, initial_states
from uah_jax.threats.picture import PictureView, ThreatPicture, threat_picture
from uah_jax.threats.polygons import PolygonField, zone_edges

__all__ = ["fly", "flight", "Flight", "FlightConfig", "FlightState", "FlightInfo",
           "STRATEGIES", "WARNINGS", "PlanOutcome", "Planner", "optim_planner",
           "recommended_planner", "default_forecast_options", "Polyline", "polyline",
           "exposure_of"]

#: The strategies :func:`fly` compares (``docs/model.md``, replanning driver).
STRATEGIES = ("static", "predict", "replan", "static-replan")

#: The collision-warning criteria of :func:`fly` (``docs/model.md`` §7).
WARNINGS = ("new", "any")

#: The timers of a mission record (``Mission.timings``), without ``total``.
TIMERS = ("forecast", "table", "solve", "check", "world", "assess", "compile")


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


@dataclasses.dataclass(frozen=True)
class Planner:
    """A named planner: ``planner(key, problem) -> PlanOutcome``, with the name and
    options a mission record keeps (``Mission.options["planner"]``, ``"planner_options"``).

    Attributes:
        algo: the planner's name (an :data:`uah_jax.optim.ALGORITHMS` name or
            ``"plan_path"``).
        options: its options (JSON-able).
        fn: ``fn(key, problem) -> PlanOutcome``.
    """

    algo: str
    options: dict
    fn: Callable

    def __call__(self, key, problem) -> PlanOutcome:
        return self.fn(key, problem)


def optim_planner(algo: str = "cts-abc-anchored", *, objective=path_objective,
                  **options) -> Planner:
    """A planner around :func:`uah_jax.optim.solve` (any registry algorithm).

    Args:
        algo: a name of :data:`uah_jax.optim.ALGORITHMS`.
        objective: the ``objective(E, problem)`` to minimise (module-level function).
        **options: the algorithm's options (``colony_size``, ``max_iter``, ``limit``, ...).

    Returns:
        a :class:`Planner`.
    """
    if algo not in ALGORITHMS:
        raise ValueError(f"`algo` (={algo!r}) must be one of {sorted(ALGORITHMS)}")

    def run(key, problem):
        r = solve(algo, key, objective, problem.lower, problem.upper, data=problem, **options)
        return PlanOutcome(r.best_x, r.history, r.converged_at, r.n_evals)

    return Planner(algo, dict(options), run)


def recommended_planner(**options) -> Planner:
    """A planner around the recommended :func:`uah_jax.plan_path` (its options:
    ``colony_size``, ``max_evals``, ``restarts``, ...).

    Returns:
        a :class:`Planner` (iterations to converge from its history, as
        :func:`uah_jax.optim.converged_at`).
    """
    def run(key, problem):
        r = plan_path(key, problem, **options)
        return PlanOutcome(r.E, r.history, converged_at(r.history), r.n_evals)

    return Planner("plan_path", dict(options), run)


def default_forecast_options() -> dict:
    """The forecast options :func:`fly` uses unless told otherwise."""
    return dict(particles=256)


class Polyline(NamedTuple):
    """A path flown at constant speed: its points and cumulative 3-D arc length.

    Attributes:
        pts: ``[m, 3]`` (x km, y km, z m).
        cum: ``[m]`` arc length at each point, km (z converted from m).
    """

    pts: np.ndarray
    cum: np.ndarray

    @property
    def length(self) -> float:
        """The 3-D length, km."""
        return float(self.cum[-1])

    def at(self, s):
        """Points ``[..., 3]`` at arc lengths ``s`` km (clamped to the path)."""
        s = np.clip(np.asarray(s, np.float64), 0.0, self.length)
        i = np.clip(np.searchsorted(self.cum, s, side="right") - 1, 0, len(self.cum) - 2)
        seg = self.cum[i + 1] - self.cum[i]
        f = np.where(seg > 0, (s - self.cum[i]) / np.where(seg > 0, seg, 1.0), 0.0)
        return self.pts[i] + f[..., None] * (self.pts[i + 1] - self.pts[i])


def polyline(waypoints) -> Polyline:
    """The :class:`Polyline` through ``waypoints [m, 3]`` (x km, y km, z m)."""
    p = np.asarray(waypoints, np.float64)
    d = np.diff(p, axis=0) * np.array([1.0, 1.0, 1e-3])
    return Polyline(p, np.concatenate([[0.0], np.cumsum(np.sqrt((d**2).sum(-1)))]))


@dataclasses.dataclass(frozen=True)
class FlightConfig:
    """The settings of one mission, fixed for its whole flight: :func:`fly`'s arguments,
    validated and resolved by :func:`flight` (``warn_tol_km``, ``max_steps`` and the
    forecast's ``horizon_h`` and slice ``dt_h`` filled in from the scenario)."""

    strategy: str
    n_waypoints: int
    segment_samples: int
    control_slices: int
    predict_every: int
    obs_sigma_km: float
    lookahead_h: float | None
    warn: str
    warn_tol_km: float
    max_steps: int
    max_replans: int | None
    forecast_options: dict
    horizon_h: float
    dt_h: float

    @property
    def control_h(self) -> float:
        """One control step, h."""
        return self.control_slices * self.dt_h

    @property
    def replanning(self) -> bool:
        """True for the strategies that check for warnings and replan."""
        return self.strategy in ("replan", "static-replan")


class FlightState(NamedTuple):
    """A mission between two control steps (immutable).

    Attributes:
        world_key: typed key of the true world.
        step: control steps flown.
        t: time of the last control step, h.
        m: motion steps of the true world simulated so far.
        true: the true threats now (:class:`~uah_jax.threats.ThreatState` ``[K]``).
        path: the current plan as a :class:`Polyline`.
        s_on: km flown along ``path``.
        view: the newest picture of the threats.
        plan_view: the picture the current plan was made against (``warn="new"``'s
            baseline).
        n_plans: plans made so far (the pre-plan included).
        done: the mission reached T.
    """

    world_key: Any
    step: int
    t: float
    m: int
    true: ThreatState
    path: Polyline
    s_on: float
    view: PictureView
    plan_view: PictureView
    n_plans: int
    done: bool


class FlightInfo(NamedTuple):
    """What one control step recorded.

    Attributes:
        t: the time, h (the arrival time on the last step).
        position: ``[3]`` the UAH's position then.
        threat_xy: ``[K, 2]`` true threat positions then.
        observed_xy: ``[K, 2]`` their observation (the true ones on arrival).
        plan: the :class:`~uah_jax.mission.PlanRecord` made at this step, or ``None``.
        timings: seconds spent per timer (:data:`TIMERS`).
    """

    t: float
    position: np.ndarray
    threat_xy: np.ndarray
    observed_xy: np.ndarray
    plan: PlanRecord | None
    timings: dict


_assess = jax.jit(assess)


class _Timers:
    """Per-step timers that keep JAX's compilation apart (``compile``)."""

    def __init__(self, clock: CompileClock):
        self.clock, self.s = clock, dict.fromkeys(TIMERS, 0.0)

    @contextlib.contextmanager
    def __call__(self, name: str):
        with self.clock.section() as sec:
            yield sec
        self.s[name] += sec.run_s
        self.s["compile"] += sec.compile_s


@dataclasses.dataclass(frozen=True, eq=False)
class Flight:
    """One mission's fixed parts and its step functions (module docstring).

    Build it with :func:`flight`. ``init`` and ``step`` take the helicopter's key first
    (forecasts and solves draw from ``fold_in`` of its halves by plan and observation
    index), so a mission is a pure function of its two keys and the scenario.
    """

    scenario: Scenario
    config: FlightConfig
    picture: ThreatPicture
    planner: Callable
    world_params: Any
    clock: CompileClock = dataclasses.field(default_factory=CompileClock)

    # -- the four steps -------------------------------------------------------------
    def plan(self, key, view: PictureView, index: int, start, t: float, tm: _Timers, *,
             warning=None, old_margin=None, old_path: Polyline | None = None):
        """Plan ``index`` from ``start`` at ``t`` against ``view`` completed for planning:
        ``(record, polyline, view)``."""
        cfg, sc, k_plan = self.config, self.scenario, jax.random.split(key)[0]
        with tm("forecast"):
            view = self.picture.complete(view)
        with tm("table"):
            view = self.picture.with_table(view)
        problem = make_problem(sc, field=view.field, n_waypoints=cfg.n_waypoints,
                               segment_samples=cfg.segment_samples, t0=t, start=start)
        with tm("solve") as sec:
            out = self.planner(jax.random.fold_in(k_plan, index), problem)
            E = np.asarray(jax.block_until_ready(out.E))
        solve_s = sec.run_s  # the optimisation time, without compilation
        t1 = time.perf_counter()
        a = jax.device_get(_assess(problem, jnp.asarray(E)))
        n_slots = len(self.picture.radius)
        kept, old_cost, old_intr = False, float("nan"), np.zeros(n_slots, np.int32)
        if old_path is not None:
            # The rest of the previous plan on the new planes: keep it if the new plan
            # is not better (J against the newest picture), so a replan never makes
            # the plan worse than flying on.
            xs = np.asarray(problem.xs, np.float64)
            e_old = np.concatenate([np.interp(xs, old_path.pts[:, 0], old_path.pts[:, 1]),
                                    np.interp(xs, old_path.pts[:, 0], old_path.pts[:, 2])])
            e_old = np.clip(e_old, np.asarray(problem.lower), np.asarray(problem.upper))
            a_old = jax.device_get(_assess(problem, jnp.asarray(e_old, jnp.float32)))
            old_cost, old_intr = float(a_old.cost), np.asarray(a_old.intrusions)
            if not float(a.cost) <= old_cost:
                kept, E, a = True, e_old.astype(np.float32), a_old
        wps = np.asarray(decode(problem, jnp.asarray(E)), np.float64)
        tm.s["assess"] += time.perf_counter() - t1
        zt, zd = self.picture.zone_record(view)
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
                         field_kind=self.picture.kind, zone_times=zt, zone_disc=zd)
        return rec, polyline(wps), view

    def fly_step(self, state: FlightState, tm: _Timers):
        """The true world over one control step and the UAH along its plan:
        ``(state, info)`` (``info.observed_xy`` not yet set unless arrived)."""
        cfg, wp = self.config, self.world_params
        terrain = self.scenario.terrain_model()
        remaining = state.path.length - state.s_on
        adv = self.scenario.uah.speed_kmh * cfg.control_h
        prev = true = state.true
        m = state.m
        with tm("world"):
            for _ in range(cfg.control_slices):
                true = _world.world_step(state.world_key, m, true, wp, terrain,
                                         jnp.asarray(m, jnp.float32) * wp.dt[0])
                m += 1
        state = state._replace(step=state.step + 1, m=m, true=true)
        if adv >= remaining:  # arrives at T inside this step
            frac = remaining / adv if adv > 0 else 1.0
            t_arr = state.t + remaining / self.scenario.uah.speed_kmh
            xy = (1 - frac) * _xy(prev) + frac * _xy(true)
            return (state._replace(done=True),
                    FlightInfo(t_arr, state.path.at(state.path.length), xy, xy, None, tm.s))
        s_on, t = state.s_on + adv, state.t + cfg.control_h
        state = state._replace(s_on=s_on, t=t)
        return state, FlightInfo(t, state.path.at(s_on), _xy(true), None, None, tm.s)

    def observe(self, key, state: FlightState, tm: _Timers):
        """The observation after this step and, every ``predict_every`` steps of a
        replanning strategy, the refreshed picture: ``(state, observed)``."""
        cfg = self.config
        terrain = self.scenario.terrain_model()
        obs = _world.observe(state.world_key, state.m, state.true,
                             jnp.float32(cfg.obs_sigma_km), terrain)
        if self._may_replan(state) and state.step % cfg.predict_every == 0:
            # The check reads the picture up to the plan's arrival (or the look-ahead)
            # until the next refresh; a slice of margin each side.
            need = (state.path.length - state.s_on) / self.scenario.uah.speed_kmh
            if cfg.lookahead_h is not None:
                need = min(need, cfg.lookahead_h + (cfg.predict_every - 1) * cfg.control_h)
            k_fc = jax.random.split(key)[1]
            with tm("forecast"):
                view = self.picture.observe(jax.random.fold_in(k_fc, state.step), state.t,
                                            obs, cfg.obs_sigma_km, live_h=need + 2 * cfg.dt_h)
            state = state._replace(view=view)
        return state, obs

    def check(self, state: FlightState, tm: _Timers):
        """The warning check on the rest of the plan: ``(hits [K + Z] bool, margin
        [K + Z] km)`` (``docs/model.md`` §7)."""
        cfg, path = self.config, state.path
        n_check = 8 * (cfg.n_waypoints + 1) + 1
        with tm("check"):
            s = state.s_on + (path.length - state.s_on) * np.linspace(0.0, 1.0, n_check)
            q = path.at(s)
            tq = state.t + (s - state.s_on) / self.scenario.uah.speed_kmh
            valid = (np.ones(n_check, bool) if cfg.lookahead_h is None
                     else tq <= state.t + cfg.lookahead_h)
            m_new = self.picture.margins(state.view, q, tq)
            conflict = (m_new <= 0.0) & valid[None, :]
            if cfg.warn == "new" and np.any(conflict):
                conflict &= m_new < self.picture.margins(state.plan_view, q, tq) - cfg.warn_tol_km
            hits = np.any(conflict, axis=1)
            marg = np.min(np.where(valid[None, :], m_new, np.inf), axis=1)
        return hits, np.asarray(marg)

    # -- the loop's two calls ---------------------------------------------------------
    def init(self, key, world_key) -> tuple[FlightState, FlightInfo]:
        """The first observation (the scenario's threats at ``t = 0``) and the pre-plan."""
        tm = _Timers(self.clock)
        true = initial_states(self.scenario)
        k_fc = jax.random.split(key)[1]
        with tm("forecast"):
            view = self.picture.observe(jax.random.fold_in(k_fc, 0), 0.0, true, 0.0)
        start = np.asarray(self.scenario.start, np.float64)
        rec, path, view = self.plan(key, view, 0, start, 0.0, tm)
        state = FlightState(world_key, 0, 0.0, 0, true, path, 0.0, view, view, 1, False)
        return state, FlightInfo(0.0, start, _xy(true), _xy(true), rec, tm.s)

    def step(self, key, state: FlightState) -> tuple[FlightState, FlightInfo]:
        """One control step: fly, observe, check, replan on a warning."""
        tm = _Timers(self.clock)
        state, info = self.fly_step(state, tm)
        if state.done:
            return state, info
        state, obs = self.observe(key, state, tm)
        info = info._replace(observed_xy=_xy(obs))
        if self._may_replan(state):
            hits, marg = self.check(state, tm)
            pos = info.position
            if np.any(hits) and self.scenario.target[0] - pos[0] > 2.0 * self._step_km:
                rec, path, view = self.plan(key, state.view, state.n_plans, pos, state.t, tm,
                                            warning=pos, old_margin=marg, old_path=state.path)
                state = state._replace(path=path, s_on=0.0, view=view, plan_view=view,
                                       n_plans=state.n_plans + 1)
                info = info._replace(plan=rec)
        return state, info._replace(timings=tm.s)

    # -- helpers ----------------------------------------------------------------------
    @property
    def _step_km(self) -> float:
        return self.scenario.uah.speed_kmh * self.config.control_h

    def _may_replan(self, state: FlightState) -> bool:
        cfg = self.config
        return cfg.replanning and (cfg.max_replans is None
                                   or state.n_plans - 1 < cfg.max_replans)

    def options(self) -> dict:
        """The record's ``Mission.options`` (JSON-able)."""
        c, p = self.config, self.planner
        return dict(strategy=c.strategy, n_waypoints=c.n_waypoints,
                    segment_samples=c.segment_samples, control_slices=c.control_slices,
                    predict_every=c.predict_every, obs_sigma_km=c.obs_sigma_km,
                    lookahead_h=c.lookahead_h, warn=c.warn, warn_tol_km=c.warn_tol_km,
                    max_steps=c.max_steps, max_replans=c.max_replans,
                    forecast_options=c.forecast_options, horizon_h=c.horizon_h,
                    planner=getattr(p, "algo", getattr(p, "__name__", "custom")),
                    planner_options=getattr(p, "options", {}))


def flight(scenario: Scenario, *, strategy: str = "replan", planner: Callable | None = None,
           n_waypoints: int = 16, segment_samples: int = 4, control_slices: int = 1,
           predict_every: int = 1, obs_sigma_km: float = 0.5,
           lookahead_h: float | None = None, warn: str = "new",
           warn_tol_km: float | None = None, max_steps: int | None = None,
           max_replans: int | None = None, forecast_options: dict | None = None) -> Flight:
    """The :class:`Flight` of one mission (arguments as :func:`fly`), validated."""
    check_choice("strategy", strategy, STRATEGIES)
    if not isinstance(scenario, Scenario):
        raise TypeError(f"`scenario` (={scenario!r}) must be a Scenario")
    control_slices = check_int("control_slices", control_slices, 1)
    predict_every = check_int("predict_every", predict_every, 1)
    n_waypoints = check_int("n_waypoints", n_waypoints, 1)
    obs_sigma_km = check_float("obs_sigma_km", obs_sigma_km, 0.0)
    if lookahead_h is not None:
        lookahead_h = check_float("lookahead_h", lookahead_h, 0.0, lo_open=True)
    check_choice("warn", warn, WARNINGS)
    tol = check_float("warn_tol_km", scenario.cell_km if warn_tol_km is None else warn_tol_km,
                      0.0)
    max_replans = check_optional_int("max_replans", max_replans, 0)
    if not scenario.threats:
        raise ValueError("`scenario` has no threats (nothing to fly against)")
    fopts = default_forecast_options() if forecast_options is None else dict(forecast_options)
    predictive = strategy in ("predict", "replan")
    picture = threat_picture(scenario, "forecast" if predictive else "static",
                             forecast_options=fopts)
    dt = picture.dt_h
    if max_steps is None:
        straight_h = picture.horizon_h / 1.5
        max_steps = int(math.ceil(4 * straight_h / (control_slices * dt)))
    max_steps = check_int("max_steps", max_steps, 1)
    config = FlightConfig(strategy, n_waypoints, segment_samples, control_slices,
                          predict_every, obs_sigma_km, lookahead_h, warn, tol, max_steps,
                          max_replans, fopts, picture.horizon_h, dt)
    wparams = _world.world_params(scenario, dt_h=dt, t_total=picture.horizon_h,
                                  speed_model=picture.speed_model)
    planner = planner if planner is not None else recommended_planner()
    return Flight(scenario, config, picture, planner, wparams)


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
        predict_every: refresh the picture every this many control steps (>= 1).
        obs_sigma_km: position noise of the observations, km (>= 0); the refreshed
            forecasts start their particles with the same noise.
        lookahead_h: warning look-ahead, h; ``None``: the whole rest of the plan.
        warn: the collision-warning criterion (:data:`WARNINGS`, ``docs/model.md`` §7):
            ``"new"`` (default) warns when a checked point of the rest of the plan is
            within R_max of the newest picture *and* at least ``warn_tol_km`` closer than
            it was in the picture the plan was made against (a new or deeper conflict);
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
        (one that arrives while the record is being finished is held until it is done,
        and marks it interrupted too).

    Raises:
        ValueError: an unknown strategy or a bad option.

    Examples:
        >>> m = uah_jax.fly(jax.random.key(0), uah_jax.scenarios.map1())
        >>> print(m.table())
    """
    fl = flight(scenario, strategy=strategy, planner=planner, n_waypoints=n_waypoints,
                segment_samples=segment_samples, control_slices=control_slices,
                predict_every=predict_every, obs_sigma_km=obs_sigma_km,
                lookahead_h=lookahead_h, warn=warn, warn_tol_km=warn_tol_km,
                max_steps=max_steps, max_replans=max_replans,
                forecast_options=forecast_options)
    world_key = jax.random.fold_in(key, 0x5EED) if world_key is None else world_key
    t_start = time.perf_counter()
    infos, status = [], "step-limit"
    with fl.clock:
        try:
            state, info = fl.init(key, world_key)
            infos.append(info)
            while state.step < fl.config.max_steps and not state.done:
                state, info = fl.step(key, state)
                infos.append(info)
                if progress is not None:
                    progress(state.step, info.t, state.n_plans - 1)
            status = "complete" if state.done else "step-limit"
        except KeyboardInterrupt:
            status = "interrupted"
    with _interrupts_held() as held:
        mission = _record(fl, infos, status)
        mission.exposure = exposure_of(mission)
    if held:
        mission.status = "interrupted"
    mission.timings["total"] = time.perf_counter() - t_start
    return mission


def _record(fl: Flight, infos: list[FlightInfo], status: str) -> Mission:
    """The :class:`~uah_jax.mission.Mission` of the steps flown (exposure not yet set)."""
    mission = Mission(scenario=fl.scenario.to_dict(), strategy=fl.config.strategy,
                      options=fl.options(), status=status, radius=fl.picture.radius,
                      kinds=list(fl.picture.kinds))
    mission.plans = [i.plan for i in infos if i.plan is not None]
    mission.track_t = np.asarray([i.t for i in infos], np.float64)
    mission.track_xyz = np.asarray([i.position for i in infos], np.float64).reshape((-1, 3))
    mission.threat_t = mission.track_t.copy()
    k = len(fl.picture.slots.radius)
    xy = [np.asarray(i.threat_xy, np.float64).reshape((k, 2)) for i in infos]
    ob = [np.asarray(i.observed_xy, np.float64).reshape((k, 2)) for i in infos]
    mission.threat_xy = np.stack(xy, axis=1) if xy else np.zeros((k, 0, 2))
    mission.observed_xy = np.stack(ob, axis=1) if ob else np.zeros((k, 0, 2))
    mission.timings = {name: float(sum(i.timings[name] for i in infos)) for name in TIMERS}
    return mission


@contextlib.contextmanager
def _interrupts_held():
    """Holds a Ctrl-C (SIGINT) that arrives inside the block until the block ends; the
    yielded list is non-empty afterwards if one arrived. Finishing a record must not lose
    what was flown. Outside the main thread (no signal handlers there) it holds nothing."""
    held: list = []
    if threading.current_thread() is not threading.main_thread():
        yield held
        return
    previous = signal.signal(signal.SIGINT, lambda *_: held.append(1))
    try:
        yield held
    finally:
        signal.signal(signal.SIGINT, previous)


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
