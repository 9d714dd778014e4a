"""A validated, JSON-serialisable description of one planning problem (docs/model.md §2 and §8).

A :class:`Scenario` is plain frozen Python data (hashable, never traced): the map box,
start and target, the terrain *spec* (how to build or load the height map), the ground
threats, the helicopter's parameters, the cost constants and the threat-motion
parameters of Table 3. Everything is checked when the object is built, with an error
that names the field and shows the bad value; building one does no I/O, so a DEM file is
read, and checked against the bounds, when its heights are first asked for
(:meth:`Scenario.heights`, cached), and S and T are checked then to be at or above the
ground under them (an end point under the terrain is an impossible problem). (Only
:meth:`TerrainSpec.from_file` reads a little: a ``.tif``'s header and tags, to tell a
GeoTIFF, which it georeferences as :meth:`TerrainSpec.from_geotiff` does.)
:meth:`Scenario.to_json` and :meth:`Scenario.from_json` round-trip exactly (no pickle,
no eval).

Messages name the field by its path in the JSON form: built by :meth:`Scenario.from_dict`,
a bad threat radius reads `` `threats[1].radius_km` (=-0.1) must be > 0 ``, a missing
field ``scenario: missing required field(s) `bounds` ``; built directly in Python, the
same rule names the bare field (`` `radius_km` (=-0.1) must be > 0 ``).

Units (docs/model.md §1): x, y in km; z in m; speeds in km/h; angles in degrees at this boundary.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import functools
import json
import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from uah_jax import terrain as _terrain
from uah_jax._io import atomic_write, to_jsonable
from uah_jax.georef import Geo
from uah_jax.rings import check_multipolygon

__all__ = [
    "THREAT_KINDS", "Threat", "UAHParams", "CostParams", "MotionParams", "MotionTable",
    "TerrainSpec", "Scenario", "NoFlyZone", "Geo",
]

#: Threat types, in the order used for integer codes inside arrays (0, 1, 2).
THREAT_KINDS = ("radar", "missile", "gun")


#: Where the value being built sits in the scenario's JSON form (``"threats[1]"``), set
#: by :meth:`Scenario.from_dict` while it builds a nested value, so that the checks below
#: name the field by its full path. Empty for a value built directly in Python.
_PATH: contextvars.ContextVar[str] = contextvars.ContextVar("uah_jax_scenario_path",
                                                            default="")


@contextlib.contextmanager
def _at(path: str):
    token = _PATH.set(path)
    try:
        yield
    finally:
        _PATH.reset(token)


def _q(name: str) -> str:
    """``name`` prefixed with the path of the value being built (unless it has it)."""
    path = _PATH.get()
    return name if not path or name.startswith(path) else f"{path}.{name}"


def _check_finite(name: str, value) -> None:
    vals = value if isinstance(value, (tuple, list)) else (value,)
    for v in vals:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            what = "numbers" if vals is value else "a number"
            raise TypeError(f"`{_q(name)}` (={value!r}) must be {what}")
        if not math.isfinite(v):
            raise ValueError(f"`{_q(name)}` (={value!r}) must be finite (no NaN or inf)")


def _check(cond: bool, name: str, value, rule: str) -> None:
    if not cond:
        raise ValueError(f"`{_q(name)}` (={value!r}) {rule}")


def _floats(value, n: int, name: str) -> tuple[float, ...]:
    bad = TypeError(f"`{_q(name)}` (={value!r}) must be a sequence of {n} numbers")
    if isinstance(value, (str, bytes)):
        raise bad
    try:
        if any(isinstance(v, (str, bytes)) for v in value):
            raise bad
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise bad from None
    if len(out) != n:
        raise ValueError(f"`{name}` (={value!r}) must have {n} entries, got {len(out)}")
    _check_finite(name, out)
    return out


@dataclass(frozen=True)
class Threat:
    """One ground threat.

    Attributes:
        kind: ``"radar"``, ``"missile"`` or ``"gun"`` (cost eqs. 25, 26, 27).
        x, y: initial position, km. Its altitude is the terrain height there.
        heading_deg: initial heading, degrees counter-clockwise from +x; a multiple of
            45 (the motion model's 8 compass directions, docs/model.md §3.1).
        speed_kmh: initial speed, km/h; ``None`` means the type's mean speed (Table 3).
        intention: 1 (towards a destination) or 2 (evading), Table 1.
        radius_km: maximum action distance R_max, km (Table 2).
        name: a label (e.g. the GeoJSON feature's ``name`` or ``id``), carried into
            exported files; ``""`` (the default) is left out of :meth:`Scenario.to_dict`,
            so the JSON of a scenario without names is what it was before names existed.
    """

    kind: str
    x: float
    y: float
    heading_deg: float = 0.0
    speed_kmh: float | None = None
    intention: int = 1
    radius_km: float = 30.0
    name: str = ""

    def __post_init__(self):
        _check(isinstance(self.name, str), "name", self.name, "must be a string")
        _check(self.kind in THREAT_KINDS, "kind", self.kind, f"must be one of {THREAT_KINDS}")
        _check_finite("x", self.x)
        _check_finite("y", self.y)
        _check_finite("heading_deg", self.heading_deg)
        _check(float(self.heading_deg) % 45.0 == 0.0, "heading_deg", self.heading_deg,
               "must be a multiple of 45 (8 compass directions)")
        if self.speed_kmh is not None:
            _check_finite("speed_kmh", self.speed_kmh)
            _check(self.speed_kmh >= 0, "speed_kmh", self.speed_kmh, "must be >= 0")
        _check(self.intention in (1, 2) and not isinstance(self.intention, bool), "intention",
               self.intention, "must be 1 or 2")
        _check_finite("radius_km", self.radius_km)
        _check(self.radius_km > 0, "radius_km", self.radius_km, "must be > 0")

    @property
    def code(self) -> int:
        """Integer type code: index into :data:`THREAT_KINDS`."""
        return THREAT_KINDS.index(self.kind)


@dataclass(frozen=True)
class NoFlyZone:
    """A static no-fly area: a polygon or multipolygon in the local frame.

    The cost treats it as a threat whose nearest position is the nearest point of the
    area (:mod:`uah_jax.threats.polygons`): its distance d_b is the exact distance to the
    polygon (0 inside), its R_max is ``margin_km`` and its cost type ``kind``.

    Attributes:
        polygons: a tuple of polygons (one for a GeoJSON ``Polygon``, several for a
            ``MultiPolygon``); each a tuple of closed rings of ``(x, y)`` km, the
            exterior first, then holes. Validated: closed rings, no self-intersection,
            holes inside their exterior, polygons disjoint.
        name: a label (e.g. the GeoJSON feature's ``name``).
        kind: cost type, ``"gun"`` (default: eq. 27, whose inside cost grows as the
            boundary nears), ``"radar"`` or ``"missile"``.
        margin_km: R_max, km: a path is *clear* of the zone when every point of its
            flown segments stays more than this from the polygon; ``None`` = one terrain cell
            (``Scenario.cell_km``). Keep it >= the cost's ``d_min_km`` (half a cell by
            default), or the inside branch of the cost never fires.
    """

    polygons: tuple
    name: str = ""
    kind: str = "gun"
    margin_km: float | None = None

    def __post_init__(self):
        path = _PATH.get()  # "zones[2]" inside Scenario.from_dict
        _check(isinstance(self.name, str), "name" if path else "zone.name", self.name,
               "must be a string")
        label = f" ({self.name!r})" if self.name else ""
        where = f"{path}{label}" if path else (f"zone {self.name!r}" if self.name else "zone")
        field = (lambda f: f) if path else (lambda f: f"{where}.{f}")
        _check(self.kind in THREAT_KINDS, field("kind"), self.kind,
               f"must be one of {THREAT_KINDS}")
        if self.margin_km is not None:
            _check_finite(field("margin_km"), self.margin_km)
            _check(self.margin_km > 0, field("margin_km"), self.margin_km, "must be > 0")
        object.__setattr__(self, "polygons", check_multipolygon(self.polygons, where))

    @property
    def code(self) -> int:
        """Integer cost-type code: index into :data:`THREAT_KINDS`."""
        return THREAT_KINDS.index(self.kind)

    @property
    def vertices(self) -> np.ndarray:
        """Every ring point of the zone, ``[N, 2]`` km."""
        return np.asarray([p for poly in self.polygons for ring in poly for p in ring])


@dataclass(frozen=True)
class UAHParams:
    """The helicopter (docs/model.md §8.3 defaults where the paper is silent).

    Attributes:
        speed_kmh: constant cruise speed v, km/h (eq. 32 uses it in m/s).
        n_max: maximum lateral overload, in g (eq. 32).
        max_pitch_deg: maximum pitch angle, degrees (eqs. 33–35).
        max_turn_deg: cap on the yaw limit phi_max, degrees (extension); ``None`` uses
            eq. 32 uncapped, as printed.
        h_safe: minimal safe height above the terrain H_safe, m (eqs. 29, 37).
        h_con: concealment height threshold H_con, m (eq. 29).
    """

    speed_kmh: float = 200.0
    n_max: float = 2.0
    max_pitch_deg: float = 30.0
    max_turn_deg: float | None = 60.0
    h_safe: float = 30.0
    h_con: float = 50.0

    def __post_init__(self):
        for f in ("speed_kmh", "n_max", "max_pitch_deg", "h_safe", "h_con"):
            _check_finite(f, getattr(self, f))
        _check(self.speed_kmh > 0, "speed_kmh", self.speed_kmh, "must be > 0")
        _check(self.n_max > 0, "n_max", self.n_max, "must be > 0")
        _check(0 < self.max_pitch_deg < 90, "max_pitch_deg", self.max_pitch_deg,
               "must be in (0, 90)")
        if self.max_turn_deg is not None:
            _check_finite("max_turn_deg", self.max_turn_deg)
            _check(0 < self.max_turn_deg <= 180, "max_turn_deg", self.max_turn_deg,
                   "must be in (0, 180] or None")
        _check(self.h_safe >= 0, "h_safe", self.h_safe, "must be >= 0")
        _check(self.h_con >= 0, "h_con", self.h_con, "must be >= 0")


@dataclass(frozen=True)
class CostParams:
    """Constants of the cost J = w1 f1 + w2 f2 + w3 f3 + g1 + g2 + g3 (eq. 19).

    Attributes:
        w1, w2, w3: weights of length (km), threat and altitude (m) terms.
        cv_radar, cv_missile, cv_gun: basic threat parameters cv (eqs. 25–27).
        kappa1, kappa2, rcs: radar constants (eq. 25).
        lambda_yaw, lambda_pitch, lambda_collision: penalty per violation (eqs. 31, 34, 37).
        d_min_km: lower clamp of threat distances, km; ``None`` = half a terrain cell.
    """

    w1: float = 10.0
    w2: float = 1.0
    w3: float = 1.0
    cv_radar: float = 1000.0
    cv_missile: float = 1000.0
    cv_gun: float = 1000.0
    kappa1: float = 0.01
    kappa2: float = 1.0
    rcs: float = 1.0
    lambda_yaw: float = 1e4
    lambda_pitch: float = 1e4
    lambda_collision: float = 1e4
    d_min_km: float | None = None

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is None and f.name == "d_min_km":
                continue
            _check_finite(f.name, v)
            if f.name.startswith(("w", "lambda", "kappa1")):
                _check(v >= 0, f.name, v, "must be >= 0")
            else:
                _check(v > 0, f.name, v, "must be > 0")


@dataclass(frozen=True)
class MotionParams:
    """Motion-model parameters of one threat type (Table 3; docs/model.md §3.2 and §8.4).

    Attributes:
        c1, c2: intention impact factors Pi_i for intentions 1 and 2 (Table 1, eq. 4).
        tau1, tau2: speed impact factors Pi_v at/above and below the mean speed (eqs. 6–8).
        zeta: terrain impact factor (eqs. 10, 11).
        max_slope_deg: maximum climbing angle, degrees.
        mean_speed_kmh: average speed v̄, km/h.
    """

    c1: float
    c2: float
    tau1: float
    tau2: float
    zeta: float
    max_slope_deg: float
    mean_speed_kmh: float

    def __post_init__(self):
        for f in ("c1", "c2", "tau1", "tau2", "zeta"):
            v = getattr(self, f)
            _check_finite(f, v)
            _check(0 < v < 1, f, v, "must be in (0, 1) (eqs. 4, 9)")
        _check_finite("max_slope_deg", self.max_slope_deg)
        _check(0 < self.max_slope_deg <= 90, "max_slope_deg", self.max_slope_deg,
               "must be in (0, 90]")
        _check_finite("mean_speed_kmh", self.mean_speed_kmh)
        _check(self.mean_speed_kmh > 0, "mean_speed_kmh", self.mean_speed_kmh, "must be > 0")


@dataclass(frozen=True)
class MotionTable:
    """Per-type motion parameters; defaults are Table 3 of the paper."""

    radar: MotionParams = MotionParams(0.7, 0.5, 0.8, 0.45, 0.8, 30.0, 25.0)
    missile: MotionParams = MotionParams(0.65, 0.45, 0.7, 0.4, 0.7, 40.0, 30.0)
    gun: MotionParams = MotionParams(0.6, 0.4, 0.6, 0.35, 0.6, 50.0, 35.0)

    def __getitem__(self, kind: str) -> MotionParams:
        if kind not in THREAT_KINDS:
            raise KeyError(f"unknown threat kind {kind!r}; expected one of {THREAT_KINDS}")
        return getattr(self, kind)


@dataclass(frozen=True)
class TerrainSpec:
    """How to obtain the height map: generated, or loaded from a DEM file.

    Attributes:
        kind: ``"generated"`` or ``"file"``.
        style: generator style (``"map1"``, ``"map2"``, ``"flat"``), for ``generated``.
        seed: generator seed, for ``generated``.
        path: DEM path (``.npy``, ``.png``, ``.tif``), for ``file``; held absolute.
            A plain (not georeferenced) file is read as stored: row 0 of the array or
            image — the *top* row of a PNG or TIFF as a viewer shows it — is y_min (the
            south edge), column 0 is x_min (:func:`uah_jax.terrain.load_heights`).
        z_scale, z_offset: heights = value * z_scale + z_offset (m), for ``file``.
        flip_y: reverse the file's rows, for ``file``: a north-up image (its top row the
            northern edge, as maps and most DEMs are stored) needs ``True``, so that +y
            is north. Never for a GeoTIFF, whose transform says where north is.
        geo: the :class:`~uah_jax.geo.Geo` reference of the local frame (CRS, origin,
            AMSL offset), or ``None``; set by :meth:`from_geotiff`, or given for a
            generated terrain (``Geo.local(lat, lon)``) so that plans can be exported.
        georeferenced: read the file as a GeoTIFF with its tags
            (:func:`uah_jax.geo.read_geotiff`): rows and columns turned so that +x is
            east and +y north, nodata filled by ``nodata``; set by :meth:`from_geotiff`.
        nodata: ``"nearest"`` or ``"error"``, for ``georeferenced`` files.
    """

    kind: str = "generated"
    style: str = "map1"
    seed: int = 0
    path: str | None = None
    z_scale: float = 1.0
    z_offset: float = 0.0
    flip_y: bool = False
    geo: Geo | None = None
    georeferenced: bool = False
    nodata: str = "nearest"

    def __post_init__(self):
        _check(self.kind in ("generated", "file"), "terrain.kind", self.kind,
               "must be 'generated' or 'file'")
        if isinstance(self.geo, dict):
            try:
                geo = Geo(**_fields_of(Geo, self.geo, "terrain.geo"))
            except ValueError as e:  # Geo names its fields `geo.<field>`
                raise ValueError(str(e).replace("`geo.", "`terrain.geo.", 1)) from None
            object.__setattr__(self, "geo", geo)
        _check(self.geo is None or isinstance(self.geo, Geo), "terrain.geo", self.geo,
               "must be a Geo or None")
        _check(self.nodata in ("nearest", "error"), "terrain.nodata", self.nodata,
               "must be 'nearest' or 'error'")
        if self.georeferenced:
            _check(self.kind == "file", "terrain.georeferenced", self.georeferenced,
                   "needs kind 'file' (a GeoTIFF)")
            _check(not self.flip_y, "terrain.flip_y", self.flip_y,
                   "must be False for a georeferenced GeoTIFF (its transform orients it)")
        if self.kind == "generated":
            _check(self.style in _terrain.TERRAIN_STYLES, "terrain.style", self.style,
                   f"must be one of {sorted(_terrain.TERRAIN_STYLES)}")
            _check(isinstance(self.seed, int) and not isinstance(self.seed, bool),
                   "terrain.seed", self.seed, "must be an integer")
        else:
            _check(isinstance(self.path, str) and len(self.path) > 0, "terrain.path", self.path,
                   "must be a file path for kind 'file'")
            object.__setattr__(self, "path", os.path.abspath(self.path))
        _check_finite("terrain.z_scale", self.z_scale)
        _check_finite("terrain.z_offset", self.z_offset)

    @classmethod
    def from_file(cls, path, z_scale: float = 1.0, z_offset: float = 0.0,
                  flip_y: bool = False) -> TerrainSpec:
        """A DEM file: a GeoTIFF with its georeference, or a plain height array / image.

        A ``.tif``/``.tiff`` that carries GeoTIFF georeferencing (a
        ``ModelTransformationTag``, or ``ModelTiepointTag`` + ``ModelPixelScaleTag``)
        gives exactly :meth:`from_geotiff` ``(path, z_scale, z_offset)``: its transform
        turns the grid so that +x is east and +y north, and its CRS becomes the
        scenario's :class:`~uah_jax.geo.Geo` (so plans on it can be exported). To tell,
        the file's header and tags are read now (:func:`uah_jax.geotiff.inspect_tiff`,
        no optional dependency; a bad TIFF is refused here with one line naming it).

        Any other file (``.npy``, ``.png``, a TIFF without georeferencing, or a file
        that does not exist yet) is a plain height map read on first use as stored: row
        0 is y_min (south), so a north-up image needs ``flip_y=True``
        (:func:`uah_jax.terrain.load_heights`). A ``.tif`` that turns out to be a GeoTIFF
        by then is refused when it is read (:meth:`Scenario.heights`).

        Args:
            path: the DEM file.
            z_scale, z_offset: height = value * z_scale + z_offset (m).
            flip_y: reverse a plain file's rows (north-up images).

        Raises:
            ValueError: ``flip_y=True`` for a GeoTIFF (its transform orients it; the
                message names :meth:`from_geotiff`); a ``.tif`` that is not a TIFF, is
                truncated or cannot be decoded; the errors of :meth:`from_geotiff`.
            ImportError: a GeoTIFF without the ``geo`` extra.
        """
        p = os.fspath(path)
        if os.path.splitext(p)[1].lower() in _TIFF_SUFFIXES and os.path.exists(p):
            from uah_jax.geotiff import inspect_tiff

            if inspect_tiff(p).georeferenced:
                if flip_y:
                    raise ValueError(
                        f"`flip_y` (=True) is refused for {p!r}: it is a GeoTIFF, whose "
                        "transform says where north is (TerrainSpec.from_file reads it as "
                        "TerrainSpec.from_geotiff does, +x east, +y north); drop flip_y")
                return cls.from_geotiff(p, z_scale, z_offset)
        return cls(kind="file", path=p, z_scale=z_scale, z_offset=z_offset,
                   flip_y=flip_y, style="map1", seed=0)

    def replace(self, **changes) -> TerrainSpec:
        """A copy with some fields changed (validated again), e.g. a generated terrain
        placed on the globe: ``scenario.terrain.replace(geo=Geo.local(lat, lon))``."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_geotiff(cls, path, z_scale: float = 1.0, z_offset: float = 0.0,
                     nodata: str = "nearest", crs: str | None = None) -> TerrainSpec:
        """A GeoTIFF DEM with its georeferencing (needs the ``geo`` extra).

        The transform, CRS and nodata value come from the file's tags
        (:func:`uah_jax.geo.read_geotiff`); the grid is turned east/north; nodata nodes
        get the nearest valid height (``nodata="nearest"``, with a warning when the
        terrain is loaded) or are refused (``"error"``). The local frame puts the DEM's
        south-west node at ``(0, 0)`` km, so a scenario on it has bounds starting at
        ``x_min = y_min = 0`` and ``cell_km`` equal to the pixel size
        (:meth:`uah_jax.geo.GeoRaster.bounds`). Heights are ``value * z_scale +
        z_offset``; the file's values are taken as m above mean sea level, so
        ``geo.amsl_offset_m = -z_offset``.

        Args:
            path: the ``.tif``/``.tiff`` file.
            z_scale, z_offset: height = value * z_scale + z_offset (m).
            nodata: ``"nearest"`` or ``"error"``.
            crs: override of the file's CRS (e.g. ``"EPSG:28348"``).

        Raises:
            ValueError, FileNotFoundError: see :func:`uah_jax.geo.read_geotiff`.
            ImportError: without the ``geo`` extra.
        """
        import warnings

        from uah_jax.geotiff import read_geotiff

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the nodata warning comes when it is loaded
            r = read_geotiff(path, nodata=nodata, crs=crs)
        geo = dataclasses.replace(r.geo, amsl_offset_m=0.0 - float(z_offset) + 0.0)
        return cls(kind="file", path=os.fspath(path), z_scale=z_scale, z_offset=z_offset,
                   style="map1", seed=0, geo=geo, georeferenced=True, nodata=nodata)


