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
2. **fly** one control step (default one forecast slice, whose length is derived from the
   scenario, :func:`uah_jax.defaults_for`: 2 simulated minutes on the paper's maps) at
   the UAH's constant speed along the plan, recording the path flown (every waypoint
   passed, points ``track_step_km`` apart); the true threats move (one realisation of the
   motion model from the world key, :mod:`uah_jax.mission.world`);
3. **observe** them (position noise ``obs_sigma_km``, intentions known) and refresh the
   picture every ``predict_every`` steps (a forecast with the pre-plan's number of
   slices, computed only up to just past the plan's arrival: the warning check needs no
   more, and a replan recomputes it whole with the same key);
4. **check** for a collision warning: a point of the rest of the plan, timed at the UAH's
   speed, within a threat's R_max (or a no-fly zone's margin) of the newest picture
   (``d_b <= R_max`` at its arrival time) within ``lookahead_h`` (default: the whole
   rest) — with ``warn="new"`` (default) only where that conflict is new or deeper than
   in the picture the plan was made against (the plan "meets a changed zone"), and
   confirmed by ``warn_confirm`` (default 2) checks in a row. A warning records the
   current position as the warning point and replans from it (step 1).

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
import functools
import math
import signal
import threading
import time
import warnings
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from uah_jax._checks import check_choice, check_float, check_int, check_optional_int
from uah_jax._clock import CompileClock
from uah_jax.cost.problem import decode, make_problem, path_to_e, resolve_planes
from uah_jax.cost.terms import path_objective
from uah_jax.defaults import WorldDefaults, defaults_for
from uah_jax.mission import world as _world
from uah_jax.mission._exposure import exposure as _exposure
from uah_jax.mission.record import Mission, PlanRecord
from uah_jax.optim.api import converged_at, solve
from uah_jax.optim.registry import ALGORITHMS
from uah_jax.plan import assess
from uah_jax.plan.planner import plan_path
from uah_jax.scenario import Scenario
from uah_jax.threats.motion import ThreatState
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
        many: ``many(keys [B], problems [B]) -> PlanOutcome [B]``, the same planner over a
            batch of problems (a stacked :class:`~uah_jax.Problem`), or ``None``:
            :func:`~uah_jax.mission.fly_many` then solves a step's replans one by one.
    """

    algo: str
    options: dict
    fn: Callable
    many: Callable | None = None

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

    opts = _frozen(options)
    return Planner(algo, dict(options), run,
                   lambda keys, problems: _solve_many(keys, problems, algo=algo,
                                                      objective=objective, options=opts))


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

    opts = _frozen(options)
    return Planner("plan_path", dict(options), run,
                   lambda keys, problems: _plan_many(keys, problems, options=opts))


def _frozen(options: dict) -> tuple:
    """Options as a hashable static argument (values that are lists become tuples)."""
    return tuple(sorted((k, tuple(v) if isinstance(v, list) else v)
                        for k, v in options.items()))


@functools.partial(jax.jit, static_argnames=("options",))
def _plan_many(keys, problems, *, options):
    """:func:`uah_jax.plan_path` over a batch of problems (one compiled program per
    batch size and options)."""
    def one(k, p):
        r = plan_path(k, p, **dict(options))
        return PlanOutcome(r.E, r.history, converged_at(r.history), r.n_evals)

    return jax.vmap(one)(keys, problems)


@functools.partial(jax.jit, static_argnames=("algo", "objective", "options"))
def _solve_many(keys, problems, *, algo, objective, options):
    """:func:`uah_jax.optim.solve` over a batch of problems."""
    def one(k, p):
        r = solve(algo, k, objective, p.lower, p.upper, data=p, **dict(options))
        return PlanOutcome(r.best_x, r.history, r.converged_at, r.n_evals)

    return jax.vmap(one)(keys, problems)


def default_forecast_options() -> dict:
    """The forecast options :func:`fly` sets unless told otherwise (the world-dependent
    ones are derived from the scenario, :func:`uah_jax.defaults_for`)."""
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

    def samples(self, s0: float, s1: float, step_km: float) -> tuple[np.ndarray, np.ndarray]:
        """``(s [m], points [m, 3])``: the path flown from arc length ``s0`` (excluded) to
        ``s1`` (included), as every vertex passed plus points at most ``step_km`` apart."""
        n = max(1, int(math.ceil((s1 - s0) / step_km - 1e-9)))
        s = np.linspace(s0, s1, n + 1)[1:]
        v = self.cum[(self.cum > s0) & (self.cum < s1)]
        s = np.unique(np.concatenate([s, v]))
        return s, self.at(s)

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
    validated and resolved by :func:`flight` (what the caller left unset derived from the
    scenario, :func:`uah_jax.defaults_for`: ``segment_samples``, ``obs_sigma_km``,
    ``warn_tol_km``, ``track_step_km``, ``max_steps`` and the forecast's options, horizon
    and slice ``dt_h``)."""

    strategy: str
    n_waypoints: int
    segment_samples: int
    control_slices: int
    predict_every: int
    obs_sigma_km: float
    lookahead_h: float | None
    warn: str
    warn_tol_km: float
    warn_confirm: int
    track_step_km: float
    max_steps: int
    max_replans: int | None
    forecast_options: dict
    horizon_h: float
    dt_h: float
    defaults: WorldDefaults
    truth: Any = None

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
        streak: ``[K + Z]`` int, consecutive checks in which each threat or zone was in
            (new) conflict with the rest of the plan (``warn_confirm``).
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
    streak: Any = None


