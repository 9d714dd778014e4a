"""True exposure of plans over many worlds, and the four strategies side by side.

:func:`evaluate_plans` scores fixed plans (flown from S at ``t = 0`` at constant speed,
never replanned: the ``"static"`` and ``"predict"`` strategies) against many true worlds
in one vmapped program; world ``i`` is the same realisation :func:`~uah_jax.mission.fly`
meets with ``world_key=world_keys[i]`` (:mod:`uah_jax.mission.world`).
:func:`compare_strategies` flies the replanning strategies world by world and scores
the fixed plans over (many more) worlds.
"""

from __future__ import annotations

import functools
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from uah_jax.defaults import defaults_for
from uah_jax.mission import world as _world
from uah_jax.mission._exposure import exposure
from uah_jax.mission.driver import STRATEGIES, fly, polyline
from uah_jax.scenario import Scenario
from uah_jax.threats.forecast.inputs import default_horizon
from uah_jax.threats.polygons import polygon_field
from uah_jax.threats.slots import threat_slots

__all__ = ["evaluate_plans", "compare_strategies", "world_keys"]


def world_keys(seed: int, n: int):
    """``[n]`` world keys from one seed (the benchmark's and the CLI's worlds); key ``i``
    does not depend on ``n``."""
    base = jax.random.fold_in(jax.random.key(seed), 0x3011D)
    return jax.vmap(lambda i: jax.random.fold_in(base, i))(jnp.arange(n, dtype=jnp.uint32))


@functools.partial(jax.jit, static_argnames=("substeps",))
def _batched_exposure(times, points, threat_xy, radius, active, zones=None, substeps=8):
    return jax.vmap(lambda xy: exposure(times, points, xy, radius, active, zones=zones,
                                        substeps=substeps))(threat_xy)


def evaluate_plans(world_keys, scenario: Scenario, plans, *, control_slices: int = 1,
                   dt_h: float | None = None, speed_model: str = "recover",
                   track_step_km: float | None = None, truth=None) -> list[dict]:
    """True exposure of fixed plans over many worlds (one vmapped program per plan).

    Args:
        world_keys: ``[B]`` typed world keys.
        scenario: the :class:`~uah_jax.Scenario`.
        plans: waypoint arrays ``[n+2, 3]`` (e.g. ``mission.plans[0].waypoints``), each
            flown from its first point at ``t = 0``.
        control_slices, dt_h, speed_model, track_step_km: as in
            :func:`~uah_jax.mission.fly` (``None``: derived from the scenario,
            :func:`uah_jax.defaults_for`); the track is the path flown, sampled as a
            flight records it, and the true threats move linearly between control steps.
        truth: how the true threats move, as in :func:`~uah_jax.mission.fly` (a
            pursuing world depends on the plan flown: one realisation per plan then).

    Returns:
        One dict per plan of ``[B]`` NumPy arrays: ``time_h``, ``distance_km``, ``any``
        (bool, exposed at all) and ``margin_km`` ``[B, K + Z]`` (the K threats, then the
        scenario's Z no-fly zones, which count as exposure as :func:`fly`'s record does,
        ``docs/model.md`` §7); plus ``length_km``.
    """
    d = defaults_for(scenario, dt_h=dt_h, track_step_km=track_step_km)
    dt_h, step_km = d.dt_h, d.track_step_km
    v = scenario.uah.speed_kmh
    cdt = control_slices * dt_h
    horizon = default_horizon(scenario)
    truth = _world.truth_of(truth)
    truth = None if truth == _world.Truth() else truth
    params = _world.world_params(scenario, dt_h=dt_h, t_total=horizon, speed_model=speed_model,
                                 truth=truth)
    init = _world.true_initial_states(scenario, truth)
    terrain = scenario.terrain_model()
    slots = threat_slots(scenario)
    zones = polygon_field(scenario) if scenario.zones else None
    paths = [polyline(wps) for wps in plans]
    steps = [int(math.ceil(p.length / v / cdt - 1e-9)) for p in paths]
    # One realisation of the worlds for all plans, at least as long as the forecast
    # horizon: step m of a world depends on m only, so a longer track starts with the
    # shorter one, and every plan of a scenario reuses one compiled program.
    n_steps = control_slices * max([int(math.ceil(horizon / cdt - 1e-9))] + steps)
    chase = truth is not None and truth.pursue > 0
    if not chase:
        xy = _world.world_tracks(world_keys, init, params, terrain, n_steps=n_steps,
                                 truth=truth)  # [B, K, n_steps + 1, 2]
    out = []
    for path, j in zip(paths, steps):
        if chase:  # the threats head for the UAH where it is at each motion step
            uah = path.at(np.minimum(np.arange(n_steps) * dt_h * v, path.length))[:, :2]
            xy = _world.world_tracks(world_keys, init, params, terrain, n_steps=n_steps,
                                     truth=truth, uah_xy=uah)
        t_arr = path.length / v
        ctimes = np.concatenate([np.arange(j) * cdt, [t_arr]])  # control steps
        times, pts = flown_track(path, v, cdt, step_km)
        idx = np.arange(j) * control_slices
        frac = (t_arr - (j - 1) * cdt) / cdt
        end = xy[:, :, j * control_slices]
        last = (1 - frac) * xy[:, :, (j - 1) * control_slices] + frac * end
        txy = jnp.concatenate([xy[:, :, idx], last[:, :, None]], axis=2)
        # Linear between control steps at the track's times (as exposure_of reads a
        # flight's record).
        i = np.clip(np.searchsorted(ctimes, times, side="right") - 1, 0, len(ctimes) - 2)
        w = np.clip((times - ctimes[i]) / np.maximum(ctimes[i + 1] - ctimes[i], 1e-300),
                    0.0, 1.0)[None, None, :, None]
        dense = (1 - w) * txy[:, :, i] + w * txy[:, :, i + 1]
        e = jax.device_get(_batched_exposure(times, pts, dense, slots.radius, slots.active,
                                             zones))
        out.append(dict(time_h=np.asarray(e.time_h), distance_km=np.asarray(e.distance_km),
                        any=np.asarray(e.time_h) > 0, margin_km=np.asarray(e.margin_km),
                        length_km=path.length))
    return out


