"""Missions out: a planned path as files that ground-control software and GIS read,
checked against the scenario before anything is written.

:func:`export` writes a path (waypoints ``[m, 3]`` in the local frame: x, y km, z m
above the map datum) with the scenario's threats and no-fly zones, in one of:

* ``"plan"`` — QGroundControl plan (JSON; suffix ``.plan`` or ``.mission``, which
  QGroundControl also opens as JSON): ``mission`` with a takeoff (MAV_CMD_NAV_TAKEOFF =
  22) at S, a speed item (MAV_CMD_DO_CHANGE_SPEED = 178: ground speed, the UAH's speed
  in m/s, throttle unchanged), a waypoint (MAV_CMD_NAV_WAYPOINT = 16) for each further
  point and the end item ``end`` asks for (below), frame 0 (MAV_FRAME_GLOBAL: altitudes
  AMSL) for items with a position and 2 (MAV_FRAME_MISSION) for the others; cruise and
  hover speed the UAH's; planned home at S on the ground. ``geoFence``: every no-fly
  zone **buffered by its margin** as hole-free exclusion polygons (a zone's hole is cut
  open, :mod:`uah_jax.geo._fence`), and an exclusion circle (radius R_max) per
  *stationary* threat (``speed_kmh == 0``). Moving threats are not fenced: a fence cannot
  move, and a circle at a threat's first position is wrong a minute later; they are
  listed in the metadata and drawn, time-stamped, in the GeoJSON and KML exports. Empty
  ``rallyPoints``.
* ``"waypoints"`` — ArduPilot / Mission Planner ``QGC WPL 110`` text: tab-separated
  ``index, current, frame, command, p1..p4, lat, lon, alt, autocontinue``; item 0 is
  home (S on the ground), then the takeoff, the speed item, the waypoints and the end
  item.
* ``"geojson"`` — RFC 7946: the path as a ``LineString``, S and T as points, the zones as
  polygons (exterior counter-clockwise, holes clockwise, closed) and the threats' and a
  mission's forecast zones as discs, each with ``t_h`` and ``time_start`` / ``time_end``
  (ISO 8601 UTC; ``null`` for static zones).
* ``"kml"`` — KML 2.2: the path as a ``LineString`` with ``altitudeMode`` absolute (KML's
  absolute is above sea level), zones and discs as polygons; a moving threat's disc and a
  mission's forecast zones carry a ``TimeSpan`` (so Google Earth's time slider shows
  them move), static zones none.

**End of the mission** (``end``, one of :data:`ENDS`): ``"land"`` — MAV_CMD_NAV_LAND (21)
at T on the ground; ``"rtl"`` — MAV_CMD_NAV_RETURN_TO_LAUNCH (20): the return leg is
flown by the autopilot and is **neither planned nor checked** (a ``UserWarning`` and the
metadata say so); ``"loiter"`` — MAV_CMD_NAV_LOITER_UNLIM (17) at T's altitude.

**Checks** (:func:`check_route`): every export checks the route it writes against the
scenario and refuses (:class:`ExportRefused`, one line, nothing written) unless
``force``: a waypoint outside the map (the DEM's extent, or the box's altitude range); a
leg under the terrain or below terrain + H_safe anywhere along it (the exact minimum of
the bilinear terrain along each straight leg, with :func:`uah_jax.assess`'s take-off and
landing allowance); a leg within a no-fly zone's margin; a leg within a threat's R_max
(threats where the scenario's static field puts them, what :func:`uah_jax.assess`
judges a plain path against; for a mission record, whose threats move, the record's own
true exposure instead); a turn or a climb beyond the yaw and pitch limits (eqs. 30–35).
A forced export records the failed checks and the reason.

**Metadata** (the writer, the checks, the reason a failing route was forced, the end
item, the moving threats, the start time): ``.plan`` a top-level member ``"uah_jax"``
(QGroundControl's loader reads only the keys it knows); GeoJSON a top-level foreign
member ``"uah_jax"``; KML ``<ExtendedData>``; ``.waypoints`` a sidecar ``<file>.json``,
because QGroundControl's text loader rejects any line that is not an item (pymavlink and
Mission Planner skip ``#`` lines, QGroundControl does not).

Altitudes: the library's z is metres above the map datum; every format gets
``AMSL = z + geo.amsl_offset_m`` (:class:`~uah_jax.geo.Geo`). Above-terrain heights are
``z`` minus the DEM's bilinear height at the point (the GeoJSON properties, the KML
descriptions, and the ``.plan`` items with ``above_terrain=True``, which uses
QGroundControl's "calculated above terrain" mode with the AMSL value alongside). GeoJSON
positions are 2-D ``[lon, lat]`` with the heights in properties (``amsl_m``, ``agl_m``),
because RFC 7946 reads a third coordinate as height above the WGS84 ellipsoid, which
differs from AMSL by the geoid undulation N (−107 to +86 m); with
``geoid_undulation_m=N`` they are ``[lon, lat, AMSL + N]``.

The path may be given as waypoints plus the scenario, a ``(waypoints, scenario)`` pair,
a :class:`Route`, any object with ``waypoints`` and ``scenario`` attributes, or a
mission record (``scenario``, ``plans``, ``track_xyz``, ``exposure``: duck-typed; by
default the route it flew, stitched from its plans). Needs pyproj and shapely (the
``geo`` extra).

References:
    QGroundControl plan file format (docs.qgroundcontrol.com, "Plan File Format");
    MAVLink common message set (MAV_CMD, MAV_FRAME, SPEED_TYPE); RFC 7946; OGC KML 2.2;
    paper eqs. 30–37 (yaw, pitch, collision); ``docs/model.md`` §9.1, §10.7.
"""

