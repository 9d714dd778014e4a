"""Optional dependencies of :mod:`uah_jax.geo`, imported on first use only.

The core install of uah_jax is pure Python on top of JAX; reading GeoTIFFs and changing
coordinate systems needs the packages of the ``geo`` extra
(``pip install "uah-jax[geo]"``: tifffile, pyproj, scipy). Importing :mod:`uah_jax` or
:mod:`uah_jax.geo` never imports them; a function that needs one calls :func:`require`,
which raises an ``ImportError`` naming the extra.
"""

from __future__ import annotations

import importlib

__all__ = ["require"]

_WHAT = {
    "tifffile": "reading GeoTIFF tags",
    "pyproj": "coordinate transforms (local km, projected metres, WGS84 lat/lon)",
    "scipy": "filling nodata cells with the nearest valid height",
}


def require(name: str):
    """Imports and returns the module ``name`` of the ``geo`` extra.

    Raises:
        ImportError: if it is not installed; the message names the extra.
    """
    try:
        return importlib.import_module(name)
    except ImportError as e:
        what = _WHAT.get(name.split(".")[0], "this feature")
        raise ImportError(
            f"{name} is needed for {what}; install the geo extra: "
            f"pip install \"uah-jax[geo]\" (or pip install {name})") from e