def flown_track(path, speed_kmh: float, control_h: float, step_km: float):
    """``(times [N] h, points [N, 3])``: a plan flown from its start at t = 0 at constant
    speed, recorded as :func:`~uah_jax.mission.fly` records its track (per control step,
    every waypoint passed and points at most ``step_km`` apart; each step's last point at
    the step's time)."""
    adv = speed_kmh * control_h
    ts, ps = [np.zeros(1)], [path.at(np.zeros(1))]
    s_on, t = 0.0, 0.0
    while True:
        arrive = adv >= path.length - s_on
        s_end = path.length if arrive else s_on + adv
        s, q = path.samples(s_on, s_end, step_km)
        tt = t + (s - s_on) / speed_kmh
        tt[-1] = t + ((path.length - s_on) / speed_kmh if arrive else control_h)
        ts.append(tt)
        ps.append(q)
        if arrive:
            return np.concatenate(ts), np.concatenate(ps)
        s_on, t = s_end, t + control_h


def compare_strategies(key, scenario: Scenario, *, worlds: int = 20,
                       fixed_worlds: int = 1000, seed: int = 0, strategies=STRATEGIES,
                       progress=None, flown=None, **fly_options) -> dict:
    """The strategies' true exposure, path length and compute time on the same worlds.

    Replanning strategies fly ``worlds`` worlds one by one; the fixed-plan strategies
    plan once (their plan does not depend on the world) and are scored over
    ``fixed_worlds`` worlds with :func:`evaluate_plans` (the first ``worlds`` of which are
    the replanning strategies' worlds). ``flown`` may hold missions already flown with
    the same ``key`` and options in world 0 (``world_keys(seed, n)[0]``), by strategy;
    they are reused instead of flown again.

    Returns:
        ``{strategy: {"worlds", "mean_time_min", "mean_distance_km", "frac_exposed",
        "path_length_km", "compute_s", "plan_success", "replans"}}``: ``plan_success``
        is the fraction of the strategy's plans (pre-plans and replans) that ``assess``
        calls a success against the field they were planned on; ``replans`` the mean
        number of replans per mission; ``compute_s`` the mean planning compute per
        mission (forecasts, tables, solves, checks).
    """
    n_all = max(worlds, fixed_worlds)
    wk = world_keys(seed, n_all)
    res = {}
    flown = dict(flown or {})

    def fly_in(strat, i):
        if i == 0 and strat in flown:
            return flown[strat]
        return fly(key, scenario, strategy=strat, world_key=wk[i], **fly_options)

    for strat in strategies:
        t0 = time.perf_counter()
        if strat in ("static", "predict"):
            m = fly_in(strat, 0)
            cs = m.options["control_slices"]
            dt = m.options["forecast_options"].get("dt_h")
            sm = m.options["forecast_options"].get("speed_model", "recover")
            plan_s = _compute_s(m)
            e = evaluate_plans(wk[:fixed_worlds], scenario, [m.plans[0].waypoints],
                               control_slices=cs, dt_h=dt, speed_model=sm,
                               track_step_km=m.options.get("track_step_km"),
                               truth=fly_options.get("truth"))[0]
            res[strat] = dict(worlds=int(fixed_worlds),
                              mean_time_min=float(e["time_h"].mean() * 60),
                              mean_distance_km=float(e["distance_km"].mean()),
                              frac_exposed=float(e["any"].mean()),
                              path_length_km=float(e["length_km"]), compute_s=plan_s,
                              plan_success=float(m.plans[0].success), replans=0.0,
                              eval_s=time.perf_counter() - t0)
        else:
            tt, dd, ln, cs_, ok, nr = [], [], [], [], [], []
            for i in range(worlds):
                m = fly_in(strat, i)
                tt.append(m.exposure["time_h"])
                dd.append(m.exposure["distance_km"])
                ln.append(m.path_length_km)
                cs_.append(_compute_s(m))
                ok.extend(p.success for p in m.plans)
                nr.append(m.n_replans)
                if progress is not None:
                    progress(strat, i + 1, worlds)
            tt = np.asarray(tt)
            res[strat] = dict(worlds=int(worlds), mean_time_min=float(tt.mean() * 60),
                              mean_distance_km=float(np.mean(dd)),
                              frac_exposed=float((tt > 0).mean()),
                              path_length_km=float(np.mean(ln)),
                              compute_s=float(np.mean(cs_)),
                              plan_success=float(np.mean(ok)), replans=float(np.mean(nr)))
    return res


def _compute_s(m) -> float:
    """A mission's planning compute: forecasts, distance tables, solves, warning checks."""
    return float(sum(m.timings.get(k, 0.0) for k in ("forecast", "table", "solve", "check")))
