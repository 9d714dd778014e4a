"""The record of one mission: every plan, the flown track, the true threats, the exposure.

:class:`Mission` is plain host data (NumPy arrays, Python numbers): what
:func:`~uah_jax.mission.fly` returns, what the pictures of :mod:`uah_jax.plot.mission`
draw and what :meth:`Mission.save` writes. ``save(dir)`` writes ``dir/mission.json``
(scalars, lists and the names of the arrays) and ``dir/mission.npz`` (the arrays, read
back with ``allow_pickle=False``), each atomically (a temporary file in the same folder,
then ``os.replace``); both carry the same random ``record_id``, so :meth:`Mission.load`
detects a pair from two different saves. :meth:`Mission.table` is the layout of the
paper's Tables 5 and 6.

**Threats and zones.** Every per-threat array of the record (a plan's ``closest_km``,
``intrusions``, ``old_margin_km``, ``old_intrusions``; the mission's ``radius`` and
``kinds``; the exposure's ``time_per_threat_h``, ``closest_km``, ``margin_km``) runs
over the slots of the field the plans were made against: the K threats, then the
scenario's Z static no-fly zones (``docs/model.md`` §7, §10.5), whose kind is
``"zone"`` and whose R_max is the zone's margin. Arrays of the threats' motion
(``threat_xy``, ``observed_xy``, a plan's ``zone_disc``) stay ``[K, ...]``; the zones'
polygons are in ``scenario["zones"]`` (:attr:`Mission.zone_rings`).
"""

from __future__ import annotations

import dataclasses
import json
import os
import secrets
from dataclasses import dataclass, field

import numpy as np

from uah_jax._io import atomic_write, to_jsonable

__all__ = ["PlanRecord", "Mission", "plan_label", "FORMAT_VERSION"]

#: Version of the files written by :meth:`Mission.save`.
FORMAT_VERSION = 1
_TERMS = ("f1", "f2", "f3", "g1", "g2", "g3")


def plan_label(index: int) -> str:
    """Row label of plan ``index`` as in the paper's Tables 5–6 ("1th re-planning")."""
    return "Pre-planning" if index == 0 else f"{index}th re-planning"


@dataclass
class PlanRecord:
    """One plan of a mission (the pre-plan is index 0).

    Attributes:
        index: 0 for the pre-plan, i for the i-th replan.
        t0_h: time the plan starts from, h.
        start: ``[3]`` its start point (S, or the warning point), (km, km, m).
        E: ``[2n]`` decision vector (eq. 1).
        waypoints: ``[n+2, 3]`` S', p_1..p_n, T.
        terms: exact cost terms ``{"f1", ..., "g3"}`` against the field it was planned on.
        cost: exact J (eq. 19).
        feasible, clear, success: the assessment's verdicts.
        closest_km: ``[K + Z]`` ``min d_b - R_max`` per threat, then per no-fly zone
            (predicted; negative: inside).
        intrusions: ``[K + Z]`` segments that come within R_max (``d_b <= R_max``)
            anywhere along them, per slot.
        iterations: iterations to converge (Tables 5–6).
        n_evals: objective evaluations.
        solve_s: wall time of the solve, s, without JAX's compilation (the first solve's
            compilation is in the mission's ``timings['compile']``).
        history: ``[T]`` best-so-far cost per iteration (the convergence curve).
        warning_point: ``[3]`` the collision warning point that triggered this plan
            (``None`` for the pre-plan).
        old_margin_km: ``[K + Z]`` at the warning, the smallest ``d_b - R_max`` of the rest
            of the previous plan against the newest field (NaN for the pre-plan).
        old_cost: J of the rest of the previous plan (resampled on the new planes)
            against the newest field (NaN for the pre-plan).
        old_intrusions: ``[K + Z]`` its segments within R_max per slot.
        kept_previous: the solve did not beat ``old_cost``, so the rest of the previous
            plan was kept (this record then describes it).
        field_kind: ``"forecast"`` or ``"static"``.
        zone_times: ``[S]`` slice times of the field, h.
        zone_disc: ``[K, S, 3]`` each threat's zone per slice as a disc (centre x, y km,
            equal-area radius km; radius 0 for a point threat): enough to redraw it.
    """

    index: int
    t0_h: float
    start: np.ndarray
    E: np.ndarray
    waypoints: np.ndarray
    terms: dict
    cost: float
    feasible: bool
    clear: bool
    success: bool
    closest_km: np.ndarray
    intrusions: np.ndarray
    iterations: int
    n_evals: int
    solve_s: float
    history: np.ndarray
    warning_point: np.ndarray | None
    old_margin_km: np.ndarray
    old_cost: float
    old_intrusions: np.ndarray
    kept_previous: bool
    field_kind: str
    zone_times: np.ndarray
    zone_disc: np.ndarray

    @property
    def label(self) -> str:
        return plan_label(self.index)


