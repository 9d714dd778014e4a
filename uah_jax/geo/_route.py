"""What :func:`~uah_jax.geo.export` and :func:`~uah_jax.geo.check_route` accept, as one
:class:`Route`: waypoints plus their scenario, a pair, an object with ``waypoints`` and
``scenario``, or a mission record (duck-typed: ``scenario``, ``plans``, ``track_xyz``),
whose route is stitched from its plans, or its recorded track cut to its corners
(``docs/model.md`` §10.7)."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

__all__ = ["Route", "route"]


class Route(NamedTuple):
    """A path with everything needed to export it.

    Attributes:
        waypoints: ``[m, 3]`` float64 x km, y km, z m (local frame, z above the datum).
        scenario: the :class:`~uah_jax.Scenario` (with ``geo``).
        times_h: ``[m]`` arrival times, h, or ``None`` (then: at the UAH speed from 0).
        discs: ``[D, 5]`` forecast zone discs ``(t_h, threat, x, y, r km)`` to export
            with the path (GeoJSON/KML), or ``None``.
        mission: the mission record the route comes from (its threats are judged by its
            true exposure, its end time bounds the time-stamped zones), or ``None``.
    """

    waypoints: np.ndarray
    scenario: Any
    times_h: np.ndarray | None = None
    discs: np.ndarray | None = None
    mission: Any = None


def _scenario(s):
    from uah_jax.scenario import Scenario

    if isinstance(s, Scenario):
        return s
    if isinstance(s, dict):
        return Scenario.from_dict(s)
    raise TypeError(f"`scenario` (={type(s).__name__}) must be a Scenario (or its dict)")


def _mission_discs(plans) -> np.ndarray | None:
    """The forecast discs in force over a mission: each plan's slices up to the first
    slice of the next plan that has any (a newer forecast supersedes the older one from
    its own start), so each threat's disc times increase strictly."""
    per = []
    for p in plans:
        times = np.asarray(getattr(p, "zone_times", ()), np.float64).reshape(-1)
        disc = np.asarray(getattr(p, "zone_disc", np.zeros((0, 0, 3))), np.float64)
        ok = disc.ndim == 3 and disc.shape[1] == times.shape[0] and times.size > 0
        per.append((times, disc) if ok else None)
    rows = []
    for i, item in enumerate(per):
        if item is None:
            continue
        times, disc = item
        later = [q[0][0] for q in per[i + 1:] if q is not None]
        until = later[0] if later else np.inf
        for k in range(disc.shape[0]):
            for s, t in enumerate(times):
                if disc[k, s, 2] > 0 and t < until:
                    rows.append((t, k, *disc[k, s]))
    return np.asarray(rows, np.float64).reshape((-1, 5)) if rows else None


def _stitch(plans) -> np.ndarray:
    """The route a mission flew at waypoint resolution: each plan's waypoints up to the
    point of its polyline nearest the next plan's start (the warning point it was
    replaced at), then the next plan from that start; the last plan in full."""
    out = []
    scale = np.array([1.0, 1.0, 1e-3])  # z in km for the nearest-point search
    for p, nxt in zip(plans[:-1], plans[1:]):
        wp = np.asarray(p.waypoints, np.float64)
        q = np.asarray(nxt.waypoints, np.float64)[0] * scale
        a, b = wp[:-1] * scale, wp[1:] * scale
        d = b - a
        t = np.clip(np.sum((q - a) * d, -1) / np.maximum(np.sum(d * d, -1), 1e-300), 0, 1)
        k = int(np.argmin(np.sum((a + t[:, None] * d - q) ** 2, -1)))
        out.append(wp[:k + 1])
    out.append(np.asarray(plans[-1].waypoints, np.float64))
    stitched = np.concatenate(out)
    keep = np.concatenate([[True], np.any(np.diff(stitched, axis=0) != 0, axis=1)])
    return stitched[keep]


