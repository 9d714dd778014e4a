"""Missions out: a planned path as files that ground-control software and GIS read.

:func:`export` writes a path (waypoints ``[m, 3]`` in the local frame: x, y km, z m
above the map datum) with the scenario's threats and no-fly zones, in one of:

* ``"plan"`` — QGroundControl plan (JSON, ``.plan``): ``mission`` with a takeoff
  (MAV_CMD_NAV_TAKEOFF = 22) at S and a waypoint (MAV_CMD_NAV_WAYPOINT = 16) for each
  further point, frame 0 (MAV_FRAME_GLOBAL: altitudes AMSL), cruise and hover speed
  the UAH's, planned home at S on the ground; ``geoFence`` with an exclusion circle per
  threat (at its initial position, radius R_max) and an exclusion polygon per zone
  polygon (its exterior; QGroundControl fences have no holes); empty ``rallyPoints``.
* ``"waypoints"`` — ArduPilot / Mission Planner ``QGC WPL 110`` text: tab-separated
  ``index, current, frame, command, p1..p4, lat, lon, alt, autocontinue``; item 0 is
  home (S on the ground), then the takeoff and the waypoints, frame 0 (AMSL).
* ``"geojson"`` — RFC 7946: the path as a ``LineString`` of ``[lon, lat, alt AMSL]``
  (properties: AMSL and above-terrain altitudes, arrival times), S and T as points,
  the zones as polygons (exterior counter-clockwise, holes clockwise, closed) with their
  time in properties (``t_h``: ``null`` for static zones, the threat's initial time 0
  for a threat's disc, the slice time for a mission's forecast discs).
* ``"kml"`` — KML 2.2: the path as a ``LineString`` with ``altitudeMode`` absolute,
  zones and threat discs as polygons.

Altitudes: the library's z is metres above the map datum; every format gets
``AMSL = z + geo.amsl_offset_m`` (:class:`~uah_jax.geo.Geo`). Above-terrain heights are
``z`` minus the DEM's bilinear height at the point (the GeoJSON properties, the KML
descriptions, and the ``.plan`` items with ``above_terrain=True``, which uses
QGroundControl's "calculated above terrain" mode with the AMSL value alongside).

The path may be given as waypoints plus the scenario, a ``(waypoints, scenario)`` pair,
a :class:`Route`, any object with ``waypoints`` and ``scenario`` attributes, or a
mission record (``scenario``, ``plans``, ``track_xyz``: duck-typed; by default the
route it flew, stitched from its plans). Needs pyproj (the ``geo`` extra).

References:
    QGroundControl plan file format (docs.qgroundcontrol.com, "Plan File Format");
    MAVLink common message set (MAV_CMD, MAV_FRAME); RFC 7946; OGC KML 2.2.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any, NamedTuple
from xml.sax.saxutils import escape

import numpy as np

from uah_jax._io import atomic_write
from uah_jax.rings import orient

__all__ = ["Route", "route", "export", "FORMATS"]

#: Formats and the file suffixes that select them.
FORMATS = {"plan": (".plan",), "waypoints": (".waypoints", ".mission"),
           "geojson": (".geojson",), "kml": (".kml",)}

_FIRMWARE = {"px4": 12, "ardupilot": 3, "generic": 0}  # MAV_AUTOPILOT
_MAV_TYPE_HELICOPTER = 4
_CMD_WAYPOINT, _CMD_TAKEOFF = 16, 22
_FRAME_GLOBAL = 0
_QGC_ABSOLUTE, _QGC_ABOVE_TERRAIN = 2, 3  # QGroundControl AltitudeMode
_CIRCLE_VERTICES = 64


class Route(NamedTuple):
    """A path with everything needed to export it.

    Attributes:
        waypoints: ``[m, 3]`` float64 x km, y km, z m (local frame, z above the datum).
        scenario: the :class:`~uah_jax.Scenario` (with ``geo``).
        times_h: ``[m]`` arrival times, h, or ``None`` (then: at the UAH speed from 0).
        discs: ``[D, 5]`` forecast zone discs ``(t_h, threat, x, y, r km)`` to export
            with the path (GeoJSON/KML), or ``None``.
    """

    waypoints: np.ndarray
    scenario: Any
    times_h: np.ndarray | None = None
    discs: np.ndarray | None = None


def _scenario(s):
    from uah_jax.scenario import Scenario

    if isinstance(s, Scenario):
        return s
    if isinstance(s, dict):
        return Scenario.from_dict(s)
    raise TypeError(f"`scenario` (={type(s).__name__}) must be a Scenario (or its dict)")


def _mission_discs(plans) -> np.ndarray | None:
    rows = []
    for p in plans:
        times = np.asarray(getattr(p, "zone_times", ()), np.float64).reshape(-1)
        disc = np.asarray(getattr(p, "zone_disc", np.zeros((0, 0, 3))), np.float64)
        if disc.ndim != 3 or disc.shape[1] != times.shape[0]:
            continue
        for k in range(disc.shape[0]):
            for s, t in enumerate(times):
                if disc[k, s, 2] > 0:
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


def route(plan_or_mission, scenario=None, *, which="route") -> Route:
    """Normalises whatever :func:`export` accepts into a :class:`Route`.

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
    times = discs = None
    if isinstance(obj, Route):
        wp, scn, times, discs = obj
    elif isinstance(obj, tuple) and len(obj) == 2 and (
            isinstance(obj[1], dict) or hasattr(obj[1], "bounds")):
        wp, scn = obj
    elif hasattr(obj, "plans") and hasattr(obj, "track_xyz"):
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
    return Route(wp, scn, times, discs)