from __future__ import annotations

import datetime
import json
import math
import os
import sys
import warnings
from typing import NamedTuple
from xml.sax.saxutils import escape

import numpy as np

from uah_jax._io import atomic_write
from uah_jax.geo._check import ExportRefused, RouteCheck, _check
from uah_jax.geo._fence import zone_fence
from uah_jax.geo._route import Route, route
from uah_jax.rings import orient
from uah_jax.terrain import ground_height

__all__ = ["export", "FORMATS", "ENDS", "check_destination", "start_time_utc"]

#: Formats and the file suffixes that select them (``.mission`` is QGroundControl's JSON
#: plan too: QGroundControl reads only ``.waypoints`` and ``.txt`` as text).
FORMATS = {"plan": (".plan", ".mission"), "waypoints": (".waypoints", ".txt"),
           "geojson": (".geojson",), "kml": (".kml",)}

#: What the vehicle does at T, the mission's last item (module docstring).
ENDS = ("land", "rtl", "loiter")

_FIRMWARE = {"px4": 12, "ardupilot": 3, "generic": 0}  # MAV_AUTOPILOT
_MAV_TYPE_HELICOPTER = 4
_CMD_WAYPOINT, _CMD_LOITER_UNLIM, _CMD_RTL, _CMD_LAND, _CMD_TAKEOFF = 16, 17, 20, 21, 22
_CMD_CHANGE_SPEED = 178
_SPEED_TYPE_GROUND = 1  # MAVLink SPEED_TYPE: 0 airspeed, 1 ground speed
_FRAME_GLOBAL, _FRAME_MISSION = 0, 2
_QGC_ABSOLUTE, _QGC_ABOVE_TERRAIN = 2, 3  # QGroundControl AltitudeMode
_CIRCLE_VERTICES = 64
_RTL_NOTE = ("end=rtl: the return leg from T to the launch point is flown by the "
             "autopilot and is neither planned nor checked")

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
    x0, _, y0 = scenario.bounds[:3]
    return ground_height(scenario.heights(), x, y, x_min=x0, y_min=y0,
                         cell_km=scenario.cell_km)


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


def _end_h(r: Route, g: _Geo) -> float:
    """When the mission ends, h: the record's last track time, else the route's
    arrival at its last point."""
    t = np.asarray(getattr(r.mission, "track_t", ()), np.float64).reshape(-1)
    return float(max(t[-1], g.t_h[-1])) if t.size else float(g.t_h[-1])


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


