"""Threats and no-fly zones from GeoJSON (RFC 7946: WGS84 ``[lon, lat]`` coordinates).

Each feature of a ``FeatureCollection`` (or a single ``Feature``) becomes:

* ``Point`` → a :class:`~uah_jax.Threat`. Properties: ``kind`` (``"radar"``,
  ``"missile"``, ``"gun"``; required), ``radius_m`` (R_max, m, > 0; required), and
  optionally ``heading_deg`` (or ``heading``; degrees counter-clockwise from east, a
  multiple of 45), ``intention`` (1 or 2), ``speed_kmh`` (>= 0). The threat's ``name``
  is the feature's ``name`` property, else its ``id`` (the feature member, or an ``id``
  property), else empty.
* ``Polygon`` / ``MultiPolygon`` → a static no-fly :class:`~uah_jax.scenario.NoFlyZone`
  (exact distance to the polygon in the cost; :mod:`uah_jax.threats.polygons`).
  Properties, all optional: ``name`` (else the ``id``), ``kind`` (cost type, default
  ``"gun"``), ``margin_m`` (R_max of the zone, m, > 0; default one terrain cell).

Other properties are ignored. Each property is checked in the unit the file gives it
(``radius_m`` in metres, before it becomes ``radius_km``), and an error names the
feature by its index and any ``name`` / ``id``, then the property:
``feature 1 (name 'x'): property `radius_m` (=-100) must be > 0``.

Coordinates: positions are ``[lon, lat]`` WGS84 degrees (RFC 7946). A third value
(RFC 7946: height above the ellipsoid) is ignored: a threat stands on the terrain (its
altitude is the ground's, as every threat's is) and a zone covers all altitudes. A
top-level ``crs`` member — allowed by the 2008 GeoJSON specification, dropped by RFC 7946
— is honoured rather than ignored: ``{"type": "name", "properties": {"name": ...}}`` (or
the older ``{"type": "EPSG", "properties": {"code": 3857}}``) naming WGS84 (``OGC:1.3:CRS84``,
``EPSG:4326``) changes nothing — positions are still read ``[lon, lat]``, as GDAL reads
them — and any other CRS pyproj understands (e.g. ``urn:ogc:def:crs:EPSG::3857``) has
its positions transformed to WGS84 longitude/latitude (``always_xy``: x, y order) before
anything else. A CRS pyproj cannot parse, a linked CRS, or a ``crs`` on a feature or
geometry is refused. Positions then go through the scenario's :class:`~uah_jax.geo.Geo`
into the local frame (km).

Anything invalid — another geometry type, a missing or bad property, an unclosed ring,
a self-intersection, a point or vertex outside the terrain — is a ``ValueError`` naming
the feature.

Needs pyproj (the ``geo`` extra).
"""

from __future__ import annotations

import json
import math
import os

import numpy as np

from uah_jax.georef import lonlat_transform
from uah_jax.scenario import THREAT_KINDS, NoFlyZone, Threat

__all__ = ["read_geojson", "add_geojson"]


def _label(i: int, feat) -> str:
    bits = [f"feature {i}"]
    props = feat.get("properties") if isinstance(feat, dict) else None
    extra = []
    if isinstance(props, dict) and props.get("name") is not None:
        extra.append(f"name {props['name']!r}")
    if isinstance(feat, dict) and feat.get("id") is not None:
        extra.append(f"id {feat['id']!r}")
    elif isinstance(props, dict) and props.get("id") is not None:
        extra.append(f"id {props['id']!r}")
    if extra:
        bits.append(f"({', '.join(extra)})")
    return " ".join(bits)


def _name(feat: dict, props: dict) -> str:
    """The feature's ``name`` property, else its ``id``, as a string (or ``""``)."""
    for v in (props.get("name"), feat.get("id"), props.get("id")):
        if v is not None:
            return str(v)
    return ""


def _features(data, src: str):
    if not isinstance(data, dict):
        raise ValueError(f"GeoJSON {src}: must be a JSON object")
    typ = data.get("type")
    if typ == "FeatureCollection":
        feats = data.get("features")
        if not isinstance(feats, list):
            raise ValueError(f"GeoJSON {src}: `features` must be a list")
        return feats
    if typ == "Feature":
        return [data]
    raise ValueError(f"GeoJSON {src}: type must be 'FeatureCollection' or 'Feature', "
                     f"got {typ!r}")


