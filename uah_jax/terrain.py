"""Terrain: height maps over the map rectangle, bilinear sampling and slopes.

A :class:`Terrain` is a pytree (a ``NamedTuple`` of arrays), so it can be passed into
jitted functions as data. Heights are in metres, horizontal coordinates in km
(docs/model.md §1, units and frames). The grid is *node-centred*: ``heights[i, j]`` is the height at
``(x_min + j * cell_km, y_min + i * cell_km)``, so a 200 km map with 1 km cells has
201 × 201 nodes and the four map corners are grid nodes. Rows are y, columns are x.

Sampling between nodes is bilinear and clamped at the border (differentiable in x, y).

Terrains come from three places:

* :func:`generate` — a deterministic sum of smooth hills, valleys and plains (the presets),
* :func:`load_heights` — a user's DEM from ``.npy``, ``.png`` or GeoTIFF ``.tif``,
* :meth:`Terrain.from_array` — any ``[H, W]`` array.
"""

from __future__ import annotations

import os
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

__all__ = ["Terrain", "height_by_columns", "ground_height", "generate", "load_heights",
           "TERRAIN_STYLES"]


class Terrain(NamedTuple):
    """A height map (m) on a regular node-centred grid (km).

    Attributes:
        heights: ``[H, W]`` float32 heights in m; row = y, column = x.
        x_min: x (km) of column 0.
        y_min: y (km) of row 0.
        cell_km: node spacing in km (same in x and y).
    """

    heights: jnp.ndarray
    x_min: jnp.ndarray
    y_min: jnp.ndarray
    cell_km: jnp.ndarray

    @classmethod
    def from_array(cls, heights, cell_km: float, x_min: float = 0.0, y_min: float = 0.0):
        """Wraps an ``[H, W]`` array of heights (m) with node spacing ``cell_km`` (km).

        Raises:
            ValueError: if ``heights`` is not 2-D with at least 2 × 2 nodes, holds NaN or
                inf, or ``cell_km`` is not a positive finite number.
        """
        h = np.asarray(heights, dtype=np.float64)
        if h.ndim != 2 or h.shape[0] < 2 or h.shape[1] < 2:
            raise ValueError(f"`heights` must be 2-D and at least 2 x 2, got shape {h.shape}")
        if not np.all(np.isfinite(h)):
            bad = int(np.size(h) - np.count_nonzero(np.isfinite(h)))
            raise ValueError(f"`heights` holds {bad} NaN or inf value(s)")
        if not (np.isfinite(cell_km) and cell_km > 0):
            raise ValueError(f"`cell_km` (={cell_km!r}) must be a positive finite number")
        f32 = jnp.float32
        return cls(jnp.asarray(h, f32), jnp.asarray(x_min, f32), jnp.asarray(y_min, f32),
                   jnp.asarray(cell_km, f32))

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.heights.shape)

    def height(self, x, y):
        """Bilinear height (m) at ``(x, y)`` km; any broadcastable shapes; clamped at the border."""
        return bilinear(self.heights, (x - self.x_min) / self.cell_km,
                        (y - self.y_min) / self.cell_km)

    def gradient(self, x, y):
        """Height gradient ``(dh/dx, dh/dy)`` in m per km at ``(x, y)``, by central differences
        of the bilinear surface over one cell."""
        c = self.cell_km
        gx = (self.height(x + 0.5 * c, y) - self.height(x - 0.5 * c, y)) / c
        gy = (self.height(x, y + 0.5 * c) - self.height(x, y - 0.5 * c)) / c
        return gx, gy

    def slope_between(self, x0, y0, x1, y1):
        """Signed slope angle (rad) of the straight ground line from (x0, y0) to (x1, y1).

        ``atan((h1 - h0) / horizontal distance)`` with heights in m converted to km
        (docs/model.md §1). Positive uphill. Zero for a zero-length step.
        """
        dh_km = (self.height(x1, y1) - self.height(x0, y0)) / 1000.0
        dist = jnp.hypot(x1 - x0, y1 - y0)
        safe = jnp.where(dist > 0, dist, 1.0)
        return jnp.where(dist > 0, jnp.arctan2(dh_km, safe), 0.0)


def bilinear(grid, u, v):
    """Bilinear interpolation of ``grid[H, W]`` at fractional column ``u`` and row ``v``.

    Coordinates outside ``[0, W-1] × [0, H-1]`` are clamped to the border.
    """
    h, w = grid.shape[-2], grid.shape[-1]
    u = jnp.clip(u, 0.0, w - 1.0)
    v = jnp.clip(v, 0.0, h - 1.0)
    j0 = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, w - 2)
    i0 = jnp.clip(jnp.floor(v).astype(jnp.int32), 0, h - 2)
    fu = u - j0
    fv = v - i0
    flat = grid.reshape(-1)
    base = i0 * w + j0
    g00 = flat[base]
    g01 = flat[base + 1]
    g10 = flat[base + w]
    g11 = flat[base + w + 1]
    top = g00 + fu * (g01 - g00)
    bot = g10 + fu * (g11 - g10)
    return top + fv * (bot - top)