# ---------------------------------------------------------------------------------------
# Geometry in geographic terms
# ---------------------------------------------------------------------------------------

class _Geo(NamedTuple):
    lat: np.ndarray
    lon: np.ndarray
    amsl: np.ndarray
    agl: np.ndarray
    ground_amsl: np.ndarray
    t_h: np.ndarray


def _ground(scenario, x, y) -> np.ndarray:
    """Bilinear DEM height (m above the datum) at local points, in float64."""
    h = np.asarray(scenario.heights(), np.float64)
    x0, _, y0, _, _, _ = scenario.bounds
    c = scenario.cell_km
    u = np.clip((np.asarray(x) - x0) / c, 0.0, h.shape[1] - 1.0)
    v = np.clip((np.asarray(y) - y0) / c, 0.0, h.shape[0] - 1.0)
    j = np.clip(np.floor(u).astype(int), 0, h.shape[1] - 2)
    i = np.clip(np.floor(v).astype(int), 0, h.shape[0] - 2)
    fu, fv = u - j, v - i
    top = h[i, j] + fu * (h[i, j + 1] - h[i, j])
    bot = h[i + 1, j] + fu * (h[i + 1, j + 1] - h[i + 1, j])
    return top + fv * (bot - top)


def _geo_of(r: Route) -> _Geo:
    geo = r.scenario.geo
    if geo is None:
        raise ValueError("the scenario has no geographic reference (`terrain.geo`): build "
                         "it with TerrainSpec.from_geotiff, or give a generated terrain "
                         "geo=Geo.local(lat, lon)")
    x, y, z = r.waypoints.T
    lat, lon = geo.to_latlon(x, y)
    ground = _ground(r.scenario, x, y)
    if r.times_h is not None and r.times_h.shape == x.shape:
        t = r.times_h
    else:
        d = np.diff(r.waypoints, axis=0) * np.array([1.0, 1.0, 1e-3])
        t = np.concatenate([[0.0], np.cumsum(np.sqrt((d**2).sum(-1)))])
        t = t / r.scenario.uah.speed_kmh
    return _Geo(np.atleast_1d(lat), np.atleast_1d(lon), geo.amsl(z), z - ground,
                geo.amsl(ground), t)