class FlightInfo(NamedTuple):
    """What one control step recorded.

    Attributes:
        t: the time, h (the arrival time on the last step).
        position: ``[3]`` the UAH's position then.
        threat_xy: ``[K, 2]`` true threat positions then.
        observed_xy: ``[K, 2]`` their observation (the true ones on arrival).
        plan: the :class:`~uah_jax.mission.PlanRecord` made at this step, or ``None``.
        timings: seconds spent per timer (:data:`TIMERS`).
        flown_t, flown: ``[m]`` h and ``[m, 3]``: the path flown in this step (after
            the previous position, up to ``position``): every waypoint passed and points
            at most ``track_step_km`` apart, the mission's recorded track.
        forecast_ok: ``(fits, exact)`` of the forecasts made in this step
            (:meth:`~uah_jax.threats.picture.ThreatPicture.health`).
    """

    t: float
    position: np.ndarray
    threat_xy: np.ndarray
    observed_xy: np.ndarray
    plan: PlanRecord | None
    timings: dict
    flown_t: Any = None
    flown: Any = None
    forecast_ok: tuple = (True, True)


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
        view, problem = self.plan_problem(view, start, t, tm)
        with tm("solve") as sec:
            out = self.planner(self.plan_key(key, index), problem)
            E = np.asarray(jax.block_until_ready(out.E))
        return self.plan_record(problem, out, E, sec.run_s, view, index, start, t, tm,
                                warning=warning, old_margin=old_margin, old_path=old_path)

    def plan_key(self, key, index: int):
        """The key of plan ``index`` (the pre-plan is 0): ``fold_in`` of the helicopter
        key's first half."""
        return jax.random.fold_in(jax.random.split(key)[0], index)

    def plan_problem(self, view: PictureView, start, t: float, tm: _Timers):
        """``(view, problem)``: ``view`` completed for planning and the
        :class:`~uah_jax.Problem` of a plan from ``start`` at ``t`` against it."""
        cfg, sc = self.config, self.scenario
        with tm("forecast"):
            view = self.picture.complete(view)
        with tm("table"):
            view = self.picture.with_table(view)
        problem = make_problem(sc, field=view.field, n_waypoints=cfg.n_waypoints,
                               segment_samples=cfg.segment_samples, t0=t, start=start,
                               planes=self.planes)
        return view, problem

    def plan_record(self, problem, out: PlanOutcome, E, solve_s: float, view: PictureView,
                    index: int, start, t: float, tm: _Timers, *, warning=None,
                    old_margin=None, old_path: Polyline | None = None):
        """The planner's outcome ``out`` (plan ``E``, solved in ``solve_s`` s, without
        compilation) assessed, compared with the rest of the previous plan and recorded:
        ``(record, polyline, view)``."""
        t1 = time.perf_counter()
        a = jax.device_get(_assess(problem, jnp.asarray(E)))
        n_slots = len(self.picture.radius)
        kept, old_cost, old_intr = False, float("nan"), np.zeros(n_slots, np.int32)
        if old_path is not None:
            # The rest of the previous plan on the new planes: keep it if the new plan
            # is not better (J against the newest picture), so a replan never makes
            # the plan worse than flying on.
            e_old = np.asarray(path_to_e(problem, old_path.pts), np.float64)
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
        terrain = self.terrain
        remaining = state.path.length - state.s_on
        adv = self.scenario.uah.speed_kmh * cfg.control_h
        prev = true = state.true
        m = state.m
        v = self.scenario.uah.speed_kmh
        with tm("world"):
            for i in range(cfg.control_slices):
                uah = None
                if cfg.truth is not None and cfg.truth.pursue > 0:
                    # a pursuing threat heads for the UAH where it is at the slice's start
                    s = min(state.s_on + i * v * cfg.dt_h, state.path.length)
                    uah = state.path.at(s)[:2]
                true = _world.world_step(state.world_key, m, true, wp, terrain,
                                         np.float32(m) * self._motion_dt,
                                         truth=cfg.truth, uah_xy=uah)
                m += 1
        state = state._replace(step=state.step + 1, m=m, true=true)
        arrive = adv >= remaining  # arrives at T inside this step
        s_end = state.path.length if arrive else state.s_on + adv
        s_fl, flown = state.path.samples(state.s_on, s_end, cfg.track_step_km)
        flown_t = state.t + (s_fl - state.s_on) / v
        # The step's last point is the info's position at the info's time, exactly.
        flown_t[-1] = state.t + (remaining / v if arrive else cfg.control_h)
        if arrive:
            frac = remaining / adv if adv > 0 else 1.0
            t_arr = state.t + remaining / v
            xy = (1 - frac) * _xy(prev) + frac * _xy(true)
            return (state._replace(done=True),
                    FlightInfo(t_arr, state.path.at(state.path.length), xy, xy, None, tm.s,
                               flown_t, flown))
        t = state.t + cfg.control_h
        state = state._replace(s_on=s_end, t=t)
        return state, FlightInfo(t, state.path.at(s_end), _xy(true), None, None, tm.s,
                                 flown_t, flown)

    def observe(self, key, state: FlightState, tm: _Timers):
        """The observation after this step and, every ``predict_every`` steps of a
        replanning strategy, the refreshed picture: ``(state, observed)``."""
        cfg = self.config
        terrain = self.terrain
        obs = _world.observe(state.world_key, state.m, state.true,
                             np.float32(cfg.obs_sigma_km), terrain)
        if self._may_replan(state) and state.step % cfg.predict_every == 0:
            # The check reads the picture up to the plan's arrival (or the look-ahead)
            # until the next refresh; a slice of margin each side.
            need = (state.path.length - state.s_on) / self.scenario.uah.speed_kmh
            if cfg.lookahead_h is not None:
                need = min(need, cfg.lookahead_h + (cfg.predict_every - 1) * cfg.control_h)
            k_fc = jax.random.split(key)[1]
            # Refreshed every step, the picture answers one question before the next
            # refresh: is a point of the rest of the plan within R_max of a zone? So
            # only the zones near those points are computed (ThreatPicture.observe's
            # `near`); a replan completes the picture first (Flight.advance).
            near = self.check_points(state) if cfg.predict_every == 1 else None
            with tm("forecast"):
                view = self.picture.observe(jax.random.fold_in(k_fc, state.step), state.t,
                                            obs, cfg.obs_sigma_km, live_h=need + 2 * cfg.dt_h,
                                            near=near)
            state = state._replace(view=view)
        return state, obs

    def check_points(self, state: FlightState):
        """``(points [P, 3], times [P] h, valid [P])``: the points of the rest of the
        plan the warning check reads, timed at the UAH's speed, and those within the
        look-ahead."""
        cfg, path = self.config, state.path
        n_check = 8 * (cfg.n_waypoints + 1) + 1
        s = state.s_on + (path.length - state.s_on) * np.linspace(0.0, 1.0, n_check)
        q = path.at(s)
        tq = state.t + (s - state.s_on) / self.scenario.uah.speed_kmh
        valid = (np.ones(n_check, bool) if cfg.lookahead_h is None
                 else tq <= state.t + cfg.lookahead_h)
        return q, tq, valid

    def check(self, state: FlightState, tm: _Timers):
        """The warning check on the rest of the plan: ``(hits [K + Z] bool, margin
        [K + Z] km)`` (``docs/model.md`` §7)."""
        cfg = self.config
        with tm("check"):
            q, tq, valid = self.check_points(state)
            m_new = self.picture.near_margins(state.view)  # a refresh for these points
            if m_new is None:
                m_new = self.picture.margins(state.view, q, tq)
            conflict = (m_new <= 0.0) & valid[None, :]
            if cfg.warn == "new" and np.any(conflict):
                conflict &= m_new < self.picture.margins(state.plan_view, q, tq) - cfg.warn_tol_km
            hits = np.any(conflict, axis=1)
            streak = np.where(hits, _streak(state, hits.shape[0]) + 1, 0)
            hits = streak >= cfg.warn_confirm
            marg = np.min(np.where(valid[None, :], m_new, np.inf), axis=1)
        return hits, np.asarray(marg), streak

    # -- the loop's two calls ---------------------------------------------------------
    def init(self, key, world_key) -> tuple[FlightState, FlightInfo]:
        """The first observation (the scenario's threats at ``t = 0``) and the pre-plan."""
        tm = _Timers(self.clock)
        true = _world.true_initial_states(self.scenario, self.config.truth)
        k_fc = jax.random.split(key)[1]
        with tm("forecast"):
            view = self.picture.observe(jax.random.fold_in(k_fc, 0), 0.0, true, 0.0)
        start = np.asarray(self.scenario.start, np.float64)
        rec, path, view = self.plan(key, view, 0, start, 0.0, tm)
        state = FlightState(world_key, 0, 0.0, 0, true, path, 0.0, view, view, 1, False,
                            np.zeros(len(self.picture.radius), np.int64))
        return state, FlightInfo(0.0, start, _xy(true), _xy(true), rec, tm.s,
                                 np.zeros(1), start[None], self.picture.health(view))

    def step(self, key, state: FlightState) -> tuple[FlightState, FlightInfo]:
        """One control step: fly, observe, check, replan on a warning."""
        tm = _Timers(self.clock)
        state, info, marg = self.advance(key, state, tm)
        if marg is not None:
            pos = info.position
            rec, path, view = self.plan(key, state.view, state.n_plans, pos, state.t, tm,
                                        warning=pos, old_margin=marg, old_path=state.path)
            state, info = self.replanned(state, info, rec, path, view)
        return state, info._replace(timings=tm.s)

    def advance(self, key, state: FlightState, tm: _Timers):
        """A control step up to its replan: fly, observe, check. ``(state, info,
        margin)``: ``margin`` (``[K + Z]`` km, the rest of the plan's margins) when a
        warning calls for a replan from ``info.position`` at ``state.t``, else ``None``
        (:meth:`step` then plans, and :meth:`replanned` takes the new plan)."""
        state, info = self.fly_step(state, tm)
        if state.done:
            return state, info, None
        view0 = state.view
        state, obs = self.observe(key, state, tm)
        ok = self.picture.health(state.view) if state.view is not view0 else (True, True)
        info = info._replace(observed_xy=_xy(obs), forecast_ok=ok)
        if not self._may_replan(state):
            return state, info, None
        hits, marg, streak = self.check(state, tm)
        state = state._replace(streak=streak)
        if np.any(hits) and _left_km(self.scenario, info.position) > 2.0 * self._step_km:
            if state.view.pending is not None:
                # The picture computed only the zones near the rest of the plan; the
                # replan needs all of them, and its record the rest of the plan's
                # margin to each (the same numbers the whole picture gives there).
                with tm("forecast"):
                    state = state._replace(view=self.picture.complete(state.view))
                with tm("check"):
                    q, tq, valid = self.check_points(state)
                    m = self.picture.margins(state.view, q, tq)
                    marg = np.min(np.where(valid[None, :], m, np.inf), axis=1)
            return state, info, marg
        return state, info, None

    def replanned(self, state: FlightState, info: FlightInfo, rec: PlanRecord,
                  path: Polyline, view: PictureView) -> tuple[FlightState, FlightInfo]:
        """The state and info of a step after its replan (``rec``, its polyline and the
        view it was made against)."""
        state = state._replace(path=path, s_on=0.0, view=view, plan_view=view,
                               n_plans=state.n_plans + 1,
                               streak=np.zeros_like(np.asarray(state.streak)))
        ok = tuple(a and b for a, b in zip(info.forecast_ok, self.picture.health(view)))
        return state, info._replace(plan=rec, forecast_ok=ok)

    # -- helpers ----------------------------------------------------------------------
    @functools.cached_property
    def terrain(self):
        """The scenario's :class:`~uah_jax.Terrain`, built once per flight (every control
        step of every world reads it)."""
        return self.scenario.terrain_model()

    @functools.cached_property
    def _motion_dt(self) -> np.float32:
        """The true world's motion step, h (float32, as the world's parameters hold it):
        step m starts at ``float32(m) * dt``, the product the world's program would
        form, computed on the host without a device call per step."""
        return np.asarray(self.world_params.dt)[0]

    @property
    def planes(self) -> str:
        """The plans' waypoint planes (:data:`uah_jax.PLANES`), ``"auto"`` resolved from
        the scenario's S→T, not from a replanning start: every plan of the mission uses
        one frame (``docs/model.md`` §2.2)."""
        return resolve_planes(self.scenario)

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
                    warn_confirm=c.warn_confirm, track_step_km=c.track_step_km,
                    max_steps=c.max_steps, max_replans=c.max_replans,
                    forecast_options=c.forecast_options, horizon_h=c.horizon_h,
                    dt_h=c.dt_h, planes=self.planes,
                    defaults=c.defaults.to_dict(),
                    truth=None if c.truth is None else c.truth._asdict(),
                    planner=getattr(p, "algo", getattr(p, "__name__", "custom")),
                    planner_options=getattr(p, "options", {}))