def _moving(t) -> bool:
    """A threat moves unless its speed is 0 (``None`` is its type's mean speed)."""
    return t.speed_kmh is None or float(t.speed_kmh) != 0.0


class _Area(NamedTuple):
    """One exported polygon: rings in [lon, lat] (exterior CCW first, holes CW), its
    properties, and its time span in h from the start (``None``: static)."""

    rings: list
    props: dict
    t0: float | None
    t1: float | None


def _areas(r: Route, end_h: float) -> list[_Area]:
    """Zones (static), threat discs at their initial positions (static threats without
    time; a moving one from 0 to its first forecast slice or the mission's end), and
    the forecast discs in force (each from its slice time to the threat's next slice,
    or the end)."""
    s, geo = r.scenario, r.scenario.geo
    out = []
    for k, z in enumerate(s.zones):
        for p, poly in enumerate(z.polygons):
            rings = [_ll_ring(geo, ring) for ring in orient(poly)]
            out.append(_Area(rings, {
                "role": "no-fly zone", "zone": k, "polygon": p, "name": z.name,
                "kind": z.kind, "margin_m": 1000.0 * s.zone_margin_km(z), "t_h": None},
                None, None))
    discs = np.zeros((0, 5)) if r.discs is None else np.asarray(r.discs, np.float64)
    for k, t in enumerate(s.threats):
        mine = np.sort(discs[discs[:, 1] == k, 0])
        props = {"role": "threat", "threat": k, "name": getattr(t, "name", ""),
                 "kind": t.kind, "radius_m": 1000.0 * t.radius_km,
                 "moving": _moving(t), "t_h": 0.0 if _moving(t) else None}
        ring = [_ll_ring(geo, _circle(t.x, t.y, t.radius_km))]
        if not _moving(t):
            out.append(_Area(ring, props, None, None))
        elif not mine.size or mine[0] > 0.0:  # else its forecast from t = 0 says more
            t1 = float(mine[0]) if mine.size else end_h
            out.append(_Area(ring, props, 0.0, t1 if t1 > 0.0 else 1.0 / 60.0))
    for t_h, k, cx, cy, rad in discs:
        k = int(k)
        th = s.threats[k] if k < len(s.threats) else None
        later = discs[(discs[:, 1] == k) & (discs[:, 0] > t_h), 0]
        if later.size:
            t1 = float(later.min())
        else:
            before = discs[(discs[:, 1] == k) & (discs[:, 0] < t_h), 0]
            step = t_h - float(before.max()) if before.size else 1.0 / 60.0
            t1 = end_h if end_h > t_h else t_h + step
        out.append(_Area([_ll_ring(geo, _circle(cx, cy, rad))], {
            "role": "forecast zone", "threat": k,
            "name": getattr(th, "name", "") if th is not None else "",
            "kind": th.kind if th is not None else None, "radius_m": 1000.0 * rad,
            "t_h": float(t_h)}, float(t_h), t1))
    return out


# ---------------------------------------------------------------------------------------
# Times and metadata
# ---------------------------------------------------------------------------------------

def start_time_utc(start_time=None) -> datetime.datetime:
    """An export's ``start_time`` as an aware UTC ``datetime`` (whole seconds): a
    timezone-aware ``datetime``, or an ISO 8601 string with its zone (a trailing ``Z``
    read on every Python); ``None``: now.

    Raises:
        ValueError: not ISO 8601, or no time zone. TypeError: another type.
    """
    if start_time is None:
        t = datetime.datetime.now(datetime.timezone.utc)
    elif isinstance(start_time, datetime.datetime):
        t = start_time
    elif isinstance(start_time, str):
        text = start_time.strip()
        if text.endswith(("Z", "z")):  # Python < 3.11 reads no "Z"
            text = text[:-1] + "+00:00"
        try:
            t = datetime.datetime.fromisoformat(text)
        except ValueError:
            raise ValueError(f"`start_time` (={start_time!r}) is not an ISO 8601 date and "
                             "time, e.g. 2025-06-01T08:00:00Z") from None
    else:
        raise TypeError(f"`start_time` (={start_time!r}) must be a datetime or an ISO 8601 "
                        "string")
    if t.tzinfo is None or t.utcoffset() is None:
        raise ValueError(f"`start_time` (={start_time!r}) has no time zone: give one "
                         "(e.g. ...Z for UTC)")
    return t.astimezone(datetime.timezone.utc).replace(microsecond=0)


