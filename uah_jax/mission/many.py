"""Many true worlds at once: the replanning loop of :func:`~uah_jax.mission.fly` flown
over a batch of worlds in lockstep (``docs/model.md`` §7, "Many worlds at once").

:func:`fly_many` flies one strategy in ``W`` worlds (one world key each) with one
helicopter key, and returns, for every world, what :func:`~uah_jax.mission.fly` returns
for it (its exposure, flown length, replans, compute; the whole
:class:`~uah_jax.mission.Mission` records on request). The loop is the thin driver's
Python loop over control steps; inside a step the worlds move together:

* **the pre-plan is made once.** Every world starts from the same observation (the
  scenario's threats at ``t = 0``) with the same helicopter key, so ``fly`` would make
  the same pre-plan in each; it is planned once and shared.
* **the replans of one step can be solved as one batch** (``replan_batch > 1``): the
  worlds whose check warned at this step build their problems (each against its own
  picture, from its own warning point and time) and the planner solves them together
  (``jax.vmap`` over the problems, in batches of 2, 4, ... ``replan_batch``: few
  compiled programs). A batched plan equals the lone plan only to
  float32 rounding (XLA orders a batched reduction differently), and a stochastic
  search amplifies that: after 20 000 evaluations two plans from the same key can
  differ by a kilometre. So the default, ``replan_batch=1``, solves each replan with the
  very program ``fly`` runs: every world's record is then **bit for bit** what ``fly``
  records for it, whatever the number of worlds, their order or the chunking. On a
  CPU the batch gains little (8 replans together ~1.3x faster than one by one, and
  replans are a small part of a mission's time); on a GPU it is the setting to use.
* **the forecast refreshes and checks run per world**, each the program ``fly`` runs.
  On a CPU, ``vmap`` of the forecast over worlds is *slower* per world than one world
  at a time (its chunked loops keep 32 crops in cache across the 31 bisection passes of
  the zone threshold, and a batch of worlds does not fit), so the driver dispatches
  them one by one; on a GPU a batched forecast would be the next step.

Worlds run in chunks (``chunk_worlds``) so that the pictures held between steps stay
within a memory cap; ``devices`` splits the chunks over devices (one thread each).
With ``replan_batch=1`` a world's result does not depend on the chunking or on the
other worlds of the run.

A ``KeyboardInterrupt`` ends the run early with what was flown: unfinished worlds are
``"interrupted"``.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from uah_jax._checks import check_int
from uah_jax._io import atomic_write, to_jsonable
from uah_jax.mission.driver import (
    TIMERS,
    Flight,
    FlightInfo,
    FlightState,
    _interrupts_held,
    _record,
    _Timers,
    exposure_of,
    flight,
)
from uah_jax.mission.record import Mission
from uah_jax.scenario import Scenario

__all__ = ["fly_many", "ManyMissions", "compare_worlds", "WorldComparison", "WORLD_METRICS",
           "PICTURE_MEMORY_BYTES"]

#: The per-world measures of :meth:`ManyMissions.per_world` (lower is better for each).
WORLD_METRICS = ("exposure_min", "exposure_km", "length_km", "replans", "compute_s")

#: Cap on the pictures :func:`fly_many` holds between control steps (the newest
#: forecast zones and the zones each plan was made against, per world), bytes; it sets
#: the default ``chunk_worlds``.
PICTURE_MEMORY_BYTES = 2 << 30

_PLAN_TIMERS = ("forecast", "table", "solve", "check")


@dataclasses.dataclass
class ManyMissions:
    """What :func:`fly_many` returns: one strategy flown in ``n_worlds`` worlds.

    Per-world arrays (world ``i`` is ``world_keys[i]``):

    Attributes:
        strategy: the strategy flown.
        options: the missions' options (``Mission.options``, the same for every world).
        time_h, distance_km: ``[W]`` true exposure: time (h) and 3-D distance (km)
            flown within R_max of a true threat or a zone's margin (``docs/model.md`` §7).
        length_km: ``[W]`` 3-D length of the track flown.
        replans: ``[W]`` int, replans made.
        steps: ``[W]`` int, control steps flown.
        arrived: ``[W]`` bool, the mission reached T.
        status: ``W`` strings, as ``Mission.status``.
        plans_ok: ``[W]`` bool, every plan of the world was a success against the
            picture it was made against (``assess``).
        compute_s: ``[W]`` planning compute of the world, s (forecasts, tables, solves,
            checks, without compilation; the shared pre-plan counted in every world, a
            batched replan's solve split over its batch).
        time_per_threat_h, closest_km, margin_km: ``[W, K + Z]`` the exposure per
            threat, then per zone.
        kinds, radius: ``K + Z`` slot kinds and R_max (km).
        timings: seconds of the whole run by timer (``uah_jax.mission.driver.TIMERS``,
            ``total``).
        missions: the ``W`` :class:`~uah_jax.mission.Mission` records
            (``fly_many(..., records=True)``), else ``None``.
    """

    strategy: str
    options: dict
    time_h: np.ndarray
    distance_km: np.ndarray
    length_km: np.ndarray
    replans: np.ndarray
    steps: np.ndarray
    arrived: np.ndarray
    status: list
    plans_ok: np.ndarray
    compute_s: np.ndarray
    time_per_threat_h: np.ndarray
    closest_km: np.ndarray
    margin_km: np.ndarray
    kinds: list
    radius: np.ndarray
    timings: dict
    missions: list | None = None

    @property
    def n_worlds(self) -> int:
        """W."""
        return int(len(self.time_h))

    def per_world(self) -> dict:
        """``{metric: [W] float64}`` for :data:`WORLD_METRICS` (exposure in minutes and
        km, flown length, replans, compute): the input of
        :func:`~uah_jax.mission.paired_comparison`."""
        return dict(exposure_min=np.asarray(self.time_h, np.float64) * 60.0,
                    exposure_km=np.asarray(self.distance_km, np.float64),
                    length_km=np.asarray(self.length_km, np.float64),
                    replans=np.asarray(self.replans, np.float64),
                    compute_s=np.asarray(self.compute_s, np.float64))

    def summary(self) -> dict:
        """Means over the worlds, with the fraction exposed and the success rates."""
        pw = self.per_world()
        n = max(self.n_worlds, 1)
        out = {k: float(np.mean(v)) if len(v) else float("nan") for k, v in pw.items()}
        out.update(worlds=self.n_worlds, frac_exposed=float(np.sum(self.time_h > 0) / n),
                   arrived=float(np.sum(self.arrived) / n),
                   plans_ok=float(np.sum(self.plans_ok) / n),
                   seconds_per_world=float(self.timings.get("total", 0.0) / n))
        return out

    def table(self) -> str:
        """A short text summary (means ± standard errors over the worlds)."""
        pw, s = self.per_world(), self.summary()
        n = self.n_worlds

        def ms(v):
            se = float(np.std(v, ddof=1) / math.sqrt(n)) if n > 1 else 0.0
            return f"{float(np.mean(v)):.3f} ± {se:.3f}"

        return "\n".join([
            f"{self.strategy}: {n} worlds, {s['arrived']:.0%} arrived, plans a success in "
            f"{s['plans_ok']:.0%}, exposed in {s['frac_exposed']:.0%}",
            f"  exposure {ms(pw['exposure_min'])} min, {ms(pw['exposure_km'])} km; "
            f"length {ms(pw['length_km'])} km; replans {ms(pw['replans'])}",
            f"  {s['seconds_per_world']:.2f} s per world ({self.timings.get('total', 0):.1f} s "
            f"in all, {self.timings.get('compile', 0):.1f} s compiling)"])

    def to_dict(self) -> dict:
        """JSON-able (the records, if any, are left out: save them one by one)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
             if f.name != "missions"}
        return to_jsonable(d)

    @classmethod
    def from_dict(cls, d: dict) -> ManyMissions:
        """The inverse of :meth:`to_dict` (without records)."""
        def arr(k, dt):
            v = d[k]
            if dt is np.float64:  # to_jsonable writes NaN as None and infinities as text
                v = np.asarray(v, object)
                v = np.where(v == None, np.nan, v)  # noqa: E711
            return np.asarray(v, dt)

        return cls(strategy=d["strategy"], options=dict(d["options"]),
                   time_h=arr("time_h", np.float64), distance_km=arr("distance_km", np.float64),
                   length_km=arr("length_km", np.float64), replans=arr("replans", np.int64),
                   steps=arr("steps", np.int64), arrived=arr("arrived", bool),
                   status=list(d["status"]), plans_ok=arr("plans_ok", bool),
                   compute_s=arr("compute_s", np.float64),
                   time_per_threat_h=arr("time_per_threat_h", np.float64),
                   closest_km=arr("closest_km", np.float64),
                   margin_km=arr("margin_km", np.float64), kinds=list(d["kinds"]),
                   radius=arr("radius", np.float64), timings=dict(d["timings"]))

    def save(self, path) -> str:
        """Writes :meth:`to_dict` as JSON (atomically); returns the path."""
        import json

        atomic_write(path, json.dumps(self.to_dict(), indent=1, allow_nan=False))
        return str(path)