def ground_height(heights, x, y, *, x_min: float = 0.0, y_min: float = 0.0,
                  cell_km: float = 1.0) -> np.ndarray:
    """Bilinear terrain height (m) at ``(x, y)`` km, clamped at the border, in NumPy.

    The same interpolation as :meth:`Terrain.height`, in float64 NumPy (no JAX): for plots
    and for host-side checks such as a scenario's S and T above the ground.

    Args:
        heights: ``[H, W]`` heights, m; node ``(i, j)`` at
            ``(x_min + j * cell_km, y_min + i * cell_km)``.
        x, y: broadcastable arrays of positions, km.
        x_min, y_min: position of node ``(0, 0)``, km.
        cell_km: node spacing, km.

    Returns:
        Heights, m, float64, of the broadcast shape of ``x`` and ``y``.
    """
    g = np.asarray(heights, np.float64)
    h, w = g.shape
    u = np.clip((np.asarray(x, np.float64) - x_min) / cell_km, 0.0, w - 1.0)
    v = np.clip((np.asarray(y, np.float64) - y_min) / cell_km, 0.0, h - 1.0)
    u, v = np.broadcast_arrays(u, v)
    j0 = np.clip(np.floor(u).astype(np.int64), 0, w - 2)
    i0 = np.clip(np.floor(v).astype(np.int64), 0, h - 2)
    fu, fv = u - j0, v - i0
    top = g[i0, j0] * (1.0 - fu) + g[i0, j0 + 1] * fu
    bottom = g[i0 + 1, j0] * (1.0 - fu) + g[i0 + 1, j0 + 1] * fu
    return top * (1.0 - fv) + bottom * fv


def height_by_columns(terrain: Terrain, x, y):
    """Bilinear height (m) at points ``x, y [P]`` (km) whose x is fixed across the calls
    that matter (the cost's planes fix it: :func:`uah_jax.cost.sample_path`).

    With x fixed, each point's column pair and x-fraction are constants: the heights are
    first interpolated in x along those columns (``[P, H]``, unbatched under ``vmap``,
    so computed once per call), then each point reads two values of its own column and
    interpolates in y: two scalar gathers per point instead of four. Equal to
    :meth:`Terrain.height` up to float rounding; the cost and the planners' terrain rule
    both read it, so they agree to the last bit.
    """
    h = terrain.heights
    rows, cols = h.shape
    u = jnp.clip((x - terrain.x_min) / terrain.cell_km, 0.0, cols - 1.0)
    j0 = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, cols - 2)
    fu = u - j0
    ht = h.T
    col = (ht[j0] + fu[:, None] * (ht[j0 + 1] - ht[j0])).reshape(-1)  # [P * H]
    v = jnp.clip((y - terrain.y_min) / terrain.cell_km, 0.0, rows - 1.0)
    i0 = jnp.clip(jnp.floor(v).astype(jnp.int32), 0, rows - 2)
    fv = v - i0
    idx = jnp.arange(x.shape[0], dtype=jnp.int32) * rows + i0
    lo = col.at[idx].get(mode="promise_in_bounds")
    hi = col.at[idx + 1].get(mode="promise_in_bounds")
    return lo + fv * (hi - lo)


# ---------------------------------------------------------------------------------------
# Deterministic generator
# ---------------------------------------------------------------------------------------

#: Generator styles. Each entry: number of hills, hill height range (m), hill width range
#: (fraction of the map side), number of valleys, valley depth (m), plains flattening
#: threshold (m), base height (m), and a ceiling (m) the whole relief is scaled under so
#: that paths always fit below the map's z range. ``map2`` is visibly more rugged.
TERRAIN_STYLES: dict[str, dict[str, float]] = {
    "map1": dict(n_hills=14, hill_height=(80.0, 320.0), hill_width=(0.04, 0.10),
                 n_valleys=3, valley_depth=40.0, plain_level=60.0, base=20.0, ceiling=600.0),
    "map2": dict(n_hills=90, hill_height=(150.0, 500.0), hill_width=(0.012, 0.04),
                 n_valleys=8, valley_depth=60.0, plain_level=30.0, base=20.0, ceiling=750.0),
    "flat": dict(n_hills=0, hill_height=(0.0, 0.0), hill_width=(0.1, 0.1),
                 n_valleys=0, valley_depth=0.0, plain_level=0.0, base=0.0, ceiling=0.0),
}