def _iso(start: datetime.datetime, t_h: float | None) -> str | None:
    if t_h is None:
        return None
    t = start + datetime.timedelta(seconds=round(float(t_h) * 3600.0))
    return t.strftime("%Y-%m-%dT%H:%M:%SZ")


def _version() -> str:
    root = sys.modules.get("uah_jax")
    v = getattr(root, "__version__", None)
    if v is None:
        from importlib.metadata import PackageNotFoundError, version

        try:
            v = version("uah-jax")
        except PackageNotFoundError:
            v = "unknown"
    return str(v)


def _metadata(r: Route, check: RouteCheck, force, end: str, start, geoid_m) -> dict:
    s = r.scenario
    moving = []
    for k, t in enumerate(s.threats):
        if not _moving(t):
            continue
        lat, lon = s.geo.to_latlon(t.x, t.y) if s.geo is not None else (None, None)
        speed = s.motion[t.kind].mean_speed_kmh if t.speed_kmh is None else t.speed_kmh
        moving.append({
            "threat": k, "name": getattr(t, "name", ""), "kind": t.kind,
            "initial_lat": None if lat is None else float(lat),
            "initial_lon": None if lon is None else float(lon),
            "radius_m": 1000.0 * t.radius_km, "speed_kmh": float(speed),
            "heading_deg": float(t.heading_deg),
            "note": "moves: not fenced; see the time-stamped zones of the GeoJSON / KML "
                    "export"})
    forced = None
    if not check.ok:
        forced = force if isinstance(force, str) else "forced without a reason"
    return {"version": _version(), "writer": f"uah-jax {_version()}", "scenario": s.name,
            "checks": check.to_dict(), "forced": forced, "end": end,
            "end_note": _RTL_NOTE if end == "rtl" else None,
            "moving_threats": moving, "start_time": _iso(start, 0.0),
            "geoid_undulation_m": geoid_m,
            "altitudes": "AMSL = z + amsl_offset_m (m above mean sea level)"}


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


def _qgc_command(seq, command, params):
    """An item without a position (QGroundControl writes no altitude keys for those)."""
    return {"autoContinue": True, "command": command, "doJumpId": seq,
            "frame": _FRAME_MISSION, "params": [float(v) for v in params],
            "type": "SimpleItem"}


def _speed_params(s) -> list[float]:
    """DO_CHANGE_SPEED: ground speed (SPEED_TYPE 1), the UAH's speed in m/s, throttle
    unchanged (-1), param 4 0 (absolute; reserved in recent MAVLink)."""
    return [_SPEED_TYPE_GROUND, s.uah.speed_kmh / 3.6, -1.0, 0.0]


def _check_options(firmware: str, end: str) -> None:
    if firmware not in _FIRMWARE:
        raise ValueError(f"`firmware` (={firmware!r}) must be one of {sorted(_FIRMWARE)}")
    if end not in ENDS:
        raise ValueError(f"`end` (={end!r}) must be one of {ENDS}")


