"""The checks every export makes before it writes (:func:`check_route`): the route
inside the map, clear of the terrain + H_safe and of every zone's margin and threat's
R_max along each straight leg, within the yaw and pitch limits: the whole-path verdict
of :func:`uah_jax.assess` on the polyline itself (paper eqs. 24–37; ``docs/model.md``
§9.1, §10.7)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from uah_jax._io import to_jsonable
from uah_jax.cost import decode, make_problem, path_to_e, sample_path, yaw_pitch_margins
from uah_jax.geo._route import Route, route
from uah_jax.plan import assess
from uah_jax.segments import field_segment_min, terrain_clearance

__all__ = ["RouteCheck", "ExportRefused", "check_route"]



class RouteCheck(NamedTuple):
    """What :func:`check_route` found.

    Attributes:
        ok: no problem: the route may be written.
        problems: one sentence per failed check, in the order box, terrain, zones,
            threats, yaw, pitch (empty when ``ok``).
        clearance_m: the smallest height above terrain + H_safe anywhere along the route,
            m, with the take-off and landing allowance (negative: below).
        clearance_leg: the leg where it is (leg i runs from waypoint i to i + 1).
        ground_clearance_m: the smallest height above the terrain itself, m (negative:
            under the ground).
        outside_km: how far the farthest waypoint lies outside the map horizontally, km
            (0 inside; legs are straight, so inside at both ends is inside throughout).
        outside_m: how far the farthest waypoint lies outside the box's altitude range, m.
        closest_km: ``[K + Z]`` per threat, then per zone, the closest approach minus R_max
            (the margin for a zone), km; negative inside. For a mission record the threat
            entries are its true exposure's (``nan`` when it has none).
        yaw_violations, pitch_violations: waypoints turning and legs climbing beyond the
            limits (eqs. 30–35).
        exposure_min: ``[K]`` minutes the flown track spent within each threat's R_max (a
            mission record's true exposure), or ``None`` for a plain path.
        basis: what the threats were judged against: ``"static threats"`` (the scenario's
            static field, as :func:`uah_jax.assess` reads a plain path) or ``"mission
            exposure"``.
    """

    ok: bool
    problems: tuple
    clearance_m: float
    clearance_leg: int
    ground_clearance_m: float
    outside_km: float
    outside_m: float
    closest_km: tuple
    yaw_violations: int
    pitch_violations: int
    exposure_min: tuple | None
    basis: str

    def to_dict(self) -> dict:
        """The check as plain JSON values (the exports' metadata)."""
        return to_jsonable(self._asdict())


class ExportRefused(ValueError):
    """A route failed its checks and ``force`` was off: nothing was written.

    ``str(e)`` is one line naming the first failed check and how to override it;
    ``e.check`` is the :class:`RouteCheck`.
    """

    def __init__(self, message: str, check: RouteCheck):
        super().__init__(message)
        self.check = check


def _where(scenario, x, y) -> str:
    """A point in the user's terms: latitude / longitude when the scenario has a
    geographic reference, else local km."""
    geo = scenario.geo
    if geo is not None:
        try:
            lat, lon = geo.to_latlon(x, y)
            return f"(lat {float(lat):.5f}, lon {float(lon):.5f})"
        except ImportError:
            pass
    return f"(x {float(x):.3f} km, y {float(y):.3f} km)"


def _threat_label(k: int, t) -> str:
    name = getattr(t, "name", "")
    return f"threat {k} ({t.kind}{' ' + repr(name) if name else ''})"


def _zone_label(k: int, z) -> str:
    return f"no-fly zone {k}" + (f" {z.name!r}" if z.name else "")


def _assessable(scenario, wp: np.ndarray):
    """A :class:`~uah_jax.Problem` and E on which :func:`uah_jax.assess` reads exactly
    the polyline ``wp`` (the scenario's default field and options), and the leg of
    ``wp`` each of its segments belongs to.

    A route on the planes of ``make_problem(scenario, n_waypoints=m - 2)`` (every
    ``decode`` of it) is judged on that problem itself, so the verdict is
    ``assess(problem, E)``'s (up to float32 rounding between the compiled and the eager
    program, far below any threshold that matters). Any other polyline goes on planes
    x = const through its own vertices (eq. 1 with the planes where the vertices are: the
    decoded waypoints are the vertices, whatever their order); a two-point route gets its
    midpoint as the one plane.
    """
    m = wp.shape[0]
    legs = np.arange(m - 1)
    if m == 2:
        wp = np.stack([wp[0], 0.5 * (wp[0] + wp[1]), wp[1]])
        legs = np.zeros(2, int)
    n = wp.shape[0] - 2
    base = make_problem(scenario, n_waypoints=n)
    ends = np.asarray(base.start, np.float64), np.asarray(base.target, np.float64)
    if m > 2 and all(np.allclose(wp[i], e, rtol=0, atol=1e-4) for i, e in zip((0, -1), ends)):
        E = path_to_e(base, wp)
        back = np.asarray(decode(base, jnp.asarray(E, jnp.float32)), np.float64)
        err = np.abs(back - wp)
        if err[:, :2].max() <= 1e-4 and err[:, 2].max() <= 1e-2:
            return base, jnp.asarray(E, jnp.float32), legs
    f32 = lambda v: jnp.asarray(v, jnp.float32)  # noqa: E731
    p = dataclasses.replace(base, planes="x", axis=None, columns=None, start=f32(wp[0]),
                            target=f32(wp[-1]), xs=f32(wp[1:-1, 0]))
    return p, f32(np.concatenate([wp[1:-1, 1], wp[1:-1, 2]])), legs


def _box_problems(s, wp, problems) -> tuple[float, float]:
    x0, x1, y0, y1, z0, z1 = s.bounds
    dx = np.maximum(np.maximum(x0 - wp[:, 0], wp[:, 0] - x1), 0.0)
    dy = np.maximum(np.maximum(y0 - wp[:, 1], wp[:, 1] - y1), 0.0)
    out_h = np.hypot(dx, dy)
    out_v = np.maximum(np.maximum(z0 - wp[:, 2], wp[:, 2] - z1), 0.0)
    if out_h.max() > 0:
        i = int(np.argmax(out_h))
        problems.append(f"waypoint {i} {_where(s, wp[i, 0], wp[i, 1])} lies "
                        f"{out_h[i]:.3f} km outside the map and its DEM (x in [{x0:g}, "
                        f"{x1:g}] km, y in [{y0:g}, {y1:g}] km)")
    if out_v.max() > 0:
        i = int(np.argmax(out_v))
        problems.append(f"waypoint {i} at z = {wp[i, 2]:.1f} m lies {out_v[i]:.1f} m outside "
                        f"the map's altitude range [{z0:g}, {z1:g}] m")
    return float(out_h.max()), float(out_v.max())


def _more(items: list, what: str) -> str:
    return f" (and {len(items) - 1} more {what})" if len(items) > 1 else ""


class _Measures(NamedTuple):
    assessment: Any
    pts: Any  # [n+2, 3] the polyline assess read
    s_at: Any  # [n+1] where each segment is lowest above terrain + H_safe (allowance)
    ground: Any  # [n+1] smallest height above the terrain, m
    s_gnd: Any  # [n+1] where
    dseg: Any  # [K + Z, n+1] closest approach per slot and segment, km
    yaw: Any  # [n] eqs. 30-32 margins (> 0: violated)
    pitch: Any  # [n+1] eqs. 33-35 margins


@jax.jit
def _measure(problem, E) -> _Measures:
    """Everything :func:`check_route` reads, in one compiled program: the assessment and
    the places behind its verdicts (docs/model.md §9.1)."""
    a = assess(problem, E)
    q = sample_path(problem, E)
    pts = jnp.stack([q.wx, q.wy, q.wz], axis=-1)
    A, B = pts[:-1], pts[1:]
    n1 = A.shape[0]
    # assess's take-off and landing allowance: the first segment may start as far below
    # H_safe as its start is, the last end as far below as its end is.
    ends = jnp.asarray([0, n1])
    h_end = problem.terrain.height(q.wx[ends], q.wy[ends])
    short = jnp.minimum(q.wz[ends] - h_end - problem.h_safe, 0.0)
    fa = jnp.zeros((n1,), q.wz.dtype).at[0].set(short[0])
    fb = jnp.zeros((n1,), q.wz.dtype).at[-1].set(short[1])
    _, s_at = terrain_clearance(problem.terrain, A, B, fa, fb)
    ground, s_gnd = terrain_clearance(problem.terrain, A, B)
    cum = jnp.concatenate([jnp.zeros((1,), q.seg.dtype), jnp.cumsum(q.seg)])
    t = problem.t0 + cum / problem.speed_kmh
    dseg = field_segment_min(problem.field, A[:, 0], A[:, 1], t[:-1], B[:, 0], B[:, 1],
                             t[1:])
    yaw, pitch, _ = yaw_pitch_margins(problem, q)
    return _Measures(a, pts, s_at, ground, s_gnd, dseg, yaw, pitch)


def _check(r: Route) -> RouteCheck:
    """:func:`check_route` on a normalised :class:`Route`."""
    s, wp = r.scenario, r.waypoints
    mission = r.mission
    problems: list[str] = []
    outside_km, outside_m = _box_problems(s, wp, problems)

    p, E, legs = _assessable(s, wp)
    got = jax.device_get(_measure(p, E))
    a = got.assessment
    pts = np.asarray(got.pts, np.float64)
    A, B = pts[:-1], pts[1:]
    s_at, ground, s_gnd = (np.asarray(v, np.float64) for v in (got.s_at, got.ground,
                                                                got.s_gnd))

    # Terrain: the exact minimum along each leg (assess's clearance, with its allowance),
    # and the height above the ground itself.
    clearance = np.asarray(a.clearance, np.float64)
    k = int(np.argmin(clearance))
    kg = int(np.argmin(ground))
    h_safe = float(s.uah.h_safe)
    if int(a.collisions) > 0:
        if ground[kg] < 0.0:
            at = A[kg] + s_gnd[kg] * (B[kg] - A[kg])
            problems.append(f"leg {legs[kg]} passes {-ground[kg]:.1f} m under the terrain at "
                            f"{_where(s, at[0], at[1])}")
        else:
            at = A[k] + s_at[k] * (B[k] - A[k])
            problems.append(f"leg {legs[k]} passes {-clearance[k]:.1f} m below terrain + "
                            f"H_safe ({h_safe:g} m) at {_where(s, at[0], at[1])}")

    # Zones and threats: the exact closest approach of each leg (assess's segment_min).
    dseg = np.asarray(got.dseg, np.float64)
    radius = np.asarray(p.field.radius, np.float64)
    intr = np.asarray(a.intrusions)
    n_k = len(s.threats)
    closest = np.asarray(a.closest, np.float64).copy()
    zone_bad = False
    for j, z in enumerate(s.zones):
        i = n_k + j
        if intr[i] > 0:
            zone_bad = True
            leg = int(np.argmax(dseg[i] <= radius[i]))
            d = dseg[i, leg]
            how = "enters" if d <= 0 else f"passes {d:.2f} km from"
            problems.append(f"leg {legs[leg]} {how} {_zone_label(j, z)}, inside its "
                            f"{radius[i]:.2f} km margin")
    exposure_min = None
    if mission is None:
        basis = "static threats"
        for i, th in enumerate(s.threats):
            if intr[i] > 0:
                leg = int(np.argmax(dseg[i] <= radius[i]))
                problems.append(f"leg {legs[leg]} comes within R_max ({radius[i]:.1f} km) of "
                                f"{_threat_label(i, th)} at its initial position (closest "
                                f"{dseg[i, leg]:.2f} km)")
    else:
        basis = "mission exposure"
        expo = getattr(mission, "exposure", None) or {}
        tp = np.asarray(expo.get("time_per_threat_h", ()), np.float64).reshape(-1)
        marg = np.asarray(expo.get("margin_km", ()), np.float64).reshape(-1)
        closest[:n_k] = marg[:n_k] if marg.size >= n_k else np.nan
        if n_k and tp.size < n_k:
            problems.append("the mission record has no true exposure to judge its moving "
                            "threats by (record.exposure['time_per_threat_h'])")
        elif n_k:
            exposure_min = tuple(float(v) * 60.0 for v in tp[:n_k])
            for i, th in enumerate(s.threats):
                if tp[i] > 0:
                    problems.append(f"the flown track spent {tp[i] * 60.0:.1f} min within "
                                    f"R_max ({radius[i]:.1f} km) of {_threat_label(i, th)} "
                                    "(the record's true exposure)")

    # Yaw and pitch: the cost's own comparisons (eqs. 30–35).
    yaw, pitch = got.yaw, got.pitch
    bad_yaw = [i for i in np.nonzero(np.asarray(yaw) > 0)[0] if legs[i] != legs[i + 1]]
    if bad_yaw:
        i = bad_yaw[0]
        d = np.diff(pts[:, :2], axis=0)
        h = np.hypot(d[:, 0], d[:, 1])
        cosv = float(np.dot(d[i], d[i + 1]) / max(h[i] * h[i + 1], 1e-300))
        phi = math.degrees(math.acos(min(max(cosv, -1.0), 1.0)))
        lim = math.degrees(min(float(p.turn_coef) * h[i], float(p.max_turn_rad)))
        problems.append(f"waypoint {legs[i] + 1} turns {phi:.1f} deg, more than the "
                        f"{lim:.1f} deg allowed after its {h[i]:.2f} km incoming leg (yaw "
                        f"limit, eqs. 30-32){_more(bad_yaw, 'turns')}")
    bad_pitch = sorted({int(legs[i]) for i in np.nonzero(np.asarray(pitch) > 0)[0]})
    if bad_pitch:
        i = int(np.argmax(np.asarray(pitch) > 0))
        d = pts[i + 1] - pts[i]
        ang = math.degrees(math.atan2(abs(d[2]) * 1e-3, math.hypot(d[0], d[1])))
        problems.append(f"leg {legs[i]} {'climbs' if d[2] > 0 else 'descends'} at {ang:.1f} "
                        f"deg, steeper than the {s.uah.max_pitch_deg:g} deg pitch limit "
                        f"(eqs. 33-35){_more(bad_pitch, 'legs')}")

    # Whatever assess still objects to (a sample point below H_safe by less than the
    # whole-path tolerance): named, so that ok is assess's verdict.
    judged = bool(a.success) if mission is None else (bool(a.feasible) and not zone_bad)
    if not judged and not problems:
        g = a.terms
        problems.append(f"not a success by assess (feasible {bool(a.feasible)}, clear "
                        f"{bool(a.clear)}; g1 {float(g.g1):g}, g2 {float(g.g2):g}, g3 "
                        f"{float(g.g3):g})")
    return RouteCheck(
        ok=not problems, problems=tuple(problems), clearance_m=float(clearance[k]),
        clearance_leg=int(legs[k]), ground_clearance_m=float(ground[kg]),
        outside_km=outside_km, outside_m=outside_m,
        closest_km=tuple(float(v) for v in closest), yaw_violations=len(bad_yaw),
        pitch_violations=len(bad_pitch), exposure_min=exposure_min, basis=basis)


def check_route(plan_or_mission, scenario=None, *, which="route") -> RouteCheck:
    """Checks a route against its scenario: what :func:`~uah_jax.geo.export` refuses to write.

    A route fails when (docs/model.md §9.1, §10.7):

    * a waypoint lies outside the map (x, y outside the bounds, i.e. the DEM; or z
      outside the bounds' altitude range; legs are straight, so inside at both ends is
      inside along them);
    * a leg passes under the terrain, or below terrain + H_safe, anywhere along it (the
      exact minimum of the bilinear terrain along each straight leg,
      :func:`uah_jax.segments.terrain_clearance`; the first leg may start as far below
      H_safe as its start is, the last end as far below as its end is, as in
      :func:`uah_jax.assess`);
    * a leg comes within a no-fly zone's margin (exact segment-to-polygon distance);
    * a leg comes within a threat's R_max, the threats where the scenario's static
      field puts them (:func:`uah_jax.assess` on a plain path, as ``uah-jax show``
      reports it); for a mission record, whose threats moved, its own true exposure
      (``record.exposure['time_per_threat_h']``) instead;
    * a waypoint turns or a leg climbs beyond the yaw and pitch limits (eqs. 30–35, the
      cost's own comparisons).

    For a route on the planes of ``make_problem(scenario, n_waypoints=m - 2)`` (a
    decoded path) ``ok`` is ``assess(problem, E).success`` (plus the map check); any
    other polyline is judged by ``assess`` on planes through its own vertices.

    Args:
        plan_or_mission: what :func:`~uah_jax.geo.export` accepts (see :func:`route`).
        scenario: the scenario, when ``plan_or_mission`` does not carry one.
        which: for a mission record, the route to check (see :func:`route`).

    Returns:
        :class:`RouteCheck`.

    Raises:
        ValueError, TypeError: as :func:`route`.

    Examples:
        >>> c = uah_jax.geo.check_route(waypoints, scenario)
        >>> c.ok, c.problems, c.clearance_m

    References:
        Paper eqs. 24–37; ``docs/model.md`` §9.1 ("Whole-path verdict").
    """
    return _check(route(plan_or_mission, scenario, which=which))
