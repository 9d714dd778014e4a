"""Georeferenced terrain from a GeoTIFF: heights, orientation, CRS and nodata.

:func:`read_geotiff` reads the file's own tags with tifffile (no GDAL):

* the affine transform from ``ModelTransformationTag`` or ``ModelPixelScaleTag`` +
  ``ModelTiepointTag``, and ``GTRasterTypeGeoKey`` (pixel-is-area, the default, puts a
  node at each pixel centre; pixel-is-point at the tie point itself);
* the CRS from the GeoKeyDirectory: ``ProjectedCSTypeGeoKey`` as ``EPSG:<code>``, or,
  for a user-defined one, ``ProjectionGeoKey`` (an EPSG conversion, e.g. 16148 =
  UTM zone 48S) on ``GeographicTypeGeoKey`` or ``GeogGeodeticDatumGeoKey``, matched back
  to its EPSG code by pyproj where one exists (else kept as WKT);
* the nodata value from ``GDAL_NODATA`` (tag 42113); non-finite heights are nodata too.

Before tifffile sees the file, :func:`inspect_tiff` reads its header and first image
directory with plain ``struct`` (no optional dependency) and checks that every byte they
point to is there, so each bad file gets one line naming it and what is wrong: not a
TIFF at all (its first bytes shown, e.g. a PNG renamed ``.tif``), truncated (the byte the
file ends at and the byte its directory, tag values or pixel data run to), or pixels in
a compression that cannot be decoded here (named, with the fix: ``pip install
imagecodecs`` only when tifffile says that codec needs it, else re-saving it with
``gdal_translate -co COMPRESS=DEFLATE``). :attr:`TiffInfo.georeferenced` is how
:meth:`uah_jax.TerrainSpec.from_file` tells a GeoTIFF from a plain height image.

The grid is turned so that **+x is east and +y is north** whatever the file's row and
column order (a north-up file, row 0 at the north, has its rows reversed): row 0 of
:attr:`GeoRaster.heights` is the southern edge, column 0 the western one, as the
library's node-centred grid wants (``docs/model.md`` §1). Rotated or sheared transforms
and non-square pixels are errors (the library's grid is square and axis-aligned).

Nodata rule: ``nodata="nearest"`` (default) gives every nodata node the height of the
nearest valid node (Euclidean, in pixels; ties broken by scipy's distance transform) and
warns with the count; ``nodata="error"`` raises instead. A file with no valid node is an
error either way.

Needs the ``geo`` extra (tifffile, pyproj, scipy).

References:
    GeoTIFF 1.1 (OGC 19-008r4): tags 33550, 33922, 34264, 34735–34737;
    ``docs/model.md`` ("Real-world data").
"""

from __future__ import annotations

import functools
import logging
import math
import os
import struct
import warnings
from typing import NamedTuple

import numpy as np

from uah_jax._deps import require
from uah_jax.georef import Geo, check_projected

__all__ = ["GeoRaster", "read_geotiff", "read_geotiff_cached", "NODATA_RULES", "TiffInfo",
           "inspect_tiff", "undecodable_error"]

#: What to do with nodata nodes: fill with the nearest valid height, or refuse the file.
NODATA_RULES = ("nearest", "error")

_USER_DEFINED = 32767
_TAG_SCALE, _TAG_TIE, _TAG_MATRIX = 33550, 33922, 34264
_TAG_KEYS, _TAG_DOUBLES, _TAG_ASCII, _TAG_NODATA = 34735, 34736, 34737, 42113


# ---------------------------------------------------------------------------------------
# The file's structure, checked before any decoder sees it
# ---------------------------------------------------------------------------------------

_MAGIC = {b"II*\x00": ("<", False), b"MM\x00*": (">", False),
          b"II+\x00": ("<", True), b"MM\x00+": (">", True)}
#: Bytes per value of each TIFF field type (TIFF 6.0 §2, BigTIFF's 16-18).
_TYPE_SIZE = {1: 1, 2: 1, 3: 2, 4: 4, 5: 8, 6: 1, 7: 1, 8: 2, 9: 4, 10: 8, 11: 4, 12: 8,
              13: 4, 16: 8, 17: 8, 18: 8}