def plan_dict(r: Route, *, firmware: str = "px4", above_terrain: bool = False,
              end: str = "land", meta: dict | None = None) -> dict:
    """The QGroundControl plan of a :class:`Route` as a dict (module docstring); ``meta``
    goes under the top-level key ``"uah_jax"`` (QGroundControl ignores keys it does not
    know)."""
    _check_options(firmware, end)
    g = _geo_of(r)
    geo, s = r.scenario.geo, r.scenario
    speed = s.uah.speed_kmh / 3.6
    items = [_qgc_item(1, _CMD_TAKEOFF, g.lat[0], g.lon[0], g.amsl[0], g.agl[0],
                       above_terrain),
             _qgc_command(2, _CMD_CHANGE_SPEED, _speed_params(s) + [0.0, 0.0, 0.0])]
    for i in range(1, len(g.lat)):
        items.append(_qgc_item(len(items) + 1, _CMD_WAYPOINT, g.lat[i], g.lon[i], g.amsl[i],
                               g.agl[i], above_terrain))
    seq = len(items) + 1
    if end == "rtl":
        items.append(_qgc_command(seq, _CMD_RTL, [0.0] * 7))
    elif end == "land":
        items.append(_qgc_item(seq, _CMD_LAND, g.lat[-1], g.lon[-1], g.ground_amsl[-1], 0.0,
                               above_terrain))
    else:
        items.append(_qgc_item(seq, _CMD_LOITER_UNLIM, g.lat[-1], g.lon[-1], g.amsl[-1],
                               g.agl[-1], above_terrain))
    circles = []
    for t in s.threats:
        if _moving(t):
            continue
        lat, lon = geo.to_latlon(t.x, t.y)
        circles.append({"circle": {"center": [float(lat), float(lon)],
                                   "radius": 1000.0 * t.radius_km},
                        "inclusion": False, "version": 1})
    polygons = []
    for z in s.zones:
        for ring in zone_fence(z, s.zone_margin_km(z)):
            ll = _ll_ring(geo, ring)[:-1]
            polygons.append({"polygon": [[float(la), float(lo)] for lo, la in ll],
                             "inclusion": False, "version": 1})
    out = {
        "fileType": "Plan",
        "version": 1,
        "groundStation": f"uah-jax {_version()}",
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
    if meta is not None:
        out["uah_jax"] = meta
    return out


def _waypoints_text(r: Route, end: str = "land") -> str:
    _check_options("px4", end)
    g = _geo_of(r)
    z3 = (0.0, 0.0, 0.0)
    rows = [(1, _FRAME_GLOBAL, _CMD_WAYPOINT, (0, 0, 0, 0), (g.lat[0], g.lon[0],
                                                            g.ground_amsl[0])),
            (0, _FRAME_GLOBAL, _CMD_TAKEOFF, (0, 0, 0, 0), (g.lat[0], g.lon[0], g.amsl[0])),
            (0, _FRAME_MISSION, _CMD_CHANGE_SPEED, _speed_params(r.scenario), z3)]
    for i in range(1, len(g.lat)):
        rows.append((0, _FRAME_GLOBAL, _CMD_WAYPOINT, (0, 0, 0, 0),
                     (g.lat[i], g.lon[i], g.amsl[i])))
    if end == "rtl":
        rows.append((0, _FRAME_MISSION, _CMD_RTL, (0, 0, 0, 0), z3))
    elif end == "land":
        rows.append((0, _FRAME_GLOBAL, _CMD_LAND, (0, 0, 0, 0),
                     (g.lat[-1], g.lon[-1], g.ground_amsl[-1])))
    else:
        rows.append((0, _FRAME_GLOBAL, _CMD_LOITER_UNLIM, (0, 0, 0, 0),
                     (g.lat[-1], g.lon[-1], g.amsl[-1])))
    lines = ["QGC WPL 110"]
    for seq, (cur, frame, cmd, prm, (lat, lon, alt)) in enumerate(rows):
        lines.append("\t".join([str(seq), str(cur), str(frame), str(cmd)]
                               + [f"{float(v):.6f}".rstrip("0").rstrip(".") if v else "0"
                                  for v in prm]
                               + [f"{lat:.10f}", f"{lon:.10f}", f"{alt:.3f}", "1"]))
    return "\n".join(lines) + "\n"


def geojson_dict(r: Route, *, start_time=None, geoid_undulation_m: float | None = None,
                 meta: dict | None = None) -> dict:
    """The RFC 7946 FeatureCollection of a :class:`Route` (module docstring); ``meta``
    goes into the top-level foreign member ``"uah_jax"``."""
    g = _geo_of(r)
    s = r.scenario
    start = start_time_utc(start_time)
    end_h = _end_h(r, g)
    if geoid_undulation_m is None:
        coords = [[float(lo), float(la)] for lo, la in zip(g.lon, g.lat)]
        height = ("2-D positions (RFC 7946 reads a third coordinate as height above the "
                  "WGS84 ellipsoid, which differs from AMSL by the geoid undulation); "
                  "amsl_m: m above mean sea level, agl_m: m above the DEM")
    else:
        n = float(geoid_undulation_m)
        coords = [[float(lo), float(la), float(al) + n]
                  for lo, la, al in zip(g.lon, g.lat, g.amsl)]
        height = (f"third coordinate: m above the WGS84 ellipsoid = AMSL + geoid "
                  f"undulation {n:g} m; amsl_m: m above mean sea level, agl_m: m above "
                  "the DEM")
    feats = [{
        "type": "Feature",
        "geometry": {"type": "LineString", "coordinates": coords},
        "properties": {"role": "path", "name": s.name, "altitude": height,
                       "amsl_m": [float(v) for v in g.amsl],
                       "agl_m": [float(v) for v in g.agl],
                       "t_h": [float(v) for v in g.t_h],
                       "time": [_iso(start, v) for v in g.t_h],
                       "time_start": _iso(start, float(g.t_h[0])),
                       "time_end": _iso(start, float(g.t_h[-1])),
                       "speed_kmh": s.uah.speed_kmh},
    }]
    for role, i in (("start", 0), ("target", -1)):
        feats.append({"type": "Feature",
                      "geometry": {"type": "Point", "coordinates": coords[i]},
                      "properties": {"role": role, "amsl_m": float(g.amsl[i]),
                                     "agl_m": float(g.agl[i]),
                                     "time": _iso(start, float(g.t_h[i]))}})
    for a in _areas(r, end_h):
        feats.append({"type": "Feature",
                      "geometry": {"type": "Polygon",
                                   "coordinates": [[[float(lo), float(la)] for lo, la in ring]
                                                   for ring in a.rings]},
                      "properties": {**a.props, "time_start": _iso(start, a.t0),
                                     "time_end": _iso(start, a.t1)}})
    out = {"type": "FeatureCollection", "features": feats}
    if meta is not None:
        out["uah_jax"] = meta
    return out


def _kml_coords(pts) -> str:
    return " ".join(",".join(f"{v:.10f}" if i < 2 else f"{v:.3f}" for i, v in enumerate(p))
                    for p in pts)


def _area_label(p: dict) -> str:
    """A zone's or disc's name in a viewer: its own name (a zone's, a threat's), else its
    role and index."""
    if p["role"] == "no-fly zone":
        return p.get("name") or f"no-fly zone {p['zone']}"
    who = p.get("name") or f"{p['kind']} {p['threat']}"
    return who if p["role"] == "threat" else f"{who} forecast"


def _kml_text(r: Route, *, start_time=None, meta: dict | None = None) -> str:
    g = _geo_of(r)
    s = r.scenario
    start = start_time_utc(start_time)
    desc = "; ".join(f"{i}: AMSL {a:.1f} m, AGL {h:.1f} m, t {t:.4f} h"
                     for i, (a, h, t) in enumerate(zip(g.amsl, g.agl, g.t_h)))
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           '<kml xmlns="http://www.opengis.net/kml/2.2">', "<Document>",
           f"<name>{escape(s.name)}</name>"]
    if meta is not None:
        out.append('<ExtendedData><Data name="uah_jax"><value>'
                   f"{escape(json.dumps(meta, allow_nan=False))}</value></Data></ExtendedData>")
    out += ["<Placemark><name>path</name>",
            f"<description>{escape(desc)}</description>",
            "<LineString><altitudeMode>absolute</altitudeMode><coordinates>",
            _kml_coords(zip(g.lon, g.lat, g.amsl)),
            "</coordinates></LineString></Placemark>"]
    for a in _areas(r, _end_h(r, g)):
        p = a.props
        t = "" if p["t_h"] is None else f" at t = {p['t_h']:.4f} h"
        span = "" if a.t0 is None else (f"<TimeSpan><begin>{_iso(start, a.t0)}</begin>"
                                        f"<end>{_iso(start, a.t1)}</end></TimeSpan>")
        data = "".join(f'<Data name="{k}"><value>{escape(str(v))}</value></Data>'
                       for k, v in p.items() if v is not None and v != "")
        # KML 2.2's order: name, description, time, extended data, geometry
        out.append(f"<Placemark><name>{escape(_area_label(p))}</name>"
                   f"<description>{escape(p['role'] + ' (' + str(p['kind']) + ')' + t)}"
                   f"</description>{span}<ExtendedData>{data}</ExtendedData>"
                   "<Polygon><altitudeMode>clampToGround</altitudeMode>")
        for k, ring in enumerate(a.rings):
            tag = "outerBoundaryIs" if k == 0 else "innerBoundaryIs"
            pts = ((lo, la, 0.0) for lo, la in ring)  # lon,lat,alt; clamped to the ground
            out.append(f"<{tag}><LinearRing><coordinates>{_kml_coords(pts)}"
                       f"</coordinates></LinearRing></{tag}>")
        out.append("</Polygon></Placemark>")
    out += ["</Document>", "</kml>"]
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------------------------------
# Destination and export
# ---------------------------------------------------------------------------------------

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