def flight(scenario: Scenario, *, strategy: str = "replan", planner: Callable | None = None,
           n_waypoints: int = 16, segment_samples: int | None = None, control_slices: int = 1,
           predict_every: int = 1, obs_sigma_km: float | None = None,
           lookahead_h: float | None = None, warn: str = "new",
           warn_tol_km: float | None = None, warn_confirm: int = 2,
           track_step_km: float | None = None, max_steps: int | None = None,
           max_replans: int | None = None, forecast_options: dict | None = None,
           truth=None) -> Flight:
    """The :class:`Flight` of one mission (arguments as :func:`fly`), validated."""
    check_choice("strategy", strategy, STRATEGIES)
    if not isinstance(scenario, Scenario):
        raise TypeError(f"`scenario` (={scenario!r}) must be a Scenario")
    control_slices = check_int("control_slices", control_slices, 1)
    predict_every = check_int("predict_every", predict_every, 1)
    n_waypoints = check_int("n_waypoints", n_waypoints, 1)
    if segment_samples is not None:
        check_int("segment_samples", segment_samples, 0)
    for name, v, lo_open in (("obs_sigma_km", obs_sigma_km, False),
                             ("warn_tol_km", warn_tol_km, False),
                             ("track_step_km", track_step_km, True)):
        if v is not None:
            check_float(name, v, 0.0, lo_open=lo_open)
    if lookahead_h is not None:
        lookahead_h = check_float("lookahead_h", lookahead_h, 0.0, lo_open=True)
    check_choice("warn", warn, WARNINGS)
    warn_confirm = check_int("warn_confirm", warn_confirm, 1)
    max_replans = check_optional_int("max_replans", max_replans, 0)
    truth = _world.truth_of(truth)
    truth = None if truth == _world.Truth() else truth  # the model: today's programs
    if not scenario.threats:
        raise ValueError("`scenario` has no threats (nothing to fly against)")
    fopts = default_forecast_options() if forecast_options is None else dict(forecast_options)
    predictive = strategy in ("predict", "replan")
    # The driver reports a forecast's overflow once per mission (fly), not per forecast.
    picture = threat_picture(scenario, "forecast" if predictive else "static",
                             forecast_options={**fopts, "check": False})
    dt = picture.dt_h
    given = dict(segment_samples=segment_samples, obs_sigma_km=obs_sigma_km,
                 warn_tol_km=warn_tol_km, track_step_km=track_step_km)
    known = {k: v for k, v in picture.options.items() if k not in ("check", "obs_sigma_km")}
    d = defaults_for(scenario, horizon_h=picture.horizon_h, n_waypoints=n_waypoints,
                     **known, **{k: v for k, v in given.items() if v is not None})
    if max_steps is None:
        straight_h = picture.horizon_h / 1.5
        max_steps = int(math.ceil(4 * straight_h / (control_slices * dt)))
    max_steps = check_int("max_steps", max_steps, 1)
    recorded = {**{k: v for k, v in picture.options.items() if k != "check"},
                "check": fopts.get("check", True)}
    config = FlightConfig(strategy, n_waypoints, d.segment_samples, control_slices,
                          predict_every, d.obs_sigma_km, lookahead_h, warn, d.warn_tol_km,
                          warn_confirm, d.track_step_km, max_steps, max_replans, recorded,
                          picture.horizon_h, dt, d, truth)
    wparams = _world.world_params(scenario, dt_h=dt, t_total=picture.horizon_h,
                                  speed_model=picture.speed_model, truth=truth)
    planner = planner if planner is not None else recommended_planner()
    return Flight(scenario, config, picture, planner, wparams)