_INT_TYPE = {3: "H", 4: "I", 13: "I", 16: "Q", 18: "Q"}
#: What a file that is not a TIFF usually is, by its first bytes.
_OTHER_FORMATS = ((b"\x89PNG", "a PNG image"), (b"\xff\xd8\xff", "a JPEG image"),
                  (b"GIF8", "a GIF image"), (b"%PDF", "a PDF document"),
                  (b"PK\x03\x04", "a zip archive"), (b"\x93NUMPY", "a NumPy .npy array"),
                  (b"\x1f\x8b", "a gzip archive"), (b"<", "XML or HTML text"),
                  (b"{", "JSON text"))
_TAG_COMPRESSION, _TAG_STRIPS, _TAG_STRIP_BYTES = 259, 273, 279
_TAG_TILES, _TAG_TILE_BYTES = 324, 325
_REFETCH = "copy or download it again"
_RESAVE = "re-save it with gdal_translate -co COMPRESS=DEFLATE in.tif out.tif"


class TiffInfo(NamedTuple):
    """What :func:`inspect_tiff` found in a TIFF's header and first image directory.

    Attributes:
        path: the file.
        size: its length, bytes.
        bigtiff: a BigTIFF (64-bit offsets).
        tags: the tag codes of the first image directory.
        compression: the Compression tag's value (1 = none, 5 = LZW, 8 = Deflate, ...).
    """

    path: str
    size: int
    bigtiff: bool
    tags: frozenset
    compression: int

    @property
    def georeferenced(self) -> bool:
        """Whether the file places its pixels on the Earth: a ``ModelTransformationTag``,
        or a ``ModelTiepointTag`` (with its ``ModelPixelScaleTag``) — a GeoTIFF, read
        with :func:`read_geotiff`; a TIFF without them is a plain height image."""
        return _TAG_MATRIX in self.tags or _TAG_TIE in self.tags


def _truncated(path: str, size: int, need: int, what: str, at_least: bool = False):
    verb = "need" if what in ("tag values", "pixel data") else "needs"
    return ValueError(f"{path!r} is truncated: it ends at byte {size} of the {need}"
                      f"{' or more' if at_least else ''} bytes that its {what} {verb} "
                      f"({_REFETCH})")


def _not_a_tiff(path: str, head: bytes) -> ValueError:
    if not head:
        return ValueError(f"{path!r} is not a TIFF file (it is empty: 0 bytes)")
    what = next((name for sig, name in _OTHER_FORMATS if head.startswith(sig)), None)
    why = (f"it is {what}" if what else
           "a TIFF starts with b'II*\\x00' or b'MM\\x00*'")
    return ValueError(f"{path!r} is not a TIFF file (its first bytes are {head[:8]!r}: "
                      f"{why})")


