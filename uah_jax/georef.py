"""Where a scenario's local frame sits on the Earth: :class:`Geo`.

The library plans in a local frame (``docs/model.md`` §1): x east and y north in km, z in
m above the map datum. A :class:`Geo` ties that frame to a projected coordinate
reference system (CRS) in metres:

* local → projected: ``E = origin_e + 1000 x``, ``N = origin_n + 1000 y`` (metres),
* projected ↔ WGS84 latitude/longitude: pyproj, from the CRS,
* altitude: ``AMSL = z + amsl_offset_m`` (m above mean sea level).

A GeoTIFF terrain gets its :class:`Geo` from the file's own tags
(:func:`uah_jax.geo.read_geotiff`); a generated terrain can be placed anywhere with
:meth:`Geo.local`, an azimuthal-equidistant frame centred on a given latitude and
longitude. A :class:`Geo` is plain frozen data (hashable, JSON-serialisable); only the
lat/lon transforms need pyproj (the ``geo`` extra).

References:
    ``docs/model.md`` ("Real-world data": frames and datum).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from uah_jax._deps import require

__all__ = ["Geo", "WGS84", "lonlat_transform"]

#: The CRS of latitudes and longitudes everywhere in :mod:`uah_jax.geo`.
WGS84 = "EPSG:4326"


def _finite(name: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"`geo.{name}` (={v!r}) must be a finite number")
    return float(v)


@dataclass(frozen=True)
class Geo:
    """The geographic reference of a scenario's local frame.

    Attributes:
        crs: a projected CRS with metre axes (east, north), as pyproj accepts it:
            ``"EPSG:28348"``, a PROJ string or WKT.
        origin_e, origin_n: projected easting and northing (m) of the local point
            ``(x, y) = (0, 0)`` km.
        amsl_offset_m: altitude above mean sea level of the local ``z = 0`` (m), so
            ``AMSL = z + amsl_offset_m``. For a GeoTIFF whose heights are AMSL it is
            ``-z_offset`` of the terrain (undoing any shift applied when loading).

    Examples:
        >>> g = Geo.local(-33.86, 151.21)            # a generated map placed in Sydney
        >>> lat, lon = g.to_latlon(10.0, 5.0)        # 10 km east, 5 km north of (0, 0)
        >>> x, y = g.from_latlon(lat, lon)           # back to km (to well below 1 mm)
    """

    crs: str
    origin_e: float = 0.0
    origin_n: float = 0.0
    amsl_offset_m: float = 0.0

    def __post_init__(self):
        if not isinstance(self.crs, str) or not self.crs.strip():
            raise ValueError(f"`geo.crs` (={self.crs!r}) must be a non-empty CRS string")
        for name in ("origin_e", "origin_n", "amsl_offset_m"):
            object.__setattr__(self, name, _finite(name, getattr(self, name)))

    @classmethod
    def local(cls, lat: float, lon: float, at_km: tuple[float, float] = (0.0, 0.0),
              amsl_offset_m: float = 0.0) -> Geo:
        """A local azimuthal-equidistant frame centred on ``(lat, lon)`` (WGS84).

        Distances from the centre are true; +y points to true north at the centre.

        Args:
            lat, lon: the centre, degrees.
            at_km: the local point ``(x, y)`` km placed at the centre (e.g. the middle of
                the map, ``(100, 100)`` for Map 1).
            amsl_offset_m: AMSL altitude of ``z = 0``, m.

        Raises:
            ValueError: a latitude outside [-90, 90], a longitude outside [-180, 180], or
                a non-finite number.
        """
        lat, lon = _finite("lat", lat), _finite("lon", lon)
        if not -90.0 <= lat <= 90.0 or not -180.0 <= lon <= 180.0:
            raise ValueError(f"`(lat, lon)` (=({lat!r}, {lon!r})) must be in [-90, 90] x "
                             "[-180, 180] degrees")
        ax, ay = (_finite("at_km", float(v)) for v in at_km)
        crs = (f"+proj=aeqd +lat_0={lat!r} +lon_0={lon!r} +x_0=0 +y_0=0 +datum=WGS84 "
               "+units=m +no_defs +type=crs")
        return cls(crs, -1000.0 * ax, -1000.0 * ay, amsl_offset_m)

    @property
    def epsg(self) -> int | None:
        """The CRS's EPSG code, if it has one (needs pyproj)."""
        return _crs(self.crs).to_epsg()

    # -- local km <-> projected m (plain arithmetic) -------------------------------------
    def to_projected(self, x, y):
        """Local ``(x, y)`` km → projected ``(E, N)`` m (float64 NumPy arrays)."""
        x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
        return self.origin_e + 1000.0 * x, self.origin_n + 1000.0 * y

    def from_projected(self, e, n):
        """Projected ``(E, N)`` m → local ``(x, y)`` km (float64 NumPy arrays)."""
        e, n = np.asarray(e, np.float64), np.asarray(n, np.float64)
        return (e - self.origin_e) / 1000.0, (n - self.origin_n) / 1000.0

    # -- local km <-> WGS84 (pyproj) -----------------------------------------------------
    def to_latlon(self, x, y):
        """Local ``(x, y)`` km → WGS84 ``(lat, lon)`` degrees (needs pyproj).

        Raises:
            ImportError: without pyproj (the ``geo`` extra).
        """
        e, n = self.to_projected(x, y)
        lon, lat = _transformer(self.crs, WGS84).transform(e, n)
        return np.asarray(lat, np.float64), np.asarray(lon, np.float64)

    def from_latlon(self, lat, lon):
        """WGS84 ``(lat, lon)`` degrees → local ``(x, y)`` km (needs pyproj)."""
        e, n = _transformer(WGS84, self.crs).transform(np.asarray(lon, np.float64),
                                                       np.asarray(lat, np.float64))
        return self.from_projected(e, n)

    def amsl(self, z):
        """Local altitude ``z`` (m above the map datum) → m above mean sea level."""
        return np.asarray(z, np.float64) + self.amsl_offset_m