def _crs(data: dict, src: str):
    """The ``(x, y) -> (lon, lat)`` transform of the top-level ``crs`` member, or
    ``None`` for none / WGS84 (module docstring)."""
    crs = data.get("crs")
    if crs is None:
        return None
    where = f"GeoJSON {src}: its `crs`"
    props = crs.get("properties") if isinstance(crs, dict) else None
    if not isinstance(props, dict):
        raise ValueError(f"{where} (={crs!r}) must be an object with `type` and "
                         "`properties` (e.g. {'type': 'name', 'properties': {'name': "
                         "'urn:ogc:def:crs:EPSG::3857'}})")
    typ = crs.get("type")
    if typ == "name" and isinstance(props.get("name"), str):
        name = props["name"]
    elif typ == "EPSG" and isinstance(props.get("code"), int):
        name = f"EPSG:{props['code']}"
    elif typ == "link":
        raise ValueError(f"{where} is a link ({props.get('href')!r}), which is not "
                         "supported; reproject the file to WGS84 longitude/latitude "
                         "(ogr2ogr -t_srs EPSG:4326 out.geojson in.geojson)")
    else:
        raise ValueError(f"{where} (={crs!r}) must name a CRS: {{'type': 'name', "
                         "'properties': {'name': 'urn:ogc:def:crs:EPSG::3857'}}")
    try:
        return lonlat_transform(name, where)
    except ValueError as e:
        raise ValueError(f"{e}; reproject the file to WGS84 longitude/latitude (ogr2ogr "
                         "-t_srs EPSG:4326 out.geojson in.geojson) or correct its `crs`"
                         ) from None


def _lonlat(coords, what: str, transform=None) -> np.ndarray:
    """``[N, 2]`` lon, lat of GeoJSON positions (the third value, if any, dropped)."""
    try:
        arr = np.asarray([[float(c[0]), float(c[1])] for c in coords], np.float64)
    except (TypeError, ValueError, IndexError, KeyError):
        raise ValueError(f"{what} must be [lon, lat] positions") from None
    if arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must hold finite [lon, lat] positions")
    given = arr
    if transform is not None:
        lon, lat = transform(arr[:, 0], arr[:, 1])
        arr = np.stack([np.atleast_1d(lon), np.atleast_1d(lat)], axis=1)
        bad = ~np.all(np.isfinite(arr), axis=1)
        if np.any(bad):
            k = int(np.argmax(bad))
            raise ValueError(f"{what}: position {k} {given[k].tolist()} has no WGS84 "
                             "longitude/latitude in the file's `crs`")
    out = (np.abs(arr[:, 0]) > 180) | (np.abs(arr[:, 1]) > 90)
    if np.any(out):
        k = int(np.argmax(out))
        raise ValueError(f"{what} has a position outside lon [-180, 180], lat [-90, 90]: "
                         f"position {k} {given[k].tolist()} (GeoJSON is [lon, lat] in WGS84 "
                         "degrees; swapped?)")
    return arr


def _to_local(geo, lonlat: np.ndarray):
    x, y = geo.from_latlon(lonlat[:, 1], lonlat[:, 0])
    return np.atleast_1d(x), np.atleast_1d(y)


def _check_inside(x, y, bounds, what):
    if bounds is None:
        return
    x0, x1, y0, y1 = bounds[:4]
    out = (x < x0) | (x > x1) | (y < y0) | (y > y1)
    if np.any(out):
        k = int(np.argmax(out))
        raise ValueError(f"{what} lies outside the terrain: ({x[k]:.6g}, {y[k]:.6g}) km in "
                         f"the local frame, map x in [{x0}, {x1}], y in [{y0}, {y1}]")


def _number(props: dict, key: str, required: bool = False):
    """A finite number property, or ``None`` when absent (messages name the property;
    the feature's label is added by the caller)."""
    v = props.get(key)
    if v is None:
        if required:
            raise ValueError(f"property `{key}` is required")
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"property `{key}` (={v!r}) must be a number")
    if not math.isfinite(v):
        raise ValueError(f"property `{key}` (={v!r}) must be a finite number")
    return v


def _rule(ok: bool, key: str, v, rule: str) -> None:
    if not ok:
        raise ValueError(f"property `{key}` (={v!r}) {rule}")


def _kind(props: dict, default: str | None):
    v = props.get("kind", default)
    allowed = ", ".join(repr(k) for k in THREAT_KINDS)
    if v is None:
        raise ValueError(f"property `kind` is required (one of {allowed})")
    _rule(isinstance(v, str) and v in THREAT_KINDS, "kind", v, f"must be one of {allowed}")
    return v


def _threat(feat: dict, props: dict, x: float, y: float):
    kind = _kind(props, None)
    radius = _number(props, "radius_m", required=True)
    _rule(radius > 0, "radius_m", radius, "must be > 0")
    key = "heading_deg" if props.get("heading_deg") is not None else "heading"
    heading = _number(props, key)
    heading = 0.0 if heading is None else heading
    _rule(float(heading) % 45.0 == 0.0, key, heading,
          "must be a multiple of 45 (degrees counter-clockwise from east)")
    speed = _number(props, "speed_kmh")
    if speed is not None:
        _rule(speed >= 0, "speed_kmh", speed, "must be >= 0")
    intention = props.get("intention", 1)
    _rule(intention in (1, 2) and not isinstance(intention, bool), "intention", intention,
          "must be 1 (towards a destination) or 2 (evading)")
    return Threat(kind=kind, x=x, y=y, heading_deg=heading, speed_kmh=speed,
                  intention=int(intention), radius_km=radius / 1000.0,
                  name=_name(feat, props))