_TIFF_SUFFIXES = (".tif", ".tiff")


@functools.lru_cache(maxsize=16)
def _heights(spec: TerrainSpec, shape: tuple[int, int], extent: tuple[float, float]):
    if spec.kind == "generated":
        h = _terrain.generate(spec.style, spec.seed, shape, extent)
    elif spec.georeferenced:
        r = _geotiff(spec)
        h = (r.heights * float(spec.z_scale) + float(spec.z_offset)).astype(np.float32)
    elif (os.path.splitext(spec.path)[1].lower() in _TIFF_SUFFIXES
          and os.path.exists(spec.path)):
        h = _plain_tiff(spec)
    else:
        h = _terrain.load_heights(spec.path, spec.z_scale, spec.z_offset, spec.flip_y)
    h.setflags(write=False)
    return h


def _plain_tiff(spec: TerrainSpec) -> np.ndarray:
    """A TIFF read as a plain image, once checked to be a whole TIFF that is not a
    GeoTIFF (a GeoTIFF read so would lose its georeference, and a north-up one would be
    mirrored north-south)."""
    from uah_jax.geotiff import inspect_tiff, undecodable_error

    info = inspect_tiff(spec.path)
    if info.georeferenced:
        raise ValueError(
            f"`terrain.path` ({spec.path!r}) is a GeoTIFF, but the terrain is not marked "
            "`georeferenced`: read as a plain image its rows would not be turned north "
            "and its georeference would be lost; build the terrain with "
            "TerrainSpec.from_geotiff (or TerrainSpec.from_file, which does so for a "
            'GeoTIFF), or set "georeferenced": true in the scenario\'s terrain')
    try:
        return _terrain.load_heights(spec.path, spec.z_scale, spec.z_offset, spec.flip_y)
    except FileNotFoundError:
        raise
    except OSError as e:  # Pillow: a codec it lacks, or damaged compressed data
        raise undecodable_error(spec.path, info.compression, e, "Pillow") from None