def _circle(x, y, r_km):
    a = np.linspace(0.0, 2.0 * math.pi, _CIRCLE_VERTICES + 1)
    ring = np.stack([x + r_km * np.cos(a), y + r_km * np.sin(a)], axis=-1)
    ring[-1] = ring[0]
    return ring


def _ll_ring(geo, ring):
    ring = np.asarray(ring, np.float64)
    lat, lon = geo.to_latlon(ring[:, 0], ring[:, 1])
    out = np.stack([np.atleast_1d(lon), np.atleast_1d(lat)], axis=-1)
    out[-1] = out[0]
    return out


class _Area(NamedTuple):
    """One exported polygon: rings in [lon, lat] (exterior CCW first, holes CW)."""

    rings: list
    props: dict


def _areas(r: Route) -> list[_Area]:
    s, geo = r.scenario, r.scenario.geo
    out = []
    for k, z in enumerate(s.zones):
        for p, poly in enumerate(z.polygons):
            rings = [_ll_ring(geo, ring) for ring in orient(poly)]
            out.append(_Area(rings, {
                "role": "no-fly zone", "zone": k, "polygon": p, "name": z.name,
                "kind": z.kind, "margin_m": 1000.0 * s.zone_margin_km(z), "t_h": None}))
    for k, t in enumerate(s.threats):
        out.append(_Area([_ll_ring(geo, _circle(t.x, t.y, t.radius_km))], {
            "role": "threat", "threat": k, "kind": t.kind, "radius_m": 1000.0 * t.radius_km,
            "t_h": 0.0}))
    if r.discs is not None:
        kinds = [t.kind for t in s.threats]
        for t_h, k, cx, cy, rad in r.discs:
            k = int(k)
            out.append(_Area([_ll_ring(geo, _circle(cx, cy, rad))], {
                "role": "forecast zone", "threat": k,
                "kind": kinds[k] if k < len(kinds) else None, "radius_m": 1000.0 * rad,
                "t_h": float(t_h)}))
    return out


# ---------------------------------------------------------------------------------------
# Writers
# ---------------------------------------------------------------------------------------

def _qgc_item(seq, command, lat, lon, amsl, agl, above_terrain):
    mode = _QGC_ABOVE_TERRAIN if above_terrain else _QGC_ABSOLUTE
    return {
        "AMSLAltAboveTerrain": round(float(amsl), 3) if above_terrain else None,
        "Altitude": round(float(agl if above_terrain else amsl), 3),
        "AltitudeMode": mode,
        "autoContinue": True,
        "command": command,
        "doJumpId": seq,
        "frame": _FRAME_GLOBAL,
        "params": [0, 0, 0, None, float(lat), float(lon), round(float(amsl), 3)],
        "type": "SimpleItem",
    }


def plan_dict(r: Route, *, firmware: str = "px4", above_terrain: bool = False) -> dict:
    """The QGroundControl plan of a :class:`Route` as a dict (module docstring)."""
    if firmware not in _FIRMWARE:
        raise ValueError(f"`firmware` (={firmware!r}) must be one of {sorted(_FIRMWARE)}")
    g = _geo_of(r)
    geo, s = r.scenario.geo, r.scenario
    speed = s.uah.speed_kmh / 3.6
    items = [_qgc_item(i + 1, _CMD_TAKEOFF if i == 0 else _CMD_WAYPOINT, g.lat[i], g.lon[i],
                       g.amsl[i], g.agl[i], above_terrain) for i in range(len(g.lat))]
    circles = []
    for t in s.threats:
        lat, lon = geo.to_latlon(t.x, t.y)
        circles.append({"circle": {"center": [float(lat), float(lon)],
                                   "radius": 1000.0 * t.radius_km},
                        "inclusion": False, "version": 1})
    polygons = []
    for z in s.zones:
        for poly in z.polygons:
            ring = _ll_ring(geo, orient(poly)[0])[:-1]
            polygons.append({"polygon": [[float(la), float(lo)] for lo, la in ring],
                             "inclusion": False, "version": 1})
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "mission": {
            "version": 2,
            "firmwareType": _FIRMWARE[firmware],
            "vehicleType": _MAV_TYPE_HELICOPTER,
            "cruiseSpeed": speed,
            "hoverSpeed": speed,
            "globalPlanAltitudeMode": _QGC_ABOVE_TERRAIN if above_terrain else _QGC_ABSOLUTE,
            "plannedHomePosition": [float(g.lat[0]), float(g.lon[0]), float(g.ground_amsl[0])],
            "items": items,
        },
        "geoFence": {"version": 2, "circles": circles, "polygons": polygons},
        "rallyPoints": {"version": 2, "points": []},
    }