def _zone(feat: dict, props: dict, typ: str, coords, geo, bounds, transform):
    kind = _kind(props, "gun")
    margin = _number(props, "margin_m")
    if margin is not None:
        _rule(margin > 0, "margin_m", margin, "must be > 0")
    polys = [coords] if typ == "Polygon" else coords
    if not isinstance(polys, list) or not polys:
        raise ValueError(f"its {typ} has no coordinates")
    local = []
    for p, poly in enumerate(polys):
        if not isinstance(poly, list) or not poly:
            raise ValueError(f"polygon {p} has no ring")
        rings = []
        for r, ring in enumerate(poly):
            what = f"polygon {p} ring {r}" if typ == "MultiPolygon" else f"ring {r}"
            if not isinstance(ring, list):
                raise ValueError(f"{what} must be a list of positions")
            ll = _lonlat(ring, what, transform)
            if len(ll) < 4 or not np.array_equal(ll[0], ll[-1]):
                raise ValueError(f"{what} is not closed (GeoJSON rings repeat their first "
                                 f"position last, >= 4 positions); got {len(ll)} positions")
            x, y = _to_local(geo, ll)
            _check_inside(x, y, bounds, what)
            rings.append([(float(a), float(b)) for a, b in zip(x, y)])
            rings[-1][-1] = rings[-1][0]  # closed exactly after projection
        local.append(rings)
    return NoFlyZone(polygons=local, name=_name(feat, props), kind=kind,
                     margin_km=None if margin is None else margin / 1000.0)


def read_geojson(src, geo, bounds=None):
    """Threats and no-fly zones of a GeoJSON file or dict (module docstring).

    Args:
        src: a path, or the parsed GeoJSON ``dict``.
        geo: the :class:`~uah_jax.geo.Geo` of the local frame.
        bounds: ``(x_min, x_max, y_min, y_max, ...)`` km; points and vertices outside
            are errors. ``None``: not checked here.

    Returns:
        ``(threats, zones)``: tuples of :class:`~uah_jax.Threat` and
        :class:`~uah_jax.scenario.NoFlyZone`, in file order.

    Raises:
        ValueError: invalid JSON or GeoJSON; a ``crs`` that cannot be used; a feature
            that is invalid (the message names it and the property).
        FileNotFoundError: a missing file. ImportError: without pyproj.
    """
    if isinstance(src, dict):
        data, name = src, "<dict>"
    else:
        name = repr(os.fspath(src))
        with open(src, encoding="utf-8") as fh:
            try:
                data = json.load(fh)
            except json.JSONDecodeError as e:
                raise ValueError(f"GeoJSON {name} is not valid JSON: {e}") from None
    feats = _features(data, name)
    transform = _crs(data, name)
    threats, zones = [], []
    for i, feat in enumerate(feats):
        label = f"GeoJSON {name} {_label(i, feat)}"
        try:
            if not isinstance(feat, dict) or feat.get("type") != "Feature":
                raise ValueError("must be a Feature object")
            geom = feat.get("geometry")
            props = feat.get("properties") or {}
            if not isinstance(geom, dict) or not isinstance(props, dict):
                raise ValueError("needs a `geometry` object and `properties` as an object")
            if (feat is not data and "crs" in feat) or "crs" in geom:
                raise ValueError("has its own `crs` member, which is not supported: give "
                                 "one `crs` for the whole file, or none (WGS84, RFC 7946)")
            typ = geom.get("type")
            coords = geom.get("coordinates")
            if typ == "Point":
                x, y = _to_local(geo, _lonlat([coords], "its Point", transform))
                _check_inside(x, y, bounds, "its Point")
                threats.append(_threat(feat, props, float(x[0]), float(y[0])))
            elif typ in ("Polygon", "MultiPolygon"):
                zones.append(_zone(feat, props, typ, coords, geo, bounds, transform))
            else:
                raise ValueError(f"geometry type {typ!r} is not supported (use Point for a "
                                 "threat, Polygon or MultiPolygon for a no-fly zone)")
        except (ValueError, TypeError) as e:
            raise ValueError(f"{label}: {e}") from None
    return tuple(threats), tuple(zones)


def add_geojson(scenario, src):
    """``scenario`` with the threats and no-fly zones of a GeoJSON file added.

    Args:
        scenario: a :class:`~uah_jax.Scenario` with a ``geo`` reference.
        src: a GeoJSON path or dict (module docstring).

    Returns:
        A new, validated :class:`~uah_jax.Scenario`.

    Raises:
        ValueError: a scenario without ``geo``, or an invalid feature (named).
    """
    if scenario.geo is None:
        raise ValueError("the scenario has no geographic reference (`terrain.geo`): build "
                         "it with TerrainSpec.from_geotiff, or give a generated terrain "
                         "geo=Geo.local(lat, lon)")
    threats, zones = read_geojson(src, scenario.geo, scenario.bounds)
    return scenario.replace(threats=tuple(scenario.threats) + threats,
                            zones=tuple(scenario.zones) + zones)