@functools.lru_cache(maxsize=32)
def _crs(crs: str):
    pyproj = require("pyproj")
    try:
        return pyproj.CRS.from_user_input(crs)
    except pyproj.exceptions.CRSError as e:
        raise ValueError(f"`geo.crs` (={crs!r}) is not a CRS pyproj understands: {e}") from None


@functools.lru_cache(maxsize=32)
def _transformer(src: str, dst: str):
    pyproj = require("pyproj")
    return pyproj.Transformer.from_crs(_crs(src), _crs(dst), always_xy=True)


def lonlat_transform(crs: str, where: str):
    """A function ``(x, y) -> (lon, lat)`` from ``crs`` to WGS84 degrees, or ``None`` when
    ``crs`` is WGS84 longitude/latitude already (needs pyproj).

    Positions are taken in ``x, y`` order whatever the axis order the CRS's definition
    states (``always_xy``): ``EPSG:4326`` positions are ``[lon, lat]``, as GeoJSON writes
    them and GDAL reads them.

    Args:
        crs: any CRS string pyproj accepts (``"EPSG:3857"``,
            ``"urn:ogc:def:crs:EPSG::3857"``, ``"urn:ogc:def:crs:OGC:1.3:CRS84"``).
        where: what to call its owner in an error message.

    Raises:
        ValueError: ``crs`` is not a CRS pyproj understands.
    """
    pyproj = require("pyproj")
    try:
        c = pyproj.CRS.from_user_input(crs)
    except pyproj.exceptions.CRSError:
        raise ValueError(f"{where}: {crs!r} is not a CRS pyproj understands") from None
    if c.equals(_crs("OGC:CRS84"), ignore_axis_order=True):
        return None
    tf = pyproj.Transformer.from_crs(c, _crs(WGS84), always_xy=True)

    def to_lonlat(x, y):
        lon, lat = tf.transform(np.asarray(x, np.float64), np.asarray(y, np.float64))
        return np.asarray(lon, np.float64), np.asarray(lat, np.float64)

    return to_lonlat


def check_projected(crs: str, where: str) -> None:
    """Raises ``ValueError`` unless ``crs`` is projected with metre east/north axes."""
    c = _crs(crs)
    if not c.is_projected:
        raise ValueError(f"{where}: CRS {c.name!r} is not projected (degrees); reproject it "
                         "to a projected CRS in metres first (e.g. UTM: gdalwarp -t_srs "
                         "EPSG:326xx)")
    axes = c.axis_info[:2]
    units = {a.unit_name for a in axes}
    dirs = [a.direction.lower() for a in axes]
    if any(abs(a.unit_conversion_factor - 1.0) > 1e-12 for a in axes):
        raise ValueError(f"{where}: CRS {c.name!r} has axis units {sorted(units)}, "
                         "not metres")
    if sorted(dirs) != ["east", "north"]:
        raise ValueError(f"{where}: CRS {c.name!r} has axes {dirs}, not east/north")