def check_destination(path, format: str | None = None) -> str:
    """The export format of ``path``, after checking the file can be written there.

    Does no other work (no reading, no planning), so a command can call it before it
    flies or plans anything.

    Args:
        path: the file :func:`export` would write.
        format: a name of :data:`FORMATS`, or ``None`` for the suffix's (``.mission`` is
            QGroundControl's JSON plan).

    Returns:
        The format name.

    Raises:
        ValueError: an unknown format or suffix (the message lists the known ones).
        FileNotFoundError, NotADirectoryError, IsADirectoryError, PermissionError: the
            folder is missing or not a folder, ``path`` is a folder, or the folder is not
            writable (each message names ``path``).
    """
    path = os.fspath(path)
    fmt = _format_of(path, format)
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise IsADirectoryError(f"cannot write {path!r}: it is a folder")
    if not os.path.exists(folder):
        raise FileNotFoundError(f"cannot write {path!r}: the folder {folder!r} does not exist")
    if not os.path.isdir(folder):
        raise NotADirectoryError(f"cannot write {path!r}: {folder!r} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise PermissionError(f"cannot write {path!r}: the folder {folder!r} is not writable")
    return fmt


def _check_force(force):
    if not isinstance(force, (bool, str)):
        raise TypeError(f"`force` (={force!r}) must be False, True or a reason (str)")


def export(plan_or_mission, path, format: str | None = None, *, scenario=None,
           which="route", firmware: str = "px4", above_terrain: bool = False,
           end: str = "land", force: bool | str = False, start_time=None,
           geoid_undulation_m: float | None = None) -> str:
    """Checks a planned path and writes it (with the scenario's threats and zones) for
    other software.

    Args:
        plan_or_mission: waypoints ``[m, 3]`` (x km, y km, z m above the datum) with
            ``scenario=``; a ``(waypoints, scenario)`` pair; a :class:`Route`; an object
            with ``waypoints`` and ``scenario``; or a mission record (see :func:`route`).
        path: the output file.
        format: ``"plan"``, ``"waypoints"``, ``"geojson"`` or ``"kml"``; default from
            the suffix (:data:`FORMATS`: ``.plan``/``.mission``, ``.waypoints``/``.txt``,
            ``.geojson``, ``.kml``).
        scenario: the :class:`~uah_jax.Scenario` (with a ``geo`` reference).
        which: for a mission record: ``"route"``, ``"track"``, ``"first"``, ``"last"`` or a
            plan index (see :func:`route`).
        firmware: ``.plan`` firmware type: ``"px4"`` (12), ``"ardupilot"`` (3),
            ``"generic"`` (0).
        above_terrain: ``.plan`` items in QGroundControl's "calculated above terrain"
            mode (``Altitude`` = height above the DEM, ``AMSLAltAboveTerrain`` = AMSL);
            default absolute AMSL.
        end: the mission's last item, one of :data:`ENDS` (module docstring); ``"rtl"``
            warns that the return leg is not planned or checked.
        force: ``False`` (default): refuse a route that fails :func:`check_route`;
            ``True`` or a reason (str): write it anyway, recording the failed checks and
            the reason in the file's metadata.
        start_time: the take-off time for the time-stamped zones (KML ``TimeSpan``,
            GeoJSON ``time_start`` / ``time_end``): a timezone-aware ``datetime`` or an
            ISO 8601 string with its zone; default the current UTC time (recorded in the
            file).
        geoid_undulation_m: the geoid undulation N at the site (m above the WGS84
            ellipsoid); GeoJSON positions then carry the ellipsoidal height AMSL + N as
            RFC 7946 reads it (default: 2-D positions, heights in properties).

    Returns:
        ``path``.

    Raises:
        ExportRefused: the route fails a check and ``force`` is off (nothing written).
        ValueError: an unknown format or ``end``, no scenario or no ``geo`` reference, bad
            waypoints or ``start_time``. OSError: the file cannot be written (nothing is
            left at ``path``). ImportError: without pyproj or shapely (the ``geo`` extra).

    Warns:
        UserWarning: ``end="rtl"`` (the return leg is neither planned nor checked).

    Examples:
        >>> uah_jax.export(uah_jax.decode(problem, E), "mission.plan", scenario=scenario)
        >>> uah_jax.export(mission, "m.waypoints", end="loiter", force="test range")
    """
    path = os.fspath(path)
    fmt = _format_of(path, format)
    _check_options(firmware, end)
    _check_force(force)
    start = start_time_utc(start_time)
    if geoid_undulation_m is not None:
        n = float(geoid_undulation_m)
        if not (math.isfinite(n) and abs(n) <= 150.0):
            raise ValueError(f"`geoid_undulation_m` (={geoid_undulation_m!r}) must be finite "
                             "and within [-150, 150] m")
        geoid_undulation_m = n
    r = route(plan_or_mission, scenario, which=which)
    _geo_of(r)  # a scenario without a geographic reference fails before the checks
    check = _check(r)
    if not check.ok and force is False:
        more = len(check.problems) - 1
        raise ExportRefused(
            f"not writing {path!r}: {check.problems[0]}"
            + (f" (and {more} more problem{'s' if more > 1 else ''})" if more else "")
            + " (pass force=True / --force to write it anyway)", check)
    if end == "rtl":
        warnings.warn(_RTL_NOTE, UserWarning, stacklevel=2)
    meta = _metadata(r, check, force, end, start, geoid_undulation_m)
    sidecar = None
    if fmt == "plan":
        text = json.dumps(plan_dict(r, firmware=firmware, above_terrain=above_terrain,
                                    end=end, meta=meta), indent=4, allow_nan=False) + "\n"
    elif fmt == "waypoints":
        text = _waypoints_text(r, end)
        sidecar = path + ".json"
    elif fmt == "geojson":
        text = json.dumps(geojson_dict(r, start_time=start,
                                       geoid_undulation_m=geoid_undulation_m, meta=meta),
                          indent=1, allow_nan=False) + "\n"
    else:
        text = _kml_text(r, start_time=start, meta=meta)
    if sidecar is not None:
        atomic_write(sidecar, json.dumps({"file": os.path.basename(path), **meta}, indent=1,
                                         allow_nan=False) + "\n")
    try:
        atomic_write(path, text)
    except BaseException:
        if sidecar is not None and os.path.exists(sidecar):
            os.unlink(sidecar)
        raise
    return path