_PLAN_ARRAYS = ("start", "E", "waypoints", "closest_km", "intrusions", "history",
                "old_margin_km", "old_intrusions", "zone_times", "zone_disc")
_MISSION_ARRAYS = ("track_t", "track_xyz", "threat_t", "threat_xy", "observed_xy", "radius")


@dataclass
class Mission:
    """Everything one mission did (see the module docstring).

    Attributes:
        scenario: the scenario as a dict (:meth:`uah_jax.Scenario.to_dict`).
        strategy: ``"static"``, ``"predict"``, ``"replan"`` or ``"static-replan"``.
        options: the driver's options (JSON-able).
        status: ``"complete"`` (reached T), ``"step-limit"`` or ``"interrupted"``.
        plans: the :class:`PlanRecord` s, pre-plan first.
        track_t: ``[N]`` times of the flown track, h. track_xyz: ``[N, 3]`` its points:
            the path flown, every waypoint passed and points at most
            ``options["track_step_km"]`` apart (the control steps' positions among them).
        threat_t: ``[M]`` times of the true threat states, h (the control steps; the
            threats move linearly in between for the exposure).
        threat_xy: ``[K, M, 2]`` true threat positions, km.
        observed_xy: ``[K, M, 2]`` their noisy observations, km.
        radius: ``[K + Z]`` R_max, km (a zone's: its margin). kinds: ``[K + Z]`` type
            names, ``"zone"`` for the no-fly zones.
        exposure: true exposure (``time_h``, ``distance_km``, and ``[K + Z]``
            ``time_per_threat_h``, ``closest_km``, ``margin_km``), computed on the track
            flown so far; a zone counts as it stands (static, so true).
        timings: wall times, s: ``total``; ``forecast`` (zones), ``table`` (distance
            tables), ``solve``, ``check``, ``world``, ``assess`` without compilation, and
            ``compile`` (JAX's tracing and compiling during the flight).
        record_id: random id shared by the two files of one save.
    """

    scenario: dict
    strategy: str
    options: dict
    status: str
    plans: list = field(default_factory=list)
    track_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    track_xyz: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    threat_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    threat_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 2)))
    observed_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 2)))
    radius: np.ndarray = field(default_factory=lambda: np.zeros(0))
    kinds: list = field(default_factory=list)
    exposure: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    record_id: str = ""

    # -- summaries ------------------------------------------------------------------
    @property
    def n_replans(self) -> int:
        return max(len(self.plans) - 1, 0)

    @property
    def n_zones(self) -> int:
        """Z, the scenario's static no-fly zones (the last Z per-threat slots)."""
        return len(self.scenario.get("zones", ()))

    @property
    def n_threats(self) -> int:
        """K, the scenario's threats (the first K per-threat slots)."""
        return len(self.scenario.get("threats", ()))

    @property
    def zone_rings(self) -> list:
        """Per zone, its rings as ``[R, 2]`` arrays (x, y km; exteriors and holes)."""
        return [[np.asarray(r, np.float64) for poly in z["polygons"] for r in poly]
                for z in self.scenario.get("zones", ())]

    def slot_labels(self) -> list[str]:
        """``[K + Z]`` labels of the per-threat slots: ``"1:gun"``, ..., ``"zone A"``."""
        k = self.n_threats
        labs = [f"{i + 1}:{self.kinds[i] if i < len(self.kinds) else '?'}" for i in range(k)]
        for j, z in enumerate(self.scenario.get("zones", ())):
            labs.append(f"zone {z.get('name') or j + 1}")
        return labs

    @property
    def warning_points(self) -> np.ndarray:
        """``[W, 3]`` the collision warning points, in order."""
        pts = [p.warning_point for p in self.plans if p.warning_point is not None]
        return np.asarray(pts, np.float64).reshape((-1, 3))

    @property
    def path_length_km(self) -> float:
        """3-D length of the flown track, km (z converted from m)."""
        p = np.asarray(self.track_xyz, np.float64)
        if len(p) < 2:
            return 0.0
        d = np.diff(p, axis=0) * np.array([1.0, 1.0, 1e-3])
        return float(np.sqrt((d**2).sum(-1)).sum())

    def table(self) -> str:
        """The paper's Table 5/6 layout: one row per plan; columns f1, f2, f3,
        iterations, optimisation time, collision warning point."""
        head = (f"{'Performances':<18}{'f1':>10}{'f2':>12}{'f3':>12}{'Iterations':>12}"
                f"{'Optim. time/s':>15}  Collision warning point")
        lines = [head, "-" * len(head)]
        for p in self.plans:
            wp = "-" if p.warning_point is None else \
                "[{:.0f},{:.0f},{:.0f}]".format(*np.asarray(p.warning_point))
            lines.append(f"{p.label:<18}{p.terms['f1']:>10.2f}{p.terms['f2']:>12.2f}"
                         f"{p.terms['f3']:>12.2f}{p.iterations:>12d}{p.solve_s:>15.2f}  {wp}")
        k, z = self.n_threats, self.n_zones
        if z:
            labs = self.slot_labels()[k:]
            lines.append("-" * len(head))
            for j in range(z):
                marg = " ".join(_margin(np.asarray(p.closest_km), k + j) for p in self.plans)
                lines.append(f"no-fly {labs[j]} (margin {float(self.radius[k + j]):.2f} km): "
                             f"d_b - margin per plan (km) {marg}")
        return "\n".join(lines)

    def assessment_table(self) -> str:
        """One line per plan: J, g1..g3, feasible / clear / success, closest margin."""
        k, z = self.n_threats, self.n_zones
        lines = [f"{'plan':<18}{'J':>12}{'g1':>8}{'g2':>8}{'g3':>8}  feasible clear success"
                 "  closest margin km (per threat" + (" | per no-fly zone)" if z else ")")]
        for p in self.plans:
            c = np.asarray(p.closest_km)
            marg = " ".join(f"{v:.1f}" for v in c[:k])
            if z:
                marg += " | " + " ".join(f"{v:.1f}" for v in c[k:])
            lines.append(f"{p.label:<18}{p.cost:>12.1f}{p.terms['g1']:>8.0f}"
                         f"{p.terms['g2']:>8.0f}{p.terms['g3']:>8.0f}  {str(p.feasible):<9}"
                         f"{str(p.clear):<6}{str(p.success):<8} {marg}")
        return "\n".join(lines)

    def summary(self) -> str:
        e = self.exposure
        k = self.n_threats
        m = np.asarray(e.get("margin_km", []))
        marg = " ".join(f"{v:.1f}" for v in m[:k])
        zones = ""
        if self.n_zones:
            per = np.asarray(e.get("time_per_threat_h", []))[k:]
            zones = ("; per no-fly zone: closest margin (km) "
                     + " ".join(f"{v:.1f}" for v in m[k:]) + ", time within (min) "
                     + " ".join(f"{v * 60:.1f}" for v in per))
        return (f"{self.strategy}: {self.status}, {len(self.plans)} plan(s), "
                f"{self.n_replans} replan(s), flown {self.path_length_km:.1f} km in "
                f"{(self.track_t[-1] - self.track_t[0]) if len(self.track_t) else 0.0:.2f} h; "
                f"true exposure {e.get('time_h', 0.0) * 60:.1f} min / "
                f"{e.get('distance_km', 0.0):.1f} km; closest margin per threat (km) {marg}"
                f"{zones}")

    # -- files ------------------------------------------------------------------------
    def save(self, folder) -> str:
        """Writes ``folder/mission.json`` and ``folder/mission.npz`` atomically.

        Returns:
            ``folder``.

        Raises:
            OSError: if the folder cannot be created or written.
        """
        folder = os.fspath(folder)
        os.makedirs(folder, exist_ok=True)
        rid = secrets.token_hex(8)
        arrays: dict[str, np.ndarray] = {}
        for nm in _MISSION_ARRAYS:
            arrays[nm] = np.asarray(getattr(self, nm))
        plans = []
        for i, p in enumerate(self.plans):
            d = {}
            for f in dataclasses.fields(PlanRecord):
                v = getattr(p, f.name)
                if f.name in _PLAN_ARRAYS:
                    arrays[f"plan{i}_{f.name}"] = np.asarray(v)
                elif f.name == "warning_point":
                    d[f.name] = None if v is None else [float(a) for a in np.asarray(v)]
                else:
                    d[f.name] = to_jsonable(v)
            plans.append(d)
        meta = {"format": FORMAT_VERSION, "record_id": rid, "scenario": self.scenario,
                "strategy": self.strategy, "options": to_jsonable(self.options),
                "status": self.status, "kinds": list(self.kinds),
                "exposure": to_jsonable(self.exposure), "timings": to_jsonable(self.timings),
                "plans": plans}
        arrays["record_id"] = np.asarray(rid)
        atomic_write(os.path.join(folder, "mission.npz"), lambda fh: np.savez(fh, **arrays))
        atomic_write(os.path.join(folder, "mission.json"), json.dumps(meta, indent=1))
        self.record_id = rid
        return folder

    @classmethod
    def load(cls, folder) -> Mission:
        """Reads a record written by :meth:`save`.

        Raises:
            OSError: a missing file. ValueError: files that do not belong together or
                an unknown format.
        """
        folder = os.fspath(folder)
        with open(os.path.join(folder, "mission.json"), encoding="utf-8") as fh:
            meta = json.load(fh)
        if meta.get("format") != FORMAT_VERSION:
            raise ValueError(f"mission record {folder!r}: unknown format "
                             f"{meta.get('format')!r} (expected {FORMAT_VERSION})")
        with np.load(os.path.join(folder, "mission.npz"), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        if str(arrays.get("record_id")) != meta["record_id"]:
            raise ValueError(f"mission record {folder!r}: mission.json and mission.npz come "
                             "from different saves")
        plans = []
        for i, d in enumerate(meta["plans"]):
            kw = dict(d)
            for nm in _PLAN_ARRAYS:
                kw[nm] = arrays[f"plan{i}_{nm}"]
            for nm in ("t0_h", "cost", "solve_s", "old_cost"):
                kw[nm] = _float(kw[nm])
            kw["terms"] = {k: _float(v) for k, v in kw["terms"].items()}
            if kw["warning_point"] is not None:
                kw["warning_point"] = np.asarray(kw["warning_point"], np.float64)
            plans.append(PlanRecord(**kw))
        expo = {k: (np.asarray([_float(a) for a in v]) if isinstance(v, list) else _float(v))
                for k, v in meta["exposure"].items()}
        return cls(scenario=meta["scenario"], strategy=meta["strategy"],
                   options=meta["options"], status=meta["status"], plans=plans,
                   kinds=meta["kinds"], exposure=expo, timings=meta["timings"],
                   record_id=meta["record_id"],
                   **{nm: arrays[nm] for nm in _MISSION_ARRAYS})


def _margin(c: np.ndarray, i: int) -> str:
    return f"{c[i]:.2f}" if i < len(c) else "-"


def _float(v) -> float:
    return float("nan") if v is None else float(v)