def _waypoints_text(r: Route) -> str:
    g = _geo_of(r)
    rows = [(0, 1, _FRAME_GLOBAL, _CMD_WAYPOINT, g.lat[0], g.lon[0], g.ground_amsl[0])]
    for i in range(len(g.lat)):
        rows.append((i + 1, 0, _FRAME_GLOBAL, _CMD_TAKEOFF if i == 0 else _CMD_WAYPOINT,
                     g.lat[i], g.lon[i], g.amsl[i]))
    lines = ["QGC WPL 110"]
    for seq, cur, frame, cmd, lat, lon, alt in rows:
        lines.append("\t".join([str(seq), str(cur), str(frame), str(cmd), "0", "0", "0", "0",
                                f"{lat:.10f}", f"{lon:.10f}", f"{alt:.3f}", "1"]))
    return "\n".join(lines) + "\n"


def geojson_dict(r: Route) -> dict:
    """The RFC 7946 FeatureCollection of a :class:`Route` (module docstring)."""
    g = _geo_of(r)
    s = r.scenario
    coords = [[float(lo), float(la), float(al)] for lo, la, al in zip(g.lon, g.lat, g.amsl)]
    feats = [{
        "type": "Feature",
        "geometry": {"type": "LineString", "coordinates": coords},
        "properties": {"role": "path", "name": s.name, "altitude": "m above mean sea level",
                       "amsl_m": [float(v) for v in g.amsl],
                       "agl_m": [float(v) for v in g.agl],
                       "t_h": [float(v) for v in g.t_h],
                       "speed_kmh": s.uah.speed_kmh},
    }]
    for role, i in (("start", 0), ("target", -1)):
        feats.append({"type": "Feature",
                      "geometry": {"type": "Point", "coordinates": coords[i]},
                      "properties": {"role": role, "agl_m": float(g.agl[i])}})
    for a in _areas(r):
        feats.append({"type": "Feature",
                      "geometry": {"type": "Polygon",
                                   "coordinates": [[[float(lo), float(la)] for lo, la in ring]
                                                   for ring in a.rings]},
                      "properties": a.props})
    return {"type": "FeatureCollection", "features": feats}


def _kml_coords(pts) -> str:
    return " ".join(",".join(f"{v:.10f}" if i < 2 else f"{v:.3f}" for i, v in enumerate(p))
                    for p in pts)


