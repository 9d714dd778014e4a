"""Real-world inputs and outputs: georeferenced terrain, GeoJSON threats and no-fly
zones, and mission files for ground-control software (``docs/model.md``, "Real-world
data").

Importing this package imports no optional dependency; the functions that need the
``geo`` extra (``pip install "uah-jax[geo]"``: tifffile, pyproj, scipy, shapely) import
it when called and raise an ``ImportError`` naming the extra otherwise.
"""

from uah_jax.geo._check import ExportRefused, RouteCheck, check_route
from uah_jax.geo._export import ENDS, FORMATS, check_destination, export, start_time_utc
from uah_jax.geo._route import Route, route
from uah_jax.geo.build import geo_scenario
from uah_jax.geo.geojson import add_geojson, read_geojson
from uah_jax.georef import WGS84, Geo
from uah_jax.geotiff import NODATA_RULES, GeoRaster, TiffInfo, inspect_tiff, read_geotiff

__all__ = [
    "Geo", "WGS84", "GeoRaster", "read_geotiff", "NODATA_RULES", "read_geojson",
    "add_geojson", "geo_scenario", "export", "route", "Route", "FORMATS", "ENDS",
    "check_route", "RouteCheck", "ExportRefused", "check_destination", "inspect_tiff",
    "TiffInfo", "start_time_utc",
]