def inspect_tiff(path) -> TiffInfo:
    """Checks a TIFF's structure without decoding it (module docstring).

    Reads the header and the first image directory, and checks that the file holds every
    byte they point to: the directory, the tag values stored outside it, and each strip
    or tile of pixel data. Needs no optional dependency.

    Args:
        path: the file.

    Returns:
        A :class:`TiffInfo`.

    Raises:
        FileNotFoundError: the file is missing. OSError: it cannot be read.
        ValueError: not a TIFF (the message shows its first bytes), truncated (the byte
            the file ends at and the byte it needs), or a damaged image directory; one
            line that names the file.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"TIFF file not found: {path!r}")
    with open(path, "rb") as fh:
        size = os.fstat(fh.fileno()).st_size

        def read(offset: int, n: int, what: str, at_least: bool = False) -> bytes:
            if offset + n > size:
                raise _truncated(path, size, offset + n, what, at_least)
            fh.seek(offset)
            return fh.read(n)

        head = fh.read(16)
        if head[:4] not in _MAGIC:
            raise _not_a_tiff(path, head)
        order, big = _MAGIC[head[:4]]
        if big:
            first = struct.unpack(order + "Q", read(8, 8, "header"))[0]
            count_fmt, entry_size, inline = "Q", 20, 8
            entry_fmt = order + "HHQ8s"
        else:
            first = struct.unpack(order + "I", read(4, 4, "header"))[0]
            count_fmt, entry_size, inline = "H", 12, 4
            entry_fmt = order + "HHI4s"
        if first == 0:
            raise ValueError(f"{path!r} is a TIFF file with no image (its first image "
                             "directory offset is 0)")
        csize = struct.calcsize(count_fmt)
        n = struct.unpack(order + count_fmt,
                          read(first, csize, "image directory", at_least=True))[0]
        if n == 0:
            raise ValueError(f"{path!r} is a damaged TIFF file: its first image directory "
                             f"(at byte {first}) has no entries")
        raw = read(first + csize, n * entry_size, "image directory")
        tags: dict[int, tuple] = {}
        need, need_what = 0, "tag values"
        for k in range(n):
            tag, typ, count, value = struct.unpack_from(entry_fmt, raw, k * entry_size)
            nbytes = count * _TYPE_SIZE.get(typ, 0)
            if nbytes > inline:
                offset = struct.unpack(order + ("Q" if big else "I"), value)[0]
                need = max(need, offset + nbytes)
            tags[tag] = (typ, count, value, nbytes)
        if need > size:
            raise _truncated(path, size, need, "tag values")

        def ints(tag: int) -> list[int]:
            typ, count, value, nbytes = tags[tag]
            if typ not in _INT_TYPE:
                raise ValueError(f"{path!r} is a damaged TIFF file: tag {tag} has field type "
                                 f"{typ}, not an integer type")
            data = value[:nbytes] if nbytes <= inline else read(
                struct.unpack(order + ("Q" if big else "I"), value)[0], nbytes, "tag values")
            return list(struct.unpack(f"{order}{count}{_INT_TYPE[typ]}", data))

        compression = ints(_TAG_COMPRESSION)[0] if _TAG_COMPRESSION in tags else 1
        for offsets_tag, counts_tag in ((_TAG_STRIPS, _TAG_STRIP_BYTES),
                                        (_TAG_TILES, _TAG_TILE_BYTES)):
            if offsets_tag in tags and counts_tag in tags:
                ends = [o + c for o, c in zip(ints(offsets_tag), ints(counts_tag)) if c > 0]
                if ends and max(ends) > need:
                    need, need_what = max(ends), "pixel data"
        if need > size:
            raise _truncated(path, size, need, need_what)
    return TiffInfo(path, size, big, frozenset(tags), compression)


def _compression_name(code) -> str:
    try:
        from tifffile import COMPRESSION

        return COMPRESSION(int(code)).name
    except (ImportError, ValueError, TypeError):
        return str(getattr(code, "name", code))


def undecodable_error(path: str, compression, err: BaseException | None, reader: str) -> ValueError:
    """The one-line error for pixels that no reader here could decode (shared by the
    GeoTIFF reader and the scenario's plain-TIFF path).

    Args:
        path: the file (already checked whole by :func:`inspect_tiff`).
        compression: the TIFF Compression code.
        err: the reader's exception (tifffile's says when a codec needs imagecodecs).
        reader: who tried, for the message (``"tifffile or Pillow"``, ``"Pillow"``).
    """
    code = int(compression)
    name = _compression_name(code)
    text = "" if err is None else str(err)
    if isinstance(err, ImportError) or "imagecodecs" in text:
        return ValueError(f"{path!r} has {name}-compressed pixels (TIFF compression {code}), "
                          f"which {reader} cannot decode here without the imagecodecs "
                          f"package: pip install imagecodecs, or {_RESAVE}")
    if name == str(code):
        return ValueError(f"{path!r} uses TIFF compression {code}, which is not one {reader} "
                          f"knows; {_RESAVE}")
    return ValueError(f"{path!r} has {name}-compressed pixels (TIFF compression {code}) that "
                      f"{reader} cannot decode (a damaged file, or a variant not supported "
                      f"here); {_RESAVE}")


class GeoRaster(NamedTuple):
    """A GeoTIFF DEM, turned east/north and with nodata filled.

    Attributes:
        heights: ``[H, W]`` float64 file values; row 0 = south, column 0 = west.
        cell_km: node spacing, km (the pixel size).
        geo: the :class:`~uah_jax.geo.Geo` whose local ``(0, 0)`` km is node
            ``heights[0, 0]`` (the south-west node).
        transform: the file's affine transform ``(a, b, c, d, e, f)``:
            ``E = a col + b row + c``, ``N = d col + e row + f`` for pixel *corners*
            (pixel-is-area) as stored.
        flipped: ``(rows, cols)``, whether the file's rows / columns were reversed.
        nodata: the ``GDAL_NODATA`` value, or ``None``.
        n_filled: nodata nodes filled by the nearest-valid rule.
    """

    heights: np.ndarray
    cell_km: float
    geo: Geo
    transform: tuple[float, float, float, float, float, float]
    flipped: tuple[bool, bool]
    nodata: float | None
    n_filled: int

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.heights.shape)

    def bounds(self, z_min: float = 0.0, z_max: float | None = None):
        """Scenario bounds ``(0, x_max, 0, y_max, z_min, z_max)`` of this grid.

        ``z_max`` defaults to the highest height + 500 m, rounded up to 10 m.
        """
        h, w = self.shape
        if z_max is None:
            z_max = 10.0 * math.ceil((float(np.max(self.heights)) + 500.0) / 10.0)
        return (0.0, (w - 1) * self.cell_km, 0.0, (h - 1) * self.cell_km, float(z_min),
                float(z_max))


def _geokeys(tags) -> dict[int, object]:
    raw = tags.get(_TAG_KEYS)
    if raw is None:
        return {}
    keys = [int(v) for v in raw]
    doubles = list(tags.get(_TAG_DOUBLES, ()))
    ascii_ = tags.get(_TAG_ASCII, "")
    if isinstance(ascii_, bytes):
        ascii_ = ascii_.decode("latin-1")
    out: dict[int, object] = {}
    for k in range(keys[3]):
        key, loc, count, value = keys[4 + 4 * k: 8 + 4 * k]
        if loc == 0:
            out[key] = value
        elif loc == _TAG_DOUBLES:
            out[key] = doubles[value: value + count]
        elif loc == _TAG_ASCII:
            out[key] = ascii_[value: value + count].rstrip("|")
    return out


def _transform(tags, path: str):
    if _TAG_MATRIX in tags:
        m = [float(v) for v in tags[_TAG_MATRIX]]
        return (m[0], m[1], m[3], m[4], m[5], m[7])
    if _TAG_SCALE in tags and _TAG_TIE in tags:
        sx, sy = (float(v) for v in tuple(tags[_TAG_SCALE])[:2])
        tie = [float(v) for v in tags[_TAG_TIE]]
        if len(tie) != 6:
            raise ValueError(f"GeoTIFF {path!r} has {len(tie) // 6} tie points; only a "
                             "single tie point with a pixel scale is supported")
        i, j, _, x, y, _ = tie
        return (sx, 0.0, x - i * sx, 0.0, -sy, y + j * sy)
    raise ValueError(f"GeoTIFF {path!r} has no georeferencing tags (ModelTransformationTag, "
                     "or ModelPixelScaleTag + ModelTiepointTag); use TerrainSpec.from_file "
                     "for a plain height image")


def _crs_from_keys(keys: dict, path: str) -> str:
    pyproj = require("pyproj")
    model = keys.get(1024)
    if model == 2:
        raise ValueError(f"GeoTIFF {path!r} is in a geographic CRS (degrees); reproject it "
                         "to a projected CRS in metres first (e.g. gdalwarp -t_srs EPSG:326xx)")
    pcs = keys.get(3072)
    if isinstance(pcs, int) and 0 < pcs < _USER_DEFINED:
        return f"EPSG:{pcs}"
    conv = keys.get(3074)
    if isinstance(conv, int) and 0 < conv < _USER_DEFINED:
        gcs = keys.get(2048)
        datum = keys.get(2050)
        if isinstance(gcs, int) and 0 < gcs < _USER_DEFINED:
            geog = pyproj.CRS.from_epsg(gcs)
        elif isinstance(datum, int) and 0 < datum < _USER_DEFINED:
            geog = pyproj.crs.GeographicCRS(datum=f"urn:ogc:def:datum:EPSG::{datum}")
        else:
            raise ValueError(f"GeoTIFF {path!r}: ProjectionGeoKey {conv} without a geographic "
                             "CRS or datum key; pass `crs=` explicitly")
        crs = pyproj.crs.ProjectedCRS(
            conversion=pyproj.crs.CoordinateOperation.from_epsg(conv), geodetic_crs=geog)
        code = crs.to_epsg(min_confidence=70)
        return f"EPSG:{code}" if code is not None else crs.to_wkt()
    raise ValueError(f"GeoTIFF {path!r}: its GeoKeys give no EPSG projected CRS or EPSG "
                     "projection code; pass `crs=` explicitly (e.g. crs='EPSG:28348')")


def _nodata(tags) -> float | None:
    raw = tags.get(_TAG_NODATA)
    if raw is None:
        return None
    if isinstance(raw, bytes):
        raw = raw.decode("latin-1")
    text = str(raw).strip().rstrip("\x00").strip()
    try:
        return float(text)
    except ValueError:
        return None


def _nodata_mask(arr: np.ndarray, nodata: float | None) -> np.ndarray:
    bad = ~np.isfinite(arr)
    if nodata is not None:
        if math.isnan(nodata):
            pass  # already counted as non-finite
        elif np.issubdtype(arr.dtype, np.floating):
            # GDAL writes the float32 value in decimal: compare at the file's precision.
            with np.errstate(over="ignore", invalid="ignore"):
                bad |= np.isclose(arr, nodata, rtol=1e-6, atol=0.0)
        else:
            bad |= arr == nodata
    return bad


def _pillow_pixels(path: str, compression, err) -> np.ndarray:
    """The pixels through Pillow's libtiff when tifffile lacks the codec (e.g. LZW
    without imagecodecs); the tags still come from tifffile."""
    from PIL import Image  # Pillow ships with matplotlib

    try:
        with Image.open(path) as img:
            return np.asarray(img)
    except Exception:  # noqa: BLE001 - any decoder failure: report tifffile's reason
        raise undecodable_error(path, compression, err, "tifffile or Pillow") from None


def read_geotiff(path, *, nodata: str = "nearest", crs: str | None = None) -> GeoRaster:
    """Reads a single-band GeoTIFF DEM with its georeferencing (module docstring).

    Args:
        path: the ``.tif``/``.tiff`` file.
        nodata: ``"nearest"`` (fill each nodata node with the nearest valid height and
            warn with the count) or ``"error"``.
        crs: override of the CRS read from the GeoKeys (any string pyproj accepts).

    Returns:
        A :class:`GeoRaster`.

    Raises:
        FileNotFoundError: the file is missing.
        ValueError: not a TIFF, truncated, or pixels in a compression that cannot be
            decoded here (:func:`inspect_tiff`; one line naming the file); not a 2-D
            single-band raster, no georeferencing, a rotated or
            sheared transform, non-square pixels, a geographic or non-metre CRS, a CRS
            that cannot be identified, nodata with ``nodata="error"``, or no valid node.
        ImportError: without the ``geo`` extra.

    Examples:
        >>> r = read_geotiff("dem.tif")
        >>> r.geo.crs, r.cell_km, r.shape
        ('EPSG:28348', 0.005, (879, 1045))
    """
    if nodata not in NODATA_RULES:
        raise ValueError(f"`nodata` (={nodata!r}) must be one of {NODATA_RULES}")
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"GeoTIFF not found: {path!r}")
    info = inspect_tiff(path)  # not a TIFF, truncated: one line, before tifffile
    tifffile = require("tifffile")
    log = logging.getLogger("tifffile")
    level = log.level
    log.setLevel(logging.CRITICAL)  # tifffile logs its own (failed) GDAL_NODATA parse
    try:
        try:
            tif = tifffile.TiffFile(path)
        except Exception as e:  # noqa: BLE001 - inspect_tiff passed: a damaged directory
            why = str(e) if isinstance(e, tifffile.TiffFileError) else type(e).__name__
            raise ValueError(f"{path!r} is a damaged TIFF file: tifffile cannot read its "
                             f"image directory ({why})") from None
        with tif:
            page = tif.pages.first
            tags = {t.code: t.value for t in page.tags.values()}
            try:
                arr = page.asarray()
            except MemoryError:
                raise
            except Exception as e:  # noqa: BLE001 - a codec missing or failing
                arr = _pillow_pixels(path, info.compression, e)
    finally:
        log.setLevel(level)
    arr = np.asarray(arr)
    if arr.ndim == 3 and 1 in (arr.shape[0], arr.shape[-1]):
        arr = arr.reshape(arr.shape[-2:] if arr.shape[0] == 1 else arr.shape[:2])
    if arr.ndim != 2 or min(arr.shape) < 2:
        raise ValueError(f"GeoTIFF {path!r} must be a single-band 2-D raster of at least "
                         f"2 x 2, got shape {arr.shape}")
    a, b, c, d, e, f = _transform(tags, path)
    keys = _geokeys(tags)
    crs = crs if crs is not None else _crs_from_keys(keys, path)
    check_projected(crs, f"GeoTIFF {path!r}")
    if abs(b) > 1e-9 * abs(a) or abs(d) > 1e-9 * abs(e) or a == 0 or e == 0:
        raise ValueError(f"GeoTIFF {path!r} has a rotated or sheared transform "
                         f"(a, b, d, e) = ({a}, {b}, {d}, {e}); warp it north-up first")
    if abs(abs(a) - abs(e)) > 1e-9 * abs(a):
        raise ValueError(f"GeoTIFF {path!r} has non-square pixels ({abs(a)} x {abs(e)} m); "
                         "the library's grid is square: resample it first")
    half = 0.0 if keys.get(1025) == 2 else 0.5  # pixel-is-point: nodes at the tie point
    h, w = arr.shape
    east = c + a * (np.arange(w) + half)
    north = f + e * (np.arange(h) + half)
    flip_cols, flip_rows = bool(a < 0), bool(e < 0)
    values = np.asarray(arr, np.float64) if np.issubdtype(arr.dtype, np.floating) else arr
    nd = _nodata(tags)
    bad = _nodata_mask(values, nd)
    values = np.asarray(values, np.float64)
    n_bad = int(bad.sum())
    if n_bad == bad.size:
        raise ValueError(f"GeoTIFF {path!r} has no valid height (all {bad.size} nodes are "
                         "nodata)")
    if n_bad:
        if nodata == "error":
            raise ValueError(f"GeoTIFF {path!r} has {n_bad} nodata node(s) (value {nd!r}); "
                             "use nodata='nearest' to fill them")
        ndi = require("scipy.ndimage")
        idx = ndi.distance_transform_edt(bad, return_distances=False, return_indices=True)
        values = values[tuple(idx)]
        warnings.warn(f"GeoTIFF {path!r}: {n_bad} nodata node(s) of {bad.size} filled with "
                      "the nearest valid height", UserWarning, stacklevel=2)
    if flip_rows:
        values, north = values[::-1], north[::-1]
    if flip_cols:
        values, east = values[:, ::-1], east[::-1]
    geo = Geo(crs, float(east[0]), float(north[0]))
    return GeoRaster(np.ascontiguousarray(values), abs(a) / 1000.0, geo, (a, b, c, d, e, f),
                     (flip_rows, flip_cols), nd, n_bad)


@functools.lru_cache(maxsize=8)
def read_geotiff_cached(path: str, nodata: str = "nearest", crs: str | None = None) -> GeoRaster:
    """:func:`read_geotiff`, read once per process for each ``(path, nodata, crs)``.

    A scenario on a GeoTIFF reads its DEM for the heights and again for the checks
    against its bounds (and :func:`uah_jax.geo.geo_scenario` for the start and target
    heights); the file is parsed once. Give ``path`` absolute (as
    :class:`~uah_jax.TerrainSpec` stores it), so one file has one entry. The nodata
    warning comes with the first read only.
    """
    return read_geotiff(path, nodata=nodata, crs=crs)