def fly(key, scenario: Scenario, *, strategy: str = "replan", world_key=None,
        planner: Callable | None = None, n_waypoints: int = 16,
        segment_samples: int | None = None, control_slices: int = 1, predict_every: int = 1,
        obs_sigma_km: float | None = None, lookahead_h: float | None = None,
        warn: str = "new", warn_tol_km: float | None = None, warn_confirm: int = 2,
        track_step_km: float | None = None, max_steps: int | None = None,
        max_replans: int | None = None,
        forecast_options: dict | None = None, truth=None,
        progress: Callable | None = None) -> Mission:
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
        segment_samples: cost samples inside each segment; default derived from the
            segment length and the smallest R_max (:func:`uah_jax.defaults_for`; 4 on the
            paper's maps).
        control_slices: forecast slices per control step (1: one slice, whose length
            ``dt_h`` is derived from the scenario: 2 simulated minutes on the paper's
            maps, less on a short mission).
        predict_every: refresh the picture every this many control steps (>= 1).
        obs_sigma_km: position noise of the observations, km (>= 0); the refreshed
            forecasts start their particles with the same noise; default R_min / 60
            (0.5 km on the paper's maps).
        lookahead_h: warning look-ahead, h; ``None``: the whole rest of the plan.
        warn: the collision-warning criterion (:data:`WARNINGS`, ``docs/model.md`` §7):
            ``"new"`` (default) warns when a checked point of the rest of the plan is
            within R_max of the newest picture *and* at least ``warn_tol_km`` closer than
            it was in the picture the plan was made against (a new or deeper conflict);
            ``"any"`` warns whenever a checked point is within R_max (then a plan that
            could not clear a zone warns, and replans, at every check).
        warn_tol_km: the "closer by" of ``warn="new"``, km (>= 0); default one cell of
            the forecast's grid (its resolution).
        warn_confirm: a threat or zone warns only after this many consecutive checks
            found it in (new) conflict with the rest of the plan (``docs/model.md`` §7):
            2 (default) ignores a conflict that one noisy refresh raises and the next
            does not confirm, such as the first refresh after a pre-plan made on exact
            states; 1 warns at once (the paper).
        track_step_km: the largest spacing of the recorded flown track, km; default
            min(terrain cell, R_min / 8). The track holds every waypoint passed too.
        max_steps: control-step limit; default 4 × the straight S→T flight time.
        max_replans: stop replanning after this many (``None``: no limit).
        forecast_options: options of :func:`uah_jax.forecast` (default
            :func:`default_forecast_options`); the horizon is fixed by the driver.
        truth: how the true threats move (``docs/model.md`` §7, "Worlds the forecast
            gets wrong"): ``None`` or ``"model"``: as the forecast assumes; a name of
            :data:`~uah_jax.mission.world.TRUTHS` (``"faster"``, ``"persistent"``,
            ``"pursuit"``), a dict of :class:`~uah_jax.mission.world.Truth` fields or a
            ``Truth``: worlds the forecast gets wrong.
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
                warn_confirm=warn_confirm, track_step_km=track_step_km,
                max_steps=max_steps, max_replans=max_replans,
                forecast_options=forecast_options, truth=truth)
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
    _report_forecasts(fl, infos)
    with _interrupts_held() as held:
        mission = _record(fl, infos, status)
        mission.exposure = exposure_of(mission)
    if held:
        mission.status = "interrupted"
    mission.timings["total"] = time.perf_counter() - t_start
    return mission


def _report_forecasts(fl: Flight, infos: list[FlightInfo]) -> None:
    """One warning per mission when any of its forecasts overflowed a crop or its
    distance rows (each forecast's own warning is off in the driver's picture)."""
    if not fl.config.forecast_options.get("check", True):
        return
    n = len(infos)
    bad_fit = sum(1 for i in infos if not i.forecast_ok[0])
    bad_exact = sum(1 for i in infos if not i.forecast_ok[1])
    o = fl.picture.options
    if bad_fit:
        warnings.warn(f"forecast: a particle cloud overflowed its crop in {bad_fit} of {n} "
                      f"control steps (crop_cells={o.get('crop_cells')}); its zone is "
                      "clipped there. Raise it: fly(..., forecast_options={'crop_cells': "
                      f"{2 * int(o.get('crop_cells') or 64)}}}) or uah-jax plan --forecast "
                      "crop_cells=N", stacklevel=3)
    if bad_exact:
        warnings.warn(f"forecast: a no-fly zone spanned more rows than distance_rows="
                      f"{o.get('distance_rows')} in {bad_exact} of {n} control steps (its "
                      "distances are upper bounds there). Raise it: forecast_options="
                      "{'distance_rows': N} or --forecast distance_rows=N", stacklevel=3)


def _record(fl: Flight, infos: list[FlightInfo], status: str) -> Mission:
    """The :class:`~uah_jax.mission.Mission` of the steps flown (exposure not yet set)."""
    mission = Mission(scenario=fl.scenario.to_dict(), strategy=fl.config.strategy,
                      options=fl.options(), status=status, radius=fl.picture.radius,
                      kinds=list(fl.picture.kinds))
    mission.plans = [i.plan for i in infos if i.plan is not None]
    # The track is the path flown: every waypoint passed and points track_step_km apart.
    mission.track_t = np.concatenate([np.asarray(i.flown_t, np.float64).reshape(-1)
                                      for i in infos]) if infos else np.zeros(0)
    mission.track_xyz = (np.concatenate([np.asarray(i.flown, np.float64).reshape((-1, 3))
                                         for i in infos]) if infos else np.zeros((0, 3)))
    mission.threat_t = np.asarray([i.t for i in infos], np.float64)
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


def _left_km(scenario: Scenario, pos) -> float:
    """How far T still is: along x on the paper's x-planes (eq. 1), else in a straight
    line (the rotated frame, ``docs/model.md`` §2.2)."""
    tx, ty, _ = scenario.target
    if resolve_planes(scenario) == "x":
        return float(tx - pos[0])
    return math.hypot(tx - pos[0], ty - pos[1])


def _streak(state: FlightState, n: int) -> np.ndarray:
    return np.zeros(n, np.int64) if state.streak is None else np.asarray(state.streak)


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


def _threats_at(mission: Mission, times) -> np.ndarray:
    """``[K, N, 2]`` the true threat positions at ``times``: linear between the recorded
    control-step states (``threat_t``; a record whose track has the same times is used
    as is)."""
    xy = np.asarray(mission.threat_xy, np.float64)
    tt = np.asarray(mission.threat_t, np.float64)
    if tt.shape == times.shape and np.array_equal(tt, times):
        return xy
    if xy.shape[1] == 0:
        return np.zeros((xy.shape[0], len(times), 2))
    return np.stack([np.stack([np.interp(times, tt, xy[k, :, c]) for c in range(2)], -1)
                     for k in range(xy.shape[0])])


def exposure_of(mission: Mission) -> dict:
    """The true exposure of a mission's flown track (host dict of floats and lists): to
    the true threats and to the scenario's no-fly zones (arrays ``[K + Z]``)."""
    k = np.asarray(mission.threat_xy).shape[0]
    if len(mission.track_t) < 2:
        n = len(mission.radius)
        return dict(time_h=0.0, distance_km=0.0, time_per_threat_h=np.zeros(n),
                    closest_km=np.full(n, np.inf), margin_km=np.full(n, np.inf))
    # The threats are known at the control steps (threat_t) and move linearly between
    # them; the track is denser. Padded to 64 points or the next power of two by
    # repeating the last one (zero-length, zero-time segments add nothing): few compiled
    # programs for missions of any length.
    tt = np.asarray(mission.track_t, np.float64)
    txy = _threats_at(mission, tt)
    n = len(tt)
    pad = max(64, 1 << (n - 1).bit_length()) - n
    edge = lambda a, axis: np.concatenate(  # noqa: E731
        [a, np.repeat(np.take(a, [-1], axis=axis), pad, axis=axis)], axis=axis)
    e = _exposure_jit(edge(tt, 0), edge(np.asarray(mission.track_xyz, np.float64), 0),
                      edge(txy, 1),
                      np.asarray(mission.radius)[:k], np.ones(k, bool),
                      zones=_mission_zones(mission))
    e = jax.device_get(e)
    return dict(time_h=float(e.time_h), distance_km=float(e.distance_km),
                time_per_threat_h=np.asarray(e.time_per_threat_h, np.float64),
                closest_km=np.asarray(e.closest_km, np.float64),
                margin_km=np.asarray(e.margin_km, np.float64))