def _kml_text(r: Route) -> str:
    g = _geo_of(r)
    s = r.scenario
    desc = "; ".join(f"{i}: AMSL {a:.1f} m, AGL {h:.1f} m, t {t:.4f} h"
                     for i, (a, h, t) in enumerate(zip(g.amsl, g.agl, g.t_h)))
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           '<kml xmlns="http://www.opengis.net/kml/2.2">', "<Document>",
           f"<name>{escape(s.name)}</name>",
           "<Placemark><name>path</name>",
           f"<description>{escape(desc)}</description>",
           "<LineString><altitudeMode>absolute</altitudeMode><coordinates>",
           _kml_coords(zip(g.lon, g.lat, g.amsl)),
           "</coordinates></LineString></Placemark>"]
    for a in _areas(r):
        p = a.props
        label = p.get("name") or f"{p['role']} {p.get('zone', p.get('threat'))}"
        t = "" if p["t_h"] is None else f" at t = {p['t_h']:.4f} h"
        out.append(f"<Placemark><name>{escape(str(label))}</name>"
                   f"<description>{escape(p['role'] + ' (' + str(p['kind']) + ')' + t)}"
                   "</description><Polygon><altitudeMode>clampToGround</altitudeMode>")
        for k, ring in enumerate(a.rings):
            tag = "outerBoundaryIs" if k == 0 else "innerBoundaryIs"
            out.append(f"<{tag}><LinearRing><coordinates>{_kml_coords(ring)}"
                       f"</coordinates></LinearRing></{tag}>")
        out.append("</Polygon></Placemark>")
    out += ["</Document>", "</kml>"]
    return "\n".join(out) + "\n"


def _format_of(path: str, format: str | None) -> str:
    if format is not None:
        if format not in FORMATS:
            raise ValueError(f"`format` (={format!r}) must be one of {sorted(FORMATS)}")
        return format
    suffix = os.path.splitext(path)[1].lower()
    for name, suffixes in FORMATS.items():
        if suffix in suffixes:
            return name
    known = sorted(s for v in FORMATS.values() for s in v)
    raise ValueError(f"cannot tell the export format from {path!r}: use a suffix in "
                     f"{known} or pass `format=` ({sorted(FORMATS)})")


def export(plan_or_mission, path, format: str | None = None, *, scenario=None,
           which="route", firmware: str = "px4", above_terrain: bool = False) -> str:
    """Writes a planned path (and the scenario's threats and zones) for other software.

    Args:
        plan_or_mission: waypoints ``[m, 3]`` (x km, y km, z m above the datum) with
            ``scenario=``; a ``(waypoints, scenario)`` pair; a :class:`Route`; an object
            with ``waypoints`` and ``scenario``; or a mission record (see :func:`route`).
        path: the output file.
        format: ``"plan"``, ``"waypoints"``, ``"geojson"`` or ``"kml"``; default from
            the suffix (``.plan``, ``.waypoints``/``.mission``, ``.geojson``, ``.kml``).
        scenario: the :class:`~uah_jax.Scenario` (with a ``geo`` reference).
        which: for a mission record: ``"route"``, ``"track"``, ``"first"``, ``"last"`` or a
            plan index (see :func:`route`).
        firmware: ``.plan`` firmware type: ``"px4"`` (12), ``"ardupilot"`` (3),
            ``"generic"`` (0).
        above_terrain: ``.plan`` items in QGroundControl's "calculated above terrain"
            mode (``Altitude`` = height above the DEM, ``AMSLAltAboveTerrain`` = AMSL);
            default absolute AMSL.

    Returns:
        ``path``.

    Raises:
        ValueError: an unknown format, no scenario or no ``geo`` reference, bad
            waypoints. OSError: the file cannot be written (nothing is left at ``path``).
        ImportError: without pyproj (the ``geo`` extra).

    Examples:
        >>> uah_jax.export(uah_jax.decode(problem, E), "mission.plan", scenario=scenario)
    """
    path = os.fspath(path)
    fmt = _format_of(path, format)
    r = route(plan_or_mission, scenario, which=which)
    if fmt == "plan":
        text = json.dumps(plan_dict(r, firmware=firmware, above_terrain=above_terrain),
                          indent=4) + "\n"
    elif fmt == "waypoints":
        text = _waypoints_text(r)
    elif fmt == "geojson":
        text = json.dumps(geojson_dict(r), indent=1) + "\n"
    else:
        text = _kml_text(r)
    atomic_write(path, text)
    return path