#: Rounding slack (m) of the under-the-terrain check: the cost samples the terrain in
#: float32, so a point placed exactly on the ground may read a hair under it.
_GROUND_TOL_M = 1e-3


def _check_above_ground(name: str, point, heights, cell_km, x_min, y_min, h_safe) -> None:
    """Raises ``ValueError`` when ``point`` (x km, y km, z m) is under the terrain."""
    ground = float(_terrain.ground_height(heights, point[0], point[1], x_min=x_min,
                                          y_min=y_min, cell_km=cell_km))
    z = float(point[2])
    if z < ground - _GROUND_TOL_M:
        raise ValueError(
            f"`{name}` (={tuple(point)!r}) is {ground - z:.1f} m under the terrain: its "
            f"altitude {z:.1f} m, the ground there {ground:.1f} m (raise it to at least the "
            f"ground + H_safe = {ground + h_safe:.1f} m)")


def _geotiff(spec: TerrainSpec):
    from uah_jax.geotiff import read_geotiff_cached

    return read_geotiff_cached(spec.path, spec.nodata, None if spec.geo is None else spec.geo.crs)


@dataclass(frozen=True)
class Scenario:
    """One planning problem. Built with validation; see module docstring for units.

    Attributes:
        name: a label.
        bounds: ``(x_min, x_max, y_min, y_max, z_min, z_max)``: x, y in km, z in m (eq. 20).
        start: S = ``(x, y, z)`` (km, km, m).
        target: T = ``(x, y, z)``, at another ``(x, y)`` than S (the waypoint planes are
            perpendicular to S→T, eq. 1).
        cell_km: terrain node spacing, km; a generated terrain has
            ``(x_max - x_min) / cell_km + 1`` columns (must be an integer count), a DEM
            file must have exactly the columns and rows the bounds imply.
        terrain: a :class:`TerrainSpec`.
        threats: a tuple of :class:`Threat`.
        uah: :class:`UAHParams`.
        cost: :class:`CostParams`.
        motion: :class:`MotionTable` (Table 3 by default).
        zones: a tuple of :class:`NoFlyZone` (static no-fly areas), every vertex inside
            the map. The cost sees them through
            :func:`uah_jax.threats.scenario_field`.
    """

    name: str
    bounds: tuple[float, float, float, float, float, float]
    start: tuple[float, float, float]
    target: tuple[float, float, float]
    cell_km: float = 1.0
    terrain: TerrainSpec = TerrainSpec()
    threats: tuple[Threat, ...] = ()
    uah: UAHParams = UAHParams()
    cost: CostParams = CostParams()
    motion: MotionTable = MotionTable()
    zones: tuple[NoFlyZone, ...] = ()

    def __post_init__(self):
        _check(isinstance(self.name, str), "name", self.name, "must be a string")
        b = _floats(self.bounds, 6, "bounds")
        object.__setattr__(self, "bounds", b)
        x0, x1, y0, y1, z0, z1 = b
        _check(x0 < x1 and y0 < y1 and z0 < z1, "bounds", b,
               "must satisfy x_min < x_max, y_min < y_max, z_min < z_max")
        _check_finite("cell_km", self.cell_km)
        _check(self.cell_km > 0, "cell_km", self.cell_km, "must be > 0")
        for nm in ("start", "target"):
            p = _floats(getattr(self, nm), 3, nm)
            object.__setattr__(self, nm, p)
            inside = x0 <= p[0] <= x1 and y0 <= p[1] <= y1 and z0 <= p[2] <= z1
            _check(inside, nm, p, f"lies outside the map box x in [{x0}, {x1}], "
                   f"y in [{y0}, {y1}], z in [{z0}, {z1}]")
        _check(self.start[:2] != self.target[:2], "target", self.target,
               "must differ from `start` in (x, y) (the waypoint planes are perpendicular "
               "to the S→T line, eq. 1)")
        threats = tuple(self.threats)
        object.__setattr__(self, "threats", threats)
        for i, t in enumerate(threats):
            if not isinstance(t, Threat):
                raise TypeError(f"`threats[{i}]` (={t!r}) must be a Threat")
            _check(x0 <= t.x <= x1 and y0 <= t.y <= y1, f"threats[{i}]", (t.x, t.y),
                   f"lies outside the map x in [{x0}, {x1}], y in [{y0}, {y1}]")
        for nm, typ in (("terrain", TerrainSpec), ("uah", UAHParams), ("cost", CostParams),
                        ("motion", MotionTable)):
            if not isinstance(getattr(self, nm), typ):
                raise TypeError(f"`{nm}` (={getattr(self, nm)!r}) must be a {typ.__name__}")
        zones = tuple(self.zones)
        object.__setattr__(self, "zones", zones)
        for i, z in enumerate(zones):
            if not isinstance(z, NoFlyZone):
                raise TypeError(f"`zones[{i}]` (={z!r}) must be a NoFlyZone")
            v = z.vertices
            out = (v[:, 0] < x0) | (v[:, 0] > x1) | (v[:, 1] < y0) | (v[:, 1] > y1)
            if np.any(out):
                where = f"zones[{i}]" + (f" ({z.name!r})" if z.name else "")
                _check(False, where, tuple(float(c) for c in v[np.argmax(out)]),
                       f"has a vertex outside the map x in [{x0}, {x1}], y in [{y0}, {y1}]")
        _ = self.grid_shape  # cell_km must divide the map into whole cells
        if self.terrain.georeferenced:
            _check(x0 == 0.0 and y0 == 0.0, "bounds", b,
                   "must start at x_min = y_min = 0 for a GeoTIFF terrain (its south-west "
                   "node is the local origin)")
        # A DEM file is read, and checked against the bounds, on first use (heights()):
        # building a value does no I/O.

    # -- derived -------------------------------------------------------------------------
    @property
    def extent(self) -> tuple[float, float]:
        """``(x extent, y extent)`` of the map, km."""
        x0, x1, y0, y1, _, _ = self.bounds
        return (x1 - x0, y1 - y0)

    @property
    def grid_shape(self) -> tuple[int, int]:
        """``(H, W)`` terrain nodes implied by the bounds and ``cell_km``."""
        wx, wy = self.extent
        nx, ny = wx / self.cell_km, wy / self.cell_km
        for nm, n in (("x", nx), ("y", ny)):
            _check(abs(n - round(n)) < 1e-6 and round(n) >= 1, "cell_km", self.cell_km,
                   f"must divide the map's {nm} extent ({wx if nm == 'x' else wy} km) "
                   "into a whole number of cells")
        return (int(round(ny)) + 1, int(round(nx)) + 1)

    def heights(self, *, check: bool = True) -> np.ndarray:
        """The terrain heights ``[H, W]`` (m) as a read-only NumPy array.

        A DEM file is read on the first call (cached for the process, per terrain spec
        and grid) and checked then against the scenario: its shape must be the grid the
        bounds and ``cell_km`` imply, a GeoTIFF's pixel size must be ``cell_km``.

        The first call also checks that S and T are at or above the ground under them
        (the bilinear surface of :meth:`uah_jax.Terrain.height`): a point under the
        terrain is an impossible problem (the collision penalty, eq. 37, cannot be
        cleared at a fixed end point). A point between the ground and ground + H_safe
        is accepted (a start on a helipad; the presets lift S and T to H_safe).
        ``check=False`` reads the heights without that check (to place S and T on the
        terrain, as the presets do); the DEM's fit is checked either way.

        Raises:
            ValueError: a DEM that does not fit the scenario (the message names the
                field), an unreadable one (:func:`uah_jax.terrain.load_heights`,
                :func:`uah_jax.geo.read_geotiff`; a bad TIFF in one line,
                :func:`uah_jax.geotiff.inspect_tiff`), a GeoTIFF whose terrain is not
                marked ``georeferenced`` (read as a plain image it would lose its
                georeference), or ``start``/``target`` under the terrain (the message
                gives its altitude and the ground's).
                FileNotFoundError: a missing DEM.
        """
        spec, shape = self.terrain, self.grid_shape
        if spec.georeferenced:
            r = _geotiff(spec)
            _check(abs(r.cell_km - self.cell_km) <= 1e-9 * r.cell_km, "cell_km", self.cell_km,
                   f"must equal the GeoTIFF's pixel size ({r.cell_km} km)")
        h = _heights(spec, shape, self.extent)
        if not self.__dict__.get("_ground_checked", False):
            if spec.kind == "file":
                _check(tuple(h.shape) == shape, "terrain", spec.path,
                       f"has shape {tuple(h.shape)} (rows, cols), but the bounds and "
                       f"`cell_km`={self.cell_km} imply {shape}")
            if not check:
                return h
            for nm in ("start", "target"):
                _check_above_ground(nm, getattr(self, nm), h, self.cell_km, self.bounds[0],
                                    self.bounds[2], self.uah.h_safe)
            # Checked once per scenario object: the flag is not a field, so equality,
            # hashing and the JSON form are unchanged.
            object.__setattr__(self, "_ground_checked", True)
        return h

    def terrain_model(self, *, check: bool = True) -> _terrain.Terrain:
        """The :class:`~uah_jax.Terrain` pytree of this scenario (``check`` as in
        :meth:`heights`)."""
        return _terrain.Terrain.from_array(self.heights(check=check), self.cell_km,
                                           self.bounds[0], self.bounds[2])

    @property
    def geo(self) -> Geo | None:
        """The geographic reference of the local frame (``terrain.geo``), or ``None``."""
        return self.terrain.geo

    def zone_margin_km(self, zone: NoFlyZone) -> float:
        """R_max of a no-fly zone: its ``margin_km``, or one terrain cell."""
        return float(self.cell_km if zone.margin_km is None else zone.margin_km)

    def replace(self, **changes) -> Scenario:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    # -- JSON ----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The scenario as plain JSON values (what :meth:`to_json` writes).

        A threat's empty ``name`` is left out, so a scenario without names writes the
        JSON (and hashes) it wrote before :attr:`Threat.name` existed.
        """
        d = to_jsonable(self)
        for t in d["threats"]:
            if t.get("name") == "":
                del t["name"]
        return d

    def to_json(self, path) -> None:
        """Writes the scenario as JSON (floats written with ``repr``: exact round trip),
        atomically (:func:`uah_jax._io.atomic_write`)."""
        atomic_write(path, json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def from_dict(cls, data: dict, base_dir: str | None = None) -> Scenario:
        """Builds from a dict as written by :meth:`to_dict`; unknown keys are errors.

        A relative DEM path is resolved against ``base_dir`` (the JSON file's folder).
        Every error names the field by its path (`` `threats[1].radius_km` ``,
        `` `motion.gun.c1` ``, ``scenario: missing required field(s) `bounds` ``).

        Raises:
            ValueError: a missing, unknown or invalid field (named). A value of the wrong
                type, a ``TypeError`` when built in Python, is a ``ValueError`` here: in
                a JSON file it is a bad value like any other.
        """
        try:
            return cls._from_dict(data, base_dir)
        except TypeError as e:
            raise ValueError(str(e)) from None

    @classmethod
    def _from_dict(cls, data: dict, base_dir: str | None) -> Scenario:
        kw = _fields_of(cls, data, "scenario")
        with _at("terrain"):
            terrain = _fields_of(TerrainSpec, data.get("terrain", {}), "terrain")
            path = terrain.get("path")
            if isinstance(path, str) and path and base_dir and not os.path.isabs(path):
                terrain["path"] = os.path.join(base_dir, path)
            kw["terrain"] = TerrainSpec(**terrain)
        kw["threats"] = tuple(_build(Threat, t, f"threats[{i}]")
                              for i, t in enumerate(_list(data, "threats")))
        kw["uah"] = _build(UAHParams, data.get("uah", {}), "uah")
        kw["cost"] = _build(CostParams, data.get("cost", {}), "cost")
        motion = _fields_of(MotionTable, data.get("motion", {}), "motion")
        kw["motion"] = MotionTable(**{k: _build(MotionParams, v, f"motion.{k}")
                                      for k, v in motion.items()})
        kw["zones"] = tuple(_build(NoFlyZone, z, f"zones[{i}]")
                            for i, z in enumerate(_list(data, "zones")))
        return cls(**kw)

    @classmethod
    def from_json(cls, path) -> Scenario:
        """Reads a scenario written by :meth:`to_json` (or by hand), validating it."""
        with open(path, encoding="utf-8") as fh:
            try:
                data = json.load(fh)
            except json.JSONDecodeError as e:
                raise ValueError(f"scenario file {os.fspath(path)!r} is not valid JSON: {e}") from e
        if not isinstance(data, dict):
            raise ValueError(f"scenario file {os.fspath(path)!r} must hold a JSON object")
        return cls.from_dict(data, base_dir=os.path.dirname(os.path.abspath(path)))


_NESTED = ("terrain", "threats", "uah", "cost", "motion", "zones")


def _fields_of(cls, data, where: str) -> dict:
    """``data``'s fields for ``cls``, checked: a JSON object, no unknown key, every
    required field there (messages name ``where``, the path in the JSON form)."""
    if not isinstance(data, dict):
        raise ValueError(f"`{where}` (={data!r}) must be a JSON object")
    fields = dataclasses.fields(cls)
    names = {f.name for f in fields}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"`{where}` has unknown field(s) {unknown}; known: {sorted(names)}")
    missing = [f.name for f in fields if f.name not in data
               and f.default is dataclasses.MISSING
               and f.default_factory is dataclasses.MISSING]
    if missing:
        label = where if where == "scenario" else f"`{where}`"
        raise ValueError(f"{label}: missing required field(s) "
                         f"{', '.join(f'`{m}`' for m in missing)}")
    if cls is Scenario:
        return {k: v for k, v in data.items() if k not in _NESTED}
    return dict(data)


def _build(cls, data, where: str):
    """``cls`` built from the JSON object ``data``, its errors naming ``where``."""
    kw = _fields_of(cls, data, where)
    with _at(where):
        return cls(**kw)


def _list(data: dict, key: str) -> list:
    value = data.get(key, [])
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"`{key}` (={value!r}) must be a list of JSON objects")
    return list(value)