def generate(style: str, seed: int, shape: tuple[int, int], extent_km: tuple[float, float],
             ) -> np.ndarray:
    """Deterministic terrain heights (m), ``[H, W]`` float32, as a NumPy array.

    A sum of anisotropic Gaussian hills (heights and widths drawn from the style's ranges),
    minus a few long Gaussian valleys, plus a base level; heights below ``plain_level``
    above the base are flattened smoothly into plains. Uses NumPy's PCG64 generator, so
    the same (style, seed, shape) gives the same heights on every machine.

    Args:
        style: a key of :data:`TERRAIN_STYLES`.
        seed: generator seed.
        shape: ``(H, W)`` grid nodes.
        extent_km: ``(width_km, height_km)`` of the map (x extent, y extent).

    Raises:
        ValueError: for an unknown style or a bad shape.
    """
    if style not in TERRAIN_STYLES:
        raise ValueError(f"terrain `style` (={style!r}) must be one of {sorted(TERRAIN_STYLES)}")
    if len(shape) != 2 or min(shape) < 2:
        raise ValueError(f"terrain `shape` (={shape!r}) must be two integers >= 2")
    p = TERRAIN_STYLES[style]
    rng = np.random.default_rng(seed)
    h, w = int(shape[0]), int(shape[1])
    wx, wy = float(extent_km[0]), float(extent_km[1])
    x = np.linspace(0.0, wx, w)[None, :]
    y = np.linspace(0.0, wy, h)[:, None]
    side = max(wx, wy)
    z = np.zeros((h, w))
    for _ in range(int(p["n_hills"])):
        cx, cy = rng.uniform(0, wx), rng.uniform(0, wy)
        amp = rng.uniform(*p["hill_height"])
        sx, sy = rng.uniform(*p["hill_width"], size=2) * side
        rot = rng.uniform(0, np.pi)
        dx, dy = x - cx, y - cy
        u = np.cos(rot) * dx + np.sin(rot) * dy
        v = -np.sin(rot) * dx + np.cos(rot) * dy
        z += amp * np.exp(-0.5 * ((u / sx) ** 2 + (v / sy) ** 2))
    for _ in range(int(p["n_valleys"])):
        cx, cy = rng.uniform(0, wx), rng.uniform(0, wy)
        rot = rng.uniform(0, np.pi)
        dx, dy = x - cx, y - cy
        v = -np.sin(rot) * dx + np.cos(rot) * dy
        u = np.cos(rot) * dx + np.sin(rot) * dy
        z -= p["valley_depth"] * np.exp(-0.5 * ((v / (0.03 * side)) ** 2 + (u / (0.4 * side)) ** 2))
    lvl = p["plain_level"]
    if lvl > 0:
        # Smooth "soft threshold": below lvl the relief is squashed into gentle plains.
        z = np.where(z > lvl, z, lvl * (np.maximum(z, 0.0) / lvl) ** 3)
    z = np.maximum(z, 0.0)
    top = p["ceiling"] - p["base"]
    if z.max() > top > 0:
        z *= top / z.max()
    z = z + p["base"]
    return z.astype(np.float32)


# ---------------------------------------------------------------------------------------
# Loading user DEMs
# ---------------------------------------------------------------------------------------

_FORMATS = (".npy", ".png", ".tif", ".tiff")


def load_heights(path: str | os.PathLike, z_scale: float = 1.0, z_offset: float = 0.0,
                 flip_y: bool = False) -> np.ndarray:
    """Reads a DEM file into an ``[H, W]`` float32 array of heights in m.

    ``.npy`` is read with ``numpy.load(allow_pickle=False)``; ``.png`` and GeoTIFF
    ``.tif``/``.tiff`` with Pillow (float TIFFs open in mode ``F``; 8/16-bit PNGs give
    integer levels). Heights are ``value * z_scale + z_offset``. Rows are taken as y as
    stored (row 0 = y_min); ``flip_y=True`` reverses the rows, for images stored
    north-up (row 0 = y_max).

    Raises:
        ValueError: unknown extension, a file that is not 2-D after dropping colour
            channels, NaN/inf heights, or a damaged TIFF (not a TIFF, truncated:
            :func:`uah_jax.geotiff.inspect_tiff`). FileNotFoundError if the file is
            missing.
    """
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in _FORMATS:
        raise ValueError(f"DEM `path` (={path!r}) must end in one of {_FORMATS}")
    if not os.path.exists(path):
        raise FileNotFoundError(f"DEM file not found: {path!r}")
    if ext == ".npy":
        arr = np.load(path, allow_pickle=False)
    else:
        from PIL import Image  # Pillow ships with matplotlib

        if ext in (".tif", ".tiff"):
            from uah_jax.geotiff import inspect_tiff

            inspect_tiff(path)  # not a TIFF, truncated: one line naming the file
        with Image.open(path) as img:
            if img.mode in ("RGB", "RGBA", "LA", "P"):
                img = img.convert("L")
            arr = np.asarray(img)
    arr = np.asarray(arr, dtype=np.float64)
    if arr.ndim != 2:
        raise ValueError(f"DEM {path!r} must be a 2-D height map, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"DEM {path!r} holds NaN or inf heights")
    arr = arr * float(z_scale) + float(z_offset)
    if flip_y:
        arr = arr[::-1]
    return np.ascontiguousarray(arr, dtype=np.float32)