def _slim(view):
    """A picture view reduced to what the warning check reads (zones, slice times, crop
    origins): the zones a plan was made against, held for ``warn="new"`` without the
    plan's distance table or the occupancy and probability crops."""
    fc = view.forecast
    if fc is None:
        return view
    return view._replace(forecast=fc._replace(table=None, exact=None, occupancy_crop=None,
                                              prob_crop=None, tracks=None),
                         field=None)


def _nbytes(tree) -> int:
    return int(sum(getattr(a, "nbytes", 0) for a in jax.tree.leaves(tree)))


def _chunk_worlds(fl: Flight, view, n: int) -> int:
    """Worlds per chunk: as many as keep two zone pictures per world (and a full one
    in flight) within :data:`PICTURE_MEMORY_BYTES`."""
    per = 2 * _nbytes(_slim(view)) + _nbytes(view._replace(field=None))
    return max(1, min(n, PICTURE_MEMORY_BYTES // max(per, 1)))


class _World:
    """One world's mission in progress: its state, the infos of its steps, its status
    (``None`` while it flies)."""

    __slots__ = ("state", "infos", "status")

    def __init__(self, state: FlightState, info0: FlightInfo):
        self.state, self.infos, self.status = state, [info0], None


def _solve_batch(fl: Flight, keys, problems, replan_batch: int):
    """The planner on a list of problems: ``[(out, E, solve_s)]`` in order. Lone
    problems (and planners without a batched form) run one by one, the rest in
    batches of powers of two up to ``replan_batch`` (few compiled programs)."""
    many = getattr(fl.planner, "many", None)
    out: list = []
    i, n = 0, len(problems)
    while i < n:
        left = n - i
        if many is None or left == 1 or replan_batch == 1:
            with fl.clock.section() as sec:
                o = fl.planner(keys[i], problems[i])
                E = np.asarray(jax.block_until_ready(o.E))
            out.append((o, E, sec.run_s))
            i += 1
            continue
        size = min(replan_batch, 1 << (left.bit_length() - 1))  # a power of 2, <= left
        take = size
        ks, ps = list(keys[i:i + take]), list(problems[i:i + take])
        kb = jnp.stack(ks)
        pb = jax.tree.map(lambda *a: jnp.stack(a), *ps)
        with fl.clock.section() as sec:
            o = many(kb, pb)
            Eb = np.asarray(jax.block_until_ready(o.E))
        each = sec.run_s / take
        for j in range(take):
            oj = jax.tree.map(lambda a: a[j], o)  # noqa: B023
            out.append((oj, Eb[j], each))
        i += take
    return out


def _fly_chunk(fl: Flight, key, state0: FlightState, info0: FlightInfo, wkeys: Sequence,
               *, replan_batch: int, progress, done_before: int, n_total: int,
               stop: threading.Event) -> list[_World]:
    """Flies the worlds of one chunk in lockstep from the shared pre-plan."""
    cfg = fl.config
    worlds = [_World(state0._replace(world_key=wk), info0) for wk in wkeys]
    try:
        for step in range(1, cfg.max_steps + 1):
            live = [w for w in worlds if w.status is None]
            if not live or stop.is_set():
                break
            asks = []
            for w in live:
                tm = _Timers(fl.clock)
                state, info, marg = fl.advance(key, w.state, tm)
                asks.append((w, tm, state, info, marg))
            warned = [a for a in asks if a[4] is not None]
            if warned:
                probs, keys, views = [], [], []
                for _w, tm, state, info, _ in warned:
                    view, problem = fl.plan_problem(state.view, info.position, state.t, tm)
                    probs.append(problem)
                    views.append(view)
                    keys.append(fl.plan_key(key, state.n_plans))
                solved = _solve_batch(fl, keys, probs, replan_batch)
            plans = {}
            for j, (w, tm, state, info, marg) in enumerate(warned):
                out, E, solve_s = solved[j]
                tm.s["solve"] += solve_s
                pos = info.position
                rec, path, view = fl.plan_record(probs[j], out, E, solve_s, views[j],
                                                 state.n_plans, pos, state.t, tm,
                                                 warning=pos, old_margin=marg,
                                                 old_path=state.path)
                plans[id(w)] = (rec, path, view)
            for w, tm, state, info, _ in asks:
                if id(w) in plans:
                    rec, path, view = plans[id(w)]
                    state, info = fl.replanned(state, info, rec, path, view)
                    # warn="new" compares against the zones this plan was made against
                    state = state._replace(plan_view=_slim(view))
                w.state = state
                w.infos.append(info._replace(timings=tm.s))
                if state.done:
                    w.status = "complete"
            if progress is not None:
                progress(step, cfg.max_steps, done_before + sum(w.status is not None
                                                                for w in worlds), n_total)
    except KeyboardInterrupt:
        stop.set()
        for w in worlds:
            if w.status is None:
                w.status = "interrupted"
    for w in worlds:
        if w.status is None:
            w.status = "interrupted" if stop.is_set() else "step-limit"
    return worlds


def fly_many(key, scenario: Scenario, world_keys, *, strategy: str = "replan",
             planner: Callable | None = None, records: bool = False,
             chunk_worlds: int | None = None, replan_batch: int = 1, devices: Any = None,
             progress: Callable | None = None, **options) -> ManyMissions:
    """Flies one strategy in many true worlds at once (module docstring).

    Args:
        key: typed PRNG key of the helicopter's side, shared by every world (as
            ``fly(key, ..., world_key=world_keys[i])``).
        scenario: the :class:`~uah_jax.Scenario`.
        world_keys: ``[W]`` typed keys of the true worlds (e.g.
            :func:`~uah_jax.mission.world_keys`).
        strategy: one of :data:`~uah_jax.mission.STRATEGIES`.
        planner: as :func:`~uah_jax.mission.fly`; one with a ``many(keys, problems)``
            batched form (:func:`~uah_jax.mission.recommended_planner`,
            :func:`~uah_jax.mission.optim_planner`) solves each step's replans as a batch.
        records: keep every world's :class:`~uah_jax.mission.Mission` record
            (``ManyMissions.missions``; memory grows with W).
        chunk_worlds: worlds flown together; default as many as keep the pictures held
            between steps within :data:`PICTURE_MEMORY_BYTES`.
        replan_batch: the largest batch of replans solved together; 1 (default): one
            by one, each world bit for bit as :func:`~uah_jax.mission.fly` flies it.
        devices: ``None`` (the default device), ``"all"``, an int or a sequence of
            devices: the chunks are split over them, one thread each.
        progress: called as ``progress(step, max_steps, worlds_done, n_worlds)`` after
            every control step of a chunk.
        **options: :func:`~uah_jax.mission.fly`'s other options (``n_waypoints``,
            ``forecast_options``, ``warn``, ...), the same for every world.

    Returns:
        :class:`ManyMissions`.

    Raises:
        ValueError: a bad option (as :func:`~uah_jax.mission.fly`), an empty or
            non-1-D ``world_keys``.

    Examples:
        >>> wk = uah_jax.mission.world_keys(0, 100)
        >>> r = uah_jax.mission.fly_many(jax.random.key(0), uah_jax.scenarios.map1(), wk)
        >>> print(r.table())
    """
    wk = _check_world_keys(world_keys)
    n = len(wk)
    replan_batch = check_int("replan_batch", replan_batch, 1)
    if chunk_worlds is not None:
        chunk_worlds = check_int("chunk_worlds", chunk_worlds, 1)
    fl = flight(scenario, strategy=strategy, planner=planner, **options)
    devs = None if devices is None else _devices(devices)
    t_start = time.perf_counter()
    stop = threading.Event()
    with fl.clock:
        state0, info0 = fl.init(key, wk[0])
        state0 = state0._replace(plan_view=_slim(state0.plan_view))
        size = chunk_worlds or _chunk_worlds(fl, state0.view, n)
        chunks = [list(range(i, min(i + size, n))) for i in range(0, n, size)]
        results: dict[int, list[_World]] = {}
        kw = dict(replan_batch=replan_batch, progress=progress, n_total=n, stop=stop)
        if devs is None or len(devs) == 1:
            with _on(devs[0] if devs else None):
                for ci, idx in enumerate(chunks):
                    if stop.is_set():
                        break
                    results[ci] = _fly_chunk(fl, key, state0, info0, [wk[i] for i in idx],
                                             done_before=ci * size, **kw)
        else:
            _threads(fl, key, state0, info0, wk, chunks, devs, results, size, kw)
    with _interrupts_held() as held:
        worlds: list[_World] = []
        for ci, idx in enumerate(chunks):
            if ci in results:
                worlds.extend(results[ci])
            else:  # never started (interrupted)
                worlds.extend(_World(state0._replace(world_key=wk[i]), info0) for i in idx)
                for w in worlds[-len(idx):]:
                    w.status = "interrupted"
        out = _collect(fl, worlds, records)
    if held:
        out.status = ["interrupted" if s != "complete" else s for s in out.status]
    out.timings["total"] = time.perf_counter() - t_start
    out.timings["compile"] = float(fl.clock.compile_s)
    return out


def _threads(fl, key, state0, info0, wk, chunks, devs, results, size, kw):
    """Chunks over devices: a thread per device takes the next chunk."""
    lock = threading.Lock()
    todo = list(enumerate(chunks))
    errors: list = []

    def work(dev):
        with _on(dev):
            while True:
                with lock:
                    if not todo or kw["stop"].is_set():
                        return
                    ci, idx = todo.pop(0)
                try:
                    results[ci] = _fly_chunk(fl, key, state0, info0, [wk[i] for i in idx],
                                             done_before=ci * size, **kw)
                except BaseException as e:  # noqa: BLE001 - re-raised in the caller
                    errors.append(e)
                    kw["stop"].set()
                    return

    ts = [threading.Thread(target=work, args=(d,), daemon=True) for d in devs]
    for t in ts:
        t.start()
    try:
        for t in ts:
            t.join()
    except KeyboardInterrupt:
        kw["stop"].set()
        for t in ts:
            t.join()
    if errors:
        raise errors[0]


class _on:
    """``jax.default_device(dev)`` (nothing for ``None``)."""

    def __init__(self, dev):
        self.cm = jax.default_device(dev) if dev is not None else None

    def __enter__(self):
        if self.cm is not None:
            self.cm.__enter__()

    def __exit__(self, *a):
        if self.cm is not None:
            self.cm.__exit__(*a)


def _devices(devices) -> list:
    avail = jax.devices()
    if isinstance(devices, str):
        if devices != "all":
            raise ValueError(f"`devices` (={devices!r}) must be 'all', an int or devices")
        return list(avail)
    if isinstance(devices, (int, np.integer)) and not isinstance(devices, bool):
        if not 1 <= int(devices) <= len(avail):
            raise ValueError(f"`devices` (={devices}) must be in [1, {len(avail)}]")
        return list(avail[:int(devices)])
    devs = list(devices)
    if not devs:
        raise ValueError("`devices` must not be empty")
    return devs


def _check_world_keys(world_keys) -> list:
    if isinstance(world_keys, (list, tuple)):
        keys = list(world_keys)
    else:
        arr = world_keys
        if not (hasattr(arr, "dtype") and jax.dtypes.issubdtype(arr.dtype,
                                                                jax.dtypes.prng_key)):
            raise TypeError("`world_keys` must be typed PRNG keys (jax.random.key / "
                            "uah_jax.mission.world_keys), got "
                            f"{type(world_keys).__name__}")
        if arr.ndim != 1:
            raise ValueError(f"`world_keys` must be 1-D, got shape {arr.shape}")
        keys = [arr[i] for i in range(arr.shape[0])]
    if not keys:
        raise ValueError("`world_keys` is empty")
    return keys


def _collect(fl: Flight, worlds: list[_World], records: bool) -> ManyMissions:
    """Each world's :class:`~uah_jax.mission.Mission` (as :func:`fly` records it) and
    the per-world arrays."""
    cols: dict[str, list] = {k: [] for k in (
        "time_h", "distance_km", "length_km", "replans", "steps", "arrived", "status",
        "plans_ok", "compute_s", "time_per_threat_h", "closest_km", "margin_km")}
    missions = [] if records else None
    timings = dict.fromkeys(TIMERS, 0.0)
    for w in worlds:
        m: Mission = _record(fl, w.infos, w.status)
        m.exposure = exposure_of(m)
        e = m.exposure
        cols["time_h"].append(e["time_h"])
        cols["distance_km"].append(e["distance_km"])
        cols["length_km"].append(m.path_length_km)
        cols["replans"].append(m.n_replans)
        cols["steps"].append(len(w.infos) - 1)
        cols["arrived"].append(w.status == "complete")
        cols["status"].append(w.status)
        cols["plans_ok"].append(all(p.success for p in m.plans))
        cols["compute_s"].append(float(sum(m.timings.get(k, 0.0) for k in _PLAN_TIMERS)))
        cols["time_per_threat_h"].append(e["time_per_threat_h"])
        cols["closest_km"].append(e["closest_km"])
        cols["margin_km"].append(e["margin_km"])
        for k in TIMERS:
            if k != "compile":
                timings[k] += m.timings.get(k, 0.0)
        if records:
            missions.append(m)
    # the shared pre-plan ran once: its timers were counted in every world above
    n = len(worlds)
    for k in TIMERS:
        if k != "compile" and n > 1:
            timings[k] -= (n - 1) * worlds[0].infos[0].timings.get(k, 0.0)
    f = lambda k, dt: np.asarray(cols[k], dt)  # noqa: E731
    return ManyMissions(strategy=fl.config.strategy, options=fl.options(),
                        time_h=f("time_h", np.float64), distance_km=f("distance_km", np.float64),
                        length_km=f("length_km", np.float64), replans=f("replans", np.int64),
                        steps=f("steps", np.int64), arrived=f("arrived", bool),
                        status=cols["status"], plans_ok=f("plans_ok", bool),
                        compute_s=f("compute_s", np.float64),
                        time_per_threat_h=np.stack(cols["time_per_threat_h"]),
                        closest_km=np.stack(cols["closest_km"]),
                        margin_km=np.stack(cols["margin_km"]),
                        kinds=list(fl.picture.kinds), radius=np.asarray(fl.picture.radius),
                        timings=timings, missions=missions)


@dataclasses.dataclass
class WorldComparison:
    """The strategies flown in the same worlds (:func:`compare_worlds`).

    Attributes:
        results: ``{strategy: ManyMissions}``, every one over the same world keys.
        paired: the :class:`~uah_jax.mission.PairedComparison` of their per-world
            measures (mean ± standard error; Wilcoxon signed-rank against ``static`` and
            ``predict``, Holm-corrected per measure; wins / losses / ties).
    """

    results: dict
    paired: Any

    @property
    def n_worlds(self) -> int:
        return next(iter(self.results.values())).n_worlds

    def means(self) -> dict:
        """``{strategy: {"worlds", "mean_time_min", "mean_distance_km", "frac_exposed",
        "path_length_km", "compute_s", "plan_success", "replans", "arrived"}}``: the
        layout of :func:`~uah_jax.mission.compare_strategies` (and
        :func:`uah_jax.plot.mission.plot_exposure`), ``plan_success`` the fraction of
        worlds whose every plan was a success."""
        out = {}
        for s, r in self.results.items():
            m = r.summary()
            out[s] = dict(worlds=r.n_worlds, mean_time_min=m["exposure_min"],
                          mean_distance_km=m["exposure_km"], frac_exposed=m["frac_exposed"],
                          path_length_km=m["length_km"], compute_s=m["compute_s"],
                          plan_success=m["plans_ok"], replans=m["replans"],
                          arrived=m["arrived"])
        return out

    def table(self) -> str:
        """Success rates and the paired table, as text."""
        lines = [f"{'strategy':<15}{'worlds':>7}{'arrived':>9}{'plans ok':>10}"
                 f"{'exposed':>9}{'s/world':>9}"]
        for s, r in self.results.items():
            m = r.summary()
            lines.append(f"{s:<15}{r.n_worlds:>7d}{m['arrived']:>9.0%}{m['plans_ok']:>10.0%}"
                         f"{m['frac_exposed']:>9.0%}{m['seconds_per_world']:>9.2f}")
        return "\n".join(lines) + "\n\n" + self.paired.table()

    def to_dict(self) -> dict:
        """JSON-able: each strategy's :meth:`ManyMissions.to_dict` and the paired
        comparison."""
        return dict(results={s: r.to_dict() for s, r in self.results.items()},
                    paired=self.paired.to_dict(), means=to_jsonable(self.means()))


def compare_worlds(key, scenario: Scenario, world_keys, *, strategies=None,
                   progress: Callable | None = None, **options) -> WorldComparison:
    """The strategies flown by :func:`fly_many` in the same worlds, with paired
    statistics (``docs/model.md`` §7, "Many worlds at once").

    Args:
        key: the helicopter's key (the same for every strategy and world).
        scenario: the :class:`~uah_jax.Scenario`.
        world_keys: ``[W]`` world keys.
        strategies: the strategies (default all of
            :data:`~uah_jax.mission.STRATEGIES`).
        progress: called as ``progress(strategy, step, max_steps, worlds_done, W)``.
        **options: :func:`fly_many`'s options, the same for every strategy.

    Returns:
        :class:`WorldComparison`.
    """
    from uah_jax.mission.driver import STRATEGIES
    from uah_jax.mission.paired import paired_comparison

    strategies = tuple(STRATEGIES if strategies is None else strategies)
    for s in strategies:
        if s not in STRATEGIES:
            raise ValueError(f"unknown strategy {s!r}: use some of {list(STRATEGIES)}")
    if not strategies:
        raise ValueError("`strategies` is empty")
    results = {}
    for s in strategies:
        cb = None if progress is None else (
            lambda step, mx, done, n, s=s: progress(s, step, mx, done, n))
        results[s] = fly_many(key, scenario, world_keys, strategy=s, progress=cb, **options)
    paired = paired_comparison({s: r.per_world() for s, r in results.items()})
    return WorldComparison(results, paired)