def _corners(track: np.ndarray, tol_m: float = 1e-3) -> np.ndarray:
    """``[N]`` bool: the points of a recorded track where it turns (and its two ends).

    A mission's track samples its straight legs densely (every waypoint passed plus
    points a terrain cell apart, ``docs/model.md`` §7); a mission file needs only the
    corners: a point is dropped when it lies within ``tol_m`` (in x, y and z, metres) of
    the straight line between the last kept point and the next one, so the exported
    legs are the flown ones."""
    p = np.asarray(track, np.float64) * np.array([1000.0, 1000.0, 1.0])  # m
    keep = np.zeros(len(p), bool)
    keep[0] = keep[-1] = True
    a = 0
    for i in range(1, len(p) - 1):
        d = p[i + 1] - p[a]
        n = float(np.dot(d, d))
        f = 0.0 if n == 0 else float(np.dot(p[i] - p[a], d)) / n
        if np.linalg.norm(p[a] + f * d - p[i]) > tol_m:
            keep[i], a = True, i
    return keep


def _is_mission(obj) -> bool:
    return hasattr(obj, "plans") and hasattr(obj, "track_xyz")


def route(plan_or_mission, scenario=None, *, which="route") -> Route:
    """Normalises whatever :func:`~uah_jax.geo.export` accepts into a :class:`Route`.

    Args:
        plan_or_mission: waypoints ``[m, 3]``; a ``(waypoints, scenario)`` pair; a
            :class:`Route`; an object with ``waypoints`` and ``scenario``; or a mission
            record with ``scenario``, ``plans`` (each with ``waypoints``) and
            ``track_xyz``.
        scenario: the scenario, when ``plan_or_mission`` does not carry one.
        which: for a mission record: ``"route"`` (default: the route it flew, stitched
            from its plans' waypoints, each cut where the next plan took over),
            ``"track"`` (the flown track: the corners of the recorded path flown,
            every waypoint passed and every replanning point),
            ``"first"`` / ``"last"`` (a plan's waypoints), or a plan index.

    Raises:
        ValueError: no scenario; waypoints that are not ``[m >= 2, 3]`` finite numbers;
            an unknown ``which``.
        TypeError: an object of none of those kinds.
    """
    obj = plan_or_mission
    times = discs = mission = None
    if isinstance(obj, Route):
        wp, scn, times, discs, mission = obj
    elif isinstance(obj, tuple) and len(obj) == 2 and (
            isinstance(obj[1], dict) or hasattr(obj[1], "bounds")):
        wp, scn = obj
    elif _is_mission(obj):
        mission = obj
        scn = getattr(obj, "scenario", None) if scenario is None else scenario
        plans = list(obj.plans)
        discs = _mission_discs(plans)
        track = np.asarray(obj.track_xyz, np.float64)
        if which == "track" and track.shape[0] >= 2:
            t = np.asarray(getattr(obj, "track_t", ()), np.float64)
            keep = _corners(track)
            wp = track[keep]
            times = t[keep] if t.shape == (track.shape[0],) else None
        elif which == "route" and plans:
            wp = _stitch(plans)
        elif plans and (which in ("last", "first") or (
                isinstance(which, int) and -len(plans) <= which < len(plans))):
            i = {"last": -1, "first": 0}.get(which, which)
            wp = np.asarray(plans[i].waypoints, np.float64)
        else:
            raise ValueError(f"`which` (={which!r}) must be 'route', 'track', 'first', "
                             f"'last' or a plan index, for a mission with {len(plans)} "
                             f"plan(s) and a track of {len(track)} point(s)")
    elif hasattr(obj, "waypoints") and (hasattr(obj, "scenario") or scenario is not None):
        wp = obj.waypoints
        scn = getattr(obj, "scenario", None) if scenario is None else scenario
    else:
        wp, scn = obj, scenario
    if scn is None:
        raise ValueError("exporting a path needs its scenario: pass `scenario=`")
    scn = _scenario(scn)
    try:
        wp = np.asarray(wp, np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"cannot read waypoints from {type(obj).__name__}") from None
    if wp.ndim != 2 or wp.shape[1] != 3 or wp.shape[0] < 2 or not np.all(np.isfinite(wp)):
        raise ValueError(f"`waypoints` must be finite [m >= 2, 3] (x km, y km, z m), got "
                         f"shape {wp.shape}")
    if times is not None:
        times = np.asarray(times, np.float64)
    return Route(wp, scn, times, discs, mission)
