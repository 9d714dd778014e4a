"""Threats and no-fly zones from GeoJSON (RFC 7946: WGS84 ``[lon, lat]`` coordinates).

Each feature of a ``FeatureCollection`` (or a single ``Feature``) becomes:

* ``Point`` → a :class:`~uah_jax.Threat`. Properties: ``kind`` (``"radar"``,
  ``"missile"``, ``"gun"``; required), ``radius_m`` (R_max, m; required), and optionally
  ``heading_deg`` (or ``heading``; degrees counter-clockwise from east, a multiple of
  45), ``intention`` (1 or 2), ``speed_kmh``.
* ``Polygon`` / ``MultiPolygon`` → a static no-fly :class:`~uah_jax.scenario.NoFlyZone`
  (exact distance to the polygon in the cost; :mod:`uah_jax.threats.polygons`).
  Properties, all optional: ``name``, ``kind`` (cost type, default ``"gun"``),
  ``margin_m`` (R_max of the zone, default one terrain cell).

Coordinates go through the scenario's :class:`~uah_jax.geo.Geo` into the local frame
(km). Anything invalid — another geometry type, a missing or bad property, an unclosed
ring, a self-intersection, a point or vertex outside the terrain — is a ``ValueError``
naming the feature: its index and any ``name`` / ``id``.

Needs pyproj (the ``geo`` extra).
"""

from __future__ import annotations

import json
import os

import numpy as np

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


def _lonlat(coords, what: str) -> np.ndarray:
    try:
        arr = np.asarray([[float(c[0]), float(c[1])] for c in coords], np.float64)
    except (TypeError, ValueError, IndexError, KeyError):
        raise ValueError(f"{what} must be [lon, lat] positions") from None
    if arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must hold finite [lon, lat] positions")
    if np.any(np.abs(arr[:, 0]) > 180) or np.any(np.abs(arr[:, 1]) > 90):
        raise ValueError(f"{what} has a position outside lon [-180, 180], lat [-90, 90] "
                         "(GeoJSON is [lon, lat] in WGS84 degrees)")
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


def _number(props, key, label, required=False, default=None):
    v = props.get(key, default)
    if v is None:
        if required:
            raise ValueError(f"{label}: property `{key}` is required")
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"{label}: property `{key}` (={v!r}) must be a number")
    return v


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
        ValueError: invalid JSON or GeoJSON; a feature that is invalid (the message
            names it).
        FileNotFoundError: a missing file. ImportError: without pyproj.
    """
    from uah_jax.scenario import NoFlyZone, Threat

    if isinstance(src, dict):
        data, name = src, "<dict>"
    else:
        name = repr(os.fspath(src))
        with open(src, encoding="utf-8") as fh:
            try:
                data = json.load(fh)
            except json.JSONDecodeError as e:
                raise ValueError(f"GeoJSON {name} is not valid JSON: {e}") from None
    threats, zones = [], []
    for i, feat in enumerate(_features(data, name)):
        label = f"GeoJSON {name} {_label(i, feat)}"
        try:
            if not isinstance(feat, dict) or feat.get("type") != "Feature":
                raise ValueError("must be a Feature object")
            geom = feat.get("geometry")
            props = feat.get("properties") or {}
            if not isinstance(geom, dict) or not isinstance(props, dict):
                raise ValueError("needs a `geometry` object and `properties` as an object")
            typ = geom.get("type")
            coords = geom.get("coordinates")
            if typ == "Point":
                x, y = _to_local(geo, _lonlat([coords], "its Point"))
                _check_inside(x, y, bounds, "its Point")
                radius = _number(props, "radius_m", label, required=True)
                heading = props.get("heading_deg", props.get("heading", 0.0))
                speed = _number(props, "speed_kmh", label)
                threats.append(Threat(
                    kind=props.get("kind"), x=float(x[0]), y=float(y[0]),
                    heading_deg=heading, speed_kmh=speed,
                    intention=props.get("intention", 1), radius_km=radius / 1000.0))
            elif typ in ("Polygon", "MultiPolygon"):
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
                        ll = _lonlat(ring, what)
                        if len(ll) < 4 or not np.array_equal(ll[0], ll[-1]):
                            raise ValueError(f"{what} is not closed (GeoJSON rings repeat "
                                             f"their first position last, >= 4 positions); "
                                             f"got {len(ll)} positions")
                        x, y = _to_local(geo, ll)
                        _check_inside(x, y, bounds, what)
                        rings.append([(float(a), float(b)) for a, b in zip(x, y)])
                        rings[-1][-1] = rings[-1][0]  # closed exactly after projection
                    local.append(rings)
                margin = _number(props, "margin_m", label)
                zname = props.get("name")
                zones.append(NoFlyZone(
                    polygons=local, name="" if zname is None else str(zname),
                    kind=props.get("kind", "gun"),
                    margin_km=None if margin is None else margin / 1000.0))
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
