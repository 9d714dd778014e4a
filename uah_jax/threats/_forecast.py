"""Monte Carlo ground-threat forecast → occupancy → diffusion → no-fly zones → distances.

The pipeline of the paper's Fig. 8 and Fig. 10 (sec. 3.2; ``docs/model.md``), one jitted
program:

1. **simulate**: from each threat's current (observed) state, ``particles`` independent
   copies follow the motion model of :mod:`uah_jax.threats.motion` for ``S - 1`` steps
   of ``dt_h`` hours (``lax.scan`` over time, ``vmap`` over threats and particles; one
   uniform per particle and step, all drawn at once from the key);
2. **histogram**: at every slice, the fraction of a threat's particles nearest each node
   of the terrain grid (sums to 1);
3. **diffuse**: the kernel of eqs. 17–18 (:mod:`uah_jax.threats.diffusion`);
4. **zones**: the highest-density region holding ``coverage`` of the mass
   (:mod:`uah_jax.threats.zones`);
5. **distance**: the distance (km) from every node of the map to the nearest zone node,
   and that node's terrain height (:func:`~uah_jax.threats.distance.zone_distance_keys`);
6. **pack** them for the cost as a :class:`~uah_jax.threats.grid_field.GridField`.

Slice ``s`` is at time ``t0 + s · dt_h`` (slice 0 = the observed state); the motion step
equals the slice interval.

**Crops.** A threat's particle cloud at one slice covers a bounded window (with the
default ``speed_model="recover"`` and Table 3's threats, at most ~45 km across on Map 1
and ~75 km on Map 2 over their default horizons), so steps 2–4 work on a
``crop_cells × crop_cells`` window of the grid placed on the cloud (the rest of the grid
is exactly 0); only the distance field covers the whole map. The defaults (64 cells,
48 distance rows) hold the presets' clouds and zones. If a cloud plus the kernel does
not fit its crop, the particles outside are moved to the crop's border
(``Forecast.fits`` is ``False`` there and :func:`forecast` warns): raise ``crop_cells``.
The dense ``[K, S, H, W]`` arrays (``prob``, ``zones``, ``occupancy``, ``distance``,
``near_height``) are properties computed on demand.

**Diffusion width.** With ``sigma_growth="sqrt"`` (default) slice s is diffused with
``sigma_t = sigma · min(sqrt((t_s - t0) / 1 h), 1)`` (no diffusion at ``t0``: the zone
is then the observed cells, and a stationary threat's distance field agrees with its
static field to within a cell); ``"none"`` uses ``sigma`` at every slice (eq. 17 as
printed). All kernels share one static size set by ``max_sigma``.

Shapes depend only on the grid, the number of threats (or ``pad_to``), ``particles``,
``crop_cells``, ``distance_rows``, the kernel size and the number of slices
``S = ceil(horizon_h / dt_h) + 1``: repeated forecasts with the same configuration reuse
one compiled program, whatever ``t0``, ``states`` and the :class:`ForecastParams`
numbers (``coverage``, ``sigma``, ...) are.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import warnings
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from uah_jax.scenario import Scenario
from uah_jax.terrain import Terrain
from uah_jax.threats import motion as _motion
from uah_jax.threats.diffusion import diffuse
from uah_jax.threats.distance import decode_keys, zone_distance_keys
from uah_jax.threats.grid_field import FAR_KM, GridField
from uah_jax.threats.motion import StepParams, ThreatState
from uah_jax.threats.slots import threat_slots
from uah_jax.threats.zones import no_fly_zones

__all__ = ["Forecast", "ForecastConfig", "ForecastParams", "forecast", "forecast_zones",
           "add_table", "default_horizon",
           "simulate", "crop_origins", "occupancy_crops", "slice_kernels", "kernel_radius",
           "OPTION_NAMES", "SIGMA_GROWTH"]


@dataclasses.dataclass(frozen=True)
class ForecastConfig:
    """Shape-setting and structural options of :func:`forecast` (frozen, hashable).

    Each field is a keyword of :func:`forecast`; the numbers that only enter the
    computation as values are in :class:`ForecastParams` (traced: sweeping them reuses
    one compiled program and can be ``vmap``-ped).

    Attributes:
        particles: Monte Carlo particles per threat.
        dt_h: motion step = slice interval, h (default 2 simulated minutes); with the
            horizon it sets the number of slices ``S``.
        truncate: kernel radius in sigmas (3): weights at ``l > truncate · sigma_t`` are 0.
        max_sigma: static bound on ``sigma`` (km) that sets the kernel's array size,
            ``2 floor(truncate · max_sigma / cell) + 1``; ``None``: the given ``sigma``
            (must then be concrete). Give it to sweep or ``vmap`` over ``sigma``.
        normalize_kernel: ``True``: kernel sums to 1 and each slice keeps its mass;
            ``False``: the paper's raw kernel (eq. 17).
        sigma_growth: ``"sqrt"`` (default): the kernel width grows with the elapsed
            time, ``sigma_t = sigma · min(sqrt((t - t0) / 1 h), 1)``, no diffusion at
            ``t0``; ``"none"``: ``sigma`` at every slice (eq. 17 as printed).
        speed_model: ``"recover"`` (default) or ``"paper"``: the speed update reading of
            eqs. 13–16 (see :mod:`uah_jax.threats.motion`).
        slope_block: block candidate directions steeper than the type's max slope
            (extension; ``False``: only eqs. 10–11 act).
        hold_stopped: a threat whose (observed) speed is exactly 0 is a static threat
            ("speed 0, no prediction"): its particles stay put.
        crop_cells: side of the window that holds a cloud's histogram, diffusion and
            zone (see module docstring); clipped to the grid.
        distance_rows: rows of the distance column pass; distances are exact when a
            zone spans at most this many rows (``Forecast.exact``); <= ``crop_cells``.
        field_dtype: ``"float32"`` (default) or ``"float16"``, storage of the table
            (float16 halves its memory but is ~2x slower to read on CPU: the
            conversion runs inside XLA's gather loop).
        pad_to: pad the threat axis to this many (inactive) slots; ``None``: no padding.
        check: warn when a cloud overflows its crop or a zone its distance rows (one
            device-to-host read after the forecast; skipped under ``jit``/``vmap``).
    """

    particles: int = 512
    dt_h: float = 2.0 / 60.0
    truncate: float = 3.0
    max_sigma: float | None = None
    normalize_kernel: bool = True
    sigma_growth: str = "sqrt"
    speed_model: str = "recover"
    slope_block: bool = True
    hold_stopped: bool = True
    crop_cells: int = 64
    distance_rows: int = 48
    field_dtype: str = "float32"
    pad_to: int | None = None
    check: bool = True

    def __post_init__(self):
        def bad(name, rule):
            raise ValueError(f"`{name}` (={getattr(self, name)!r}) {rule}")

        for nm in ("particles", "crop_cells", "distance_rows"):
            v = getattr(self, nm)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                bad(nm, "must be an integer >= 1")
        for nm in ("dt_h", "truncate") + (() if self.max_sigma is None else ("max_sigma",)):
            v = getattr(self, nm)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                bad(nm, "must be a finite number")
        if self.dt_h <= 0:
            bad("dt_h", "must be > 0")
        if self.truncate <= 0:
            bad("truncate", "must be > 0")
        if self.max_sigma is not None and self.max_sigma < 0:
            bad("max_sigma", "must be None or >= 0")
        if self.distance_rows > self.crop_cells:
            bad("distance_rows", f"must be <= `crop_cells` (={self.crop_cells})")
        if self.field_dtype not in ("float16", "float32"):
            bad("field_dtype", "must be 'float16' or 'float32'")
        if self.sigma_growth not in SIGMA_GROWTH:
            bad("sigma_growth", f"must be one of {SIGMA_GROWTH}")
        if self.speed_model not in _motion.SPEED_MODELS:
            bad("speed_model", f"must be one of {_motion.SPEED_MODELS}")
        if self.pad_to is not None and (isinstance(self.pad_to, bool)
                                        or not isinstance(self.pad_to, (int, np.integer))
                                        or self.pad_to < 1):
            bad("pad_to", "must be None or an integer >= 1")


class ForecastParams(NamedTuple):
    """The numbers of :func:`forecast` that reach the compiled program as data.

    Any of them may be a JAX array or tracer (``jax.vmap`` over ``coverage``, a Python
    loop over ``sigma`` without recompiling); concrete values are validated.

    Attributes:
        coverage: mass fraction held by a no-fly zone, in (0, 1] (default 0.95).
        sigma: diffusion standard deviation, km (eq. 17; default 2); 0 = no diffusion.
        mu: diffusion error mean, km (eq. 17; default 0).
        flat_deg: slope (degrees) at or below which terrain counts as flat (eqs. 10–11).
        lookahead_cells: minimal slope look-ahead, in terrain cells (see
            :func:`~uah_jax.threats.motion.step_params`).
        obs_sigma_km: standard deviation (km) of the observation noise of the given
            states: each particle starts at the observed position plus an independent
            normal offset in x and y (clipped to the map); default 0 (exact states).
    """

    coverage: float = 0.95
    sigma: float = 2.0
    mu: float = 0.0
    flat_deg: float = 0.5
    lookahead_cells: float = 1.0
    obs_sigma_km: float = 0.0


#: The kernel-width schedules of :class:`ForecastConfig` ``sigma_growth``.
SIGMA_GROWTH = ("sqrt", "none")
_CONFIG_NAMES = tuple(f.name for f in dataclasses.fields(ForecastConfig))
_PARAM_NAMES = ForecastParams._fields
#: Every keyword :func:`forecast` accepts besides ``t0``, ``horizon_h`` and ``states``.
OPTION_NAMES = _CONFIG_NAMES + _PARAM_NAMES


def _is_tracer(v) -> bool:
    return isinstance(v, jax.core.Tracer)


def _check_params(fp: ForecastParams, min_max_slope: float) -> None:
    """Validates the concrete entries of ``fp`` (tracers are skipped)."""
    def val(name):
        v = getattr(fp, name)
        if _is_tracer(v):
            return None
        try:
            a = np.asarray(v, np.float64)
        except (TypeError, ValueError):
            raise TypeError(f"`{name}` (={v!r}) must be a number") from None
        if a.ndim != 0 or isinstance(v, bool):
            raise TypeError(f"`{name}` (={v!r}) must be a scalar number")
        if not math.isfinite(float(a)):
            raise ValueError(f"`{name}` (={v!r}) must be a finite number")
        return float(a)

    rules = (("coverage", lambda v: 0 < v <= 1, "must be in (0, 1]"),
             ("sigma", lambda v: v >= 0, "must be >= 0"),
             ("mu", lambda v: True, ""),
             ("flat_deg", lambda v: 0 <= v < min_max_slope,
              f"must be in [0, {min_max_slope}) (the smallest max slope of the types)"),
             ("lookahead_cells", lambda v: v >= 0, "must be >= 0"),
             ("obs_sigma_km", lambda v: v >= 0, "must be >= 0"))
    for name, ok, rule in rules:
        v = val(name)
        if v is not None and not ok(v):
            raise ValueError(f"`{name}` (={getattr(fp, name)!r}) {rule}")


class Forecast(NamedTuple):
    """The result of :func:`forecast` (a pytree of arrays).

    Stored: the slice times, the per-(threat, slice) crops, the cost's packed table and
    the particle tracks. The dense ``[K, S, H, W]`` views are properties (computed on
    demand, ~100 MB each on Map 2).

    Attributes:
        times: ``[S]`` slice times, h.
        origin: ``[K, S, 2]`` int32 (row, col) of each crop's node (0, 0).
        occupancy_crop, prob_crop: ``[K, S, C, C]`` particle fractions and diffused
            probabilities in the crops (zero outside them).
        zone_crop: ``[K, S, C, C]`` bool no-fly zones (highest-density regions).
        tau: ``[K, S]`` zone thresholds (a zone is ``prob >= tau``, ``prob > 0``).
        fits: ``[K, S]`` bool, the cloud and its kernel fit the crop.
        exact: ``[K, S]`` bool, the distance field is exact on the whole map
            (``None`` from :func:`forecast_zones`).
        table: ``[H, W, S, K, 2]`` (``None`` from :func:`forecast_zones`) distances (km, clipped to
            :data:`~uah_jax.threats.grid_field.FAR_KM`) and nearest-zone heights (m).
        tracks: :class:`~uah_jax.threats.motion.ThreatState` of every particle,
            arrays ``[K, S, particles]``.
        radius, kind, active: ``[K]`` R_max km, type codes, slot in use.
        x_min, y_min, cell_km: the grid (node ``[i, j]`` is at
            ``(x_min + j cell_km, y_min + i cell_km)``).
    """

    times: jnp.ndarray
    origin: jnp.ndarray
    occupancy_crop: jnp.ndarray
    prob_crop: jnp.ndarray
    zone_crop: jnp.ndarray
    tau: jnp.ndarray
    fits: jnp.ndarray
    exact: jnp.ndarray
    table: jnp.ndarray
    tracks: ThreatState
    radius: jnp.ndarray
    kind: jnp.ndarray
    active: jnp.ndarray
    x_min: jnp.ndarray
    y_min: jnp.ndarray
    cell_km: jnp.ndarray

    @property
    def grid_shape(self) -> tuple[int, int]:
        return tuple(self.table.shape[:2])

    @property
    def prob(self):
        """``[K, S, H, W]`` diffused probabilities (each slice sums to 1 by default)."""
        return _uncrop(self.prob_crop, self.origin, self.grid_shape)

    @property
    def occupancy(self):
        """``[K, S, H, W]`` particle fractions per node (sum to 1)."""
        return _uncrop(self.occupancy_crop, self.origin, self.grid_shape)

    @property
    def zones(self):
        """``[K, S, H, W]`` bool no-fly zones."""
        return _uncrop(self.zone_crop, self.origin, self.grid_shape)

    @property
    def distance(self):
        """``[K, S, H, W]`` km to the nearest zone node (0 inside; +inf: empty zone).

        Read back from the cost's table, so it carries the table's dtype rounding
        (none for the default float32; relative 2^-11 with ``field_dtype="float16"``)."""
        d = jnp.transpose(self.table[..., 0], (3, 2, 0, 1)).astype(jnp.float32)
        return jnp.where(d >= FAR_KM, jnp.inf, d)

    @property
    def near_height(self):
        """``[K, S, H, W]`` terrain height (m) of the nearest zone node."""
        return jnp.transpose(self.table[..., 1], (3, 2, 0, 1)).astype(jnp.float32)

    def disc_field(self, degree: int = 4):
        """The fast approximate :class:`~uah_jax.threats._disc_field.DiscField` (zones as
        discs moving along fitted polynomials; no table reads)."""
        from uah_jax.threats._disc_field import disc_field

        return disc_field(self, degree)

    def distance_at(self, x, y, t):
        """``[K, P]`` km: horizontal distance from points ``x, y [P]`` (km) at times
        ``t [P]`` (h) to the nearest zone node of each threat, linear in time between
        the two neighbouring slices (clamped to the first and last); +inf for an empty
        zone (at either slice) and for inactive slots.

        Exact point-to-node distances from the zone crops (no distance table needed, so
        it works on :func:`forecast_zones`); :class:`~uah_jax.threats.grid_field.GridField`
        interpolates node distances bilinearly instead, which differs by less than a
        cell. A brute-force min over each crop: cheap for the hundred-odd points of the
        replanning driver's collision check, not meant for the cost's inner loop.
        """
        k, s, c, _ = self.zone_crop.shape
        x = jnp.asarray(x, jnp.float32)
        y = jnp.asarray(y, jnp.float32)
        t = jnp.asarray(t, jnp.float32)
        if s > 1:
            ts = jnp.clip((t - self.times[0]) / (self.times[1] - self.times[0]), 0.0, s - 1.0)
            s0 = jnp.clip(jnp.floor(ts).astype(jnp.int32), 0, s - 2)
            s1, fs = s0 + 1, ts - s0
        else:
            s0 = s1 = jnp.zeros(x.shape, jnp.int32)
            fs = jnp.zeros_like(x)
        idx = jnp.arange(c, dtype=jnp.float32)[None, None, :]

        def at(si):  # [K, P] km
            z = self.zone_crop[:, si]  # [K, P, C, C]
            o = self.origin[:, si].astype(jnp.float32)  # [K, P, 2]
            gx = self.x_min + (o[..., 1:2] + idx) * self.cell_km  # [K, P, C] columns
            gy = self.y_min + (o[..., 0:1] + idx) * self.cell_km  # [K, P, C] rows
            dx2 = (x[None, :, None] - gx) ** 2
            dy2 = (y[None, :, None] - gy) ** 2
            d2 = jnp.where(z, dy2[..., :, None] + dx2[..., None, :], jnp.inf)  # [K, P, C, C]
            d = jnp.sqrt(jnp.min(d2, axis=(-2, -1)))
            return jnp.where(self.active[:, None], d, jnp.inf)

        d0, d1 = at(s0), at(s1)
        both = jnp.isfinite(d0) & jnp.isfinite(d1)
        return jnp.where(both, d0 + fs[None, :] * (d1 - d0), jnp.inf)

    def field(self) -> GridField:
        """The :class:`~uah_jax.threats.grid_field.GridField` the cost consumes unchanged:
        ``make_problem(scenario, field=forecast.field())``."""
        if self.table is None:
            raise ValueError("this forecast has no distance table (from `forecast_zones`): "
                             "add it with `add_table(forecast, scenario)`")
        s = self.times.shape[0]
        dt = (self.times[1] - self.times[0]) if s > 1 else jnp.float32(1.0)
        return GridField(self.table, self.times[0], 1.0 / dt, self.x_min, self.y_min,
                         1.0 / self.cell_km, self.radius, self.kind, self.active)


@functools.partial(jax.jit, static_argnames=("shape",))
def _uncrop(crops, origin, shape):
    k, s, c, c2 = crops.shape

    def one(crop, o):
        return lax.dynamic_update_slice(jnp.zeros(shape, crops.dtype), crop, (o[0], o[1]))

    dense = jax.vmap(one)(crops.reshape((k * s, c, c2)), origin.reshape((k * s, 2)))
    return dense.reshape((k, s) + tuple(shape))


def default_horizon(scenario: Scenario) -> float:
    """1.5 × the straight S→T flight time at the UAH speed, h."""
    sx, sy, _ = scenario.start
    tx, ty, _ = scenario.target
    return 1.5 * math.hypot(tx - sx, ty - sy) / scenario.uah.speed_kmh


# ---------------------------------------------------------------------------------------
# Stages (pure, jit-able)
# ---------------------------------------------------------------------------------------

def simulate(key, init: ThreatState, params: StepParams, terrain: Terrain, t0, n_slices: int,
             particles: int, obs_sigma=0.0, active=None, n_live=None) -> ThreatState:
    """Particle states ``[K, S, P]`` (slice 0 = ``init``); ``init``/``params`` are ``[K]``.

    With ``obs_sigma > 0`` (km) each particle of an ``active`` threat starts at the given
    position plus an independent normal offset (observation noise), clipped to the map.
    With ``n_live`` (an int, may be traced) only slices ``0 .. n_live - 1`` are simulated;
    later slices repeat the last live state (the skipped steps cost ~nothing). Every
    step's uniforms are drawn for all ``S - 1`` steps regardless, so the live slices are
    bit-identical to the full simulation's.
    """
    k = init.x.shape[0]
    u = jax.random.uniform(key, (n_slices - 1, k, particles), jnp.float32)
    state0 = jax.tree.map(lambda a: jnp.broadcast_to(a[:, None], (k, particles)), init)
    noise = jax.random.normal(jax.random.fold_in(key, 1), (2, k, particles), jnp.float32)
    on = jnp.ones((k,), bool) if active is None else active
    scale = jnp.where(on, jnp.asarray(obs_sigma, jnp.float32), 0.0)[:, None]
    hh, ww = terrain.heights.shape
    x_max = terrain.x_min + (ww - 1) * terrain.cell_km
    y_max = terrain.y_min + (hh - 1) * terrain.cell_km
    state0 = state0._replace(
        x=jnp.clip(state0.x + scale * noise[0], terrain.x_min, x_max),
        y=jnp.clip(state0.y + scale * noise[1], terrain.y_min, y_max))
    one = jax.vmap(jax.vmap(_motion.step_with_uniform, in_axes=(0, 0, None, None, None)),
                   in_axes=(0, 0, 0, None, None))

    def advance(state, u_s, s):
        t = t0 + s.astype(jnp.float32) * params.dt[0]
        return one(u_s, state, params, terrain, t)[0]

    if n_live is None:
        def body(state, xs):
            new = advance(state, *xs)
            return new, new

        steps = jnp.arange(n_slices - 1, dtype=jnp.int32)
        _, traj = lax.scan(body, state0, (u, steps))  # [S-1, K, P]
    else:
        # A loop over the live steps only (traced trip count), writing into the
        # trajectory; the dead slices then repeat the last live state.
        def live_body(s, carry):
            state, traj = carry
            new = advance(state, u[s], s)
            traj = jax.tree.map(lambda buf, a: lax.dynamic_update_index_in_dim(buf, a, s, 0),
                                traj, new)
            return new, traj

        empty = jax.tree.map(lambda a: jnp.zeros((n_slices - 1,) + a.shape, a.dtype), state0)
        n_steps = jnp.clip(jnp.asarray(n_live, jnp.int32) - 1, 0, n_slices - 1)
        last, traj = lax.fori_loop(0, n_steps, live_body, (state0, empty))
        dead = (jnp.arange(n_slices - 1) >= n_steps)[:, None, None]
        traj = jax.tree.map(lambda a, b: jnp.where(dead, b[None], a), traj, last)
    traj = jax.tree.map(lambda a0, a: jnp.concatenate([a0[None], a], axis=0), state0, traj)
    return jax.tree.map(lambda a: jnp.swapaxes(a, 0, 1), traj)  # [K, S, P]


def crop_origins(tracks: ThreatState, terrain: Terrain, crop: int, reach: int):
    """Node indices of the particles and the crop placed on each cloud.

    Returns:
        ``(row [K, S, P], col [K, S, P], origin [K, S, 2], fits [K, S])``: nearest node
        of each particle, the crops' (row, col) of node (0, 0), and whether each cloud
        plus ``reach`` cells (the kernel radius) fits its crop (spill beyond the map edge
        is allowed: it leaves the map anyway).
    """
    h, w = terrain.heights.shape
    col = jnp.clip(jnp.round((tracks.x - terrain.x_min) / terrain.cell_km), 0, w - 1)
    row = jnp.clip(jnp.round((tracks.y - terrain.y_min) / terrain.cell_km), 0, h - 1)
    row, col = row.astype(jnp.int32), col.astype(jnp.int32)

    def place(idx, n):
        lo, hi = jnp.min(idx, axis=-1), jnp.max(idx, axis=-1)
        o = jnp.clip((lo + hi + 1) // 2 - crop // 2, 0, n - crop)
        ok = ((lo - reach >= o) | (o == 0)) & ((hi + reach <= o + crop - 1) | (o + crop == n))
        return o.astype(jnp.int32), ok

    orow, okr = place(row, h)
    ocol, okc = place(col, w)
    return row, col, jnp.stack([orow, ocol], axis=-1), okr & okc


def occupancy_crops(row, col, origin, active, crop: int):
    """Fraction of particles nearest each node of the crops: ``[K, S, C, C]``."""
    k, s, p = row.shape
    lr = jnp.clip(row - origin[..., 0:1], 0, crop - 1)
    lc = jnp.clip(col - origin[..., 1:2], 0, crop - 1)
    base = jnp.arange(k * s, dtype=jnp.int32).reshape((k, s, 1)) * (crop * crop)
    weight = jnp.broadcast_to((active.astype(jnp.float32) / p)[:, None, None], (k, s, p))
    grid = jnp.zeros((k * s * crop * crop,), jnp.float32).at[
        (base + lr * crop + lc).reshape(-1)].add(weight.reshape(-1))
    return grid.reshape((k, s, crop, crop))


def _zone_stage(key, init, params, terrain, kernel, coverage, obs_sigma, t0, radius, kind,
                active, n_live, *, cfg: ForecastConfig, n_slices: int) -> Forecast:
    """Stages 1–4 (simulate → zones) on slices ``0 .. n_live - 1`` (traced int32; the
    rest empty); ``table`` and ``exact`` are ``None``."""
    h, w = terrain.heights.shape
    crop = int(min(cfg.crop_cells, h, w))
    reach = (kernel.shape[-1] - 1) // 2
    tracks = simulate(key, init, params, terrain, t0, n_slices, cfg.particles, obs_sigma,
                      active, n_live)
    row, col, origin, fits = crop_origins(tracks, terrain, crop, reach)
    occ, prob, zones, tau = _live_zones(row, col, origin, active, kernel, coverage, n_live,
                                        crop=crop, normalize=cfg.normalize_kernel)
    times = t0 + jnp.arange(n_slices, dtype=jnp.float32) * params.dt[0]
    return Forecast(times, origin, occ, prob, zones, tau, fits, None, None, tracks, radius,
                    kind, active, terrain.x_min, terrain.y_min, terrain.cell_km)


def _live_zones(row, col, origin, active, kernel, coverage, n_live, *, crop: int,
                normalize: bool):
    """Stages 2–4 (occupancy → diffusion → zones) in chunks of ``q`` slices (``K q <=
    32`` crops: they stay in cache over the 31 bisection passes, 2–3x faster than all
    ``K S`` at once on Map 2), in a loop over the chunks that hold live slices only
    (slices ``< n_live``), written into the ``[K, S, C, C]`` results: a short-horizon
    refresh of the replanning driver pays only for the slices it reads. Dead slices
    have zero occupancy and probability, empty zones and ``tau = 0``. Every grid is
    processed as alone, so the live slices do not depend on ``n_live`` (bit for bit)."""
    k, s, p = row.shape
    q = max(1, 32 // k)
    nc = -(-s // q)
    sp = nc * q
    pad = sp - s
    f32 = jnp.float32

    def padded(a, axis):  # repeat the last slice up to sp slices
        if not pad:
            return a
        last = lax.slice_in_dim(a, a.shape[axis] - 1, a.shape[axis], axis=axis)
        return jnp.concatenate([a, jnp.repeat(last, pad, axis=axis)], axis=axis)

    row, col, origin = padded(row, 1), padded(col, 1), padded(origin, 1)
    kern = padded(kernel, 0) if kernel.ndim == 3 else kernel
    n_live = jnp.clip(jnp.asarray(n_live, jnp.int32), 0, s)

    def body(c, bufs):
        occ_b, prob_b, zone_b, tau_b = bufs
        s0 = c * q
        r, cl, o = (lax.dynamic_slice_in_dim(a, s0, q, axis=1) for a in (row, col, origin))
        kr = lax.dynamic_slice_in_dim(kern, s0, q, axis=0) if kern.ndim == 3 else kern
        lv = (s0 + jnp.arange(q, dtype=jnp.int32)) < n_live
        occ = occupancy_crops(r, cl, o, active, crop) * lv[None, :, None, None].astype(f32)
        prob = diffuse(occ, kr, normalize=normalize)
        zones, tau = no_fly_zones(prob, coverage, batch_size=k * q)
        put = lambda buf, a: lax.dynamic_update_slice_in_dim(buf, a, s0, axis=1)  # noqa: E731
        return put(occ_b, occ), put(prob_b, prob), put(zone_b, zones), put(tau_b, tau)

    z = jnp.zeros((k, sp, crop, crop), f32)
    init = (z, z, jnp.zeros((k, sp, crop, crop), bool), jnp.zeros((k, sp), f32))
    out = lax.fori_loop(0, (n_live + q - 1) // q, body, init)
    return tuple(a[:, :s] for a in out) if pad else out


def _keys_stage(zones, origin, terrain, *, rows: int):
    h, w = terrain.heights.shape
    k, s, crop = zones.shape[:3]
    # Distances in the table's [H, W, S, K] order: slice-major N = s * K + k.
    zs = jnp.swapaxes(zones, 0, 1).reshape((s * k, crop, crop))
    os_ = jnp.swapaxes(origin, 0, 1).reshape((s * k, 2))
    key, exact, code = zone_distance_keys(zs, os_, (h, w), terrain.cell_km, terrain.heights,
                                          rows=int(min(rows, crop)))
    return key, jnp.swapaxes(exact.reshape((s, k)), 0, 1), code


def _pack_stage(key, code, cell_km, *, k: int, field_dtype: str):
    h, w, n = key.shape
    table = jnp.minimum(decode_keys(key, code, cell_km, pairs=True), FAR_KM)
    return table.astype(jnp.dtype(field_dtype)).reshape((h, w, n // k, k, 2))


_zone_stage_jit = jax.jit(_zone_stage, static_argnames=("cfg", "n_slices"))
_keys_stage_jit = jax.jit(_keys_stage, static_argnames=("rows",))
_pack_stage_jit = jax.jit(_pack_stage, static_argnames=("k", "field_dtype"))


def _table_stage(zones, origin, terrain, *, rows: int, field_dtype: str):
    """Stages 5–6: ``(table [H, W, S, K, 2], exact [K, S])`` of zone crops ``[K, S, C, C]``:
    the exact distance keys, then the decoded, interleaved table, as **two** programs.
    (In one program XLA fuses the 48-term chain of mins into the strided decoding of
    both table lanes and runs it once per lane, unvectorised: ~3-8x slower on Map 2.)
    Under an outer ``jit``/``vmap`` the two are traced together and fuse anyway: correct,
    only slower."""
    key, exact, code = _keys_stage_jit(zones, origin, terrain, rows=rows)
    table = _pack_stage_jit(key, code, terrain.cell_km, k=zones.shape[0],
                            field_dtype=field_dtype)
    return table, exact


def _pipeline(key, init, params, terrain, kernel, coverage, obs_sigma, t0, radius, kind,
              active, *, cfg: ForecastConfig, n_slices: int) -> Forecast:
    """The whole forecast (stages 1–6): the zones program, then the table's two."""
    fc = _zone_stage_jit(key, init, params, terrain, kernel, coverage, obs_sigma, t0,
                         radius, kind, active, jnp.int32(n_slices), cfg=cfg,
                         n_slices=n_slices)
    table, exact = _table_stage(fc.zone_crop, fc.origin, terrain, rows=cfg.distance_rows,
                                field_dtype=cfg.field_dtype)
    return fc._replace(table=table, exact=exact)


# ---------------------------------------------------------------------------------------
# Diffusion kernels per slice (eqs. 17-18, with the width schedule `sigma_growth`)
# ---------------------------------------------------------------------------------------

def kernel_radius(cell_km: float, max_sigma: float, truncate: float) -> int:
    """Static kernel radius R (cells) for widths up to ``max_sigma`` km."""
    if max_sigma == 0:
        return 0
    return int(math.floor(truncate * max_sigma / cell_km + 1e-9))


def _sigma_factors(n_slices: int, dt_h: float, growth: str) -> np.ndarray:
    """``sigma_t / sigma`` per slice: ``min(sqrt((t - t0) / 1 h), 1)`` or 1."""
    if growth == "none":
        return np.ones(n_slices)
    return np.minimum(np.sqrt(np.arange(n_slices) * dt_h), 1.0)


def _kernel_np(cell_km, mu, sigma, r, truncate, normalize) -> np.ndarray:
    if sigma == 0:
        g = np.zeros((2 * r + 1, 2 * r + 1))
        g[r, r] = 1.0
        return g.astype(np.float32)
    reach = truncate * sigma
    i = np.arange(-r, r + 1, dtype=np.float64)
    l = np.hypot(i[:, None], i[None, :]) * cell_km
    g = np.exp(-((l - mu) ** 2) / (2.0 * sigma**2)) / (math.sqrt(2.0 * math.pi) * sigma)
    g = np.where(l <= reach + 1e-9, g, 0.0)
    if normalize:
        g = g / g.sum()
    return g.astype(np.float32)


@functools.lru_cache(maxsize=64)
def _kernels_np(cell_km, mu, sigma, n_slices, dt_h, radius, truncate, normalize, growth):
    """The concrete kernels of :func:`slice_kernels` (cached: the replanning driver asks
    for the same ones at every refresh). Read-only."""
    if growth == "none":
        out = _kernel_np(cell_km, mu, sigma, radius, truncate, normalize)
    else:
        out = np.stack([_kernel_np(cell_km, mu, sigma * f, radius, truncate, normalize)
                        for f in _sigma_factors(n_slices, dt_h, growth)])
    out.setflags(write=False)
    return out


def _kernel_jnp(cell_km, mu, sigma, r, truncate, normalize):
    i = jnp.arange(-r, r + 1, dtype=jnp.float32)
    sig = jnp.asarray(sigma, jnp.float32)[..., None, None]
    l = jnp.hypot(i[:, None], i[None, :]) * cell_km  # [k, k]
    l = jnp.broadcast_to(l, sig.shape[:-2] + l.shape)
    pos = sig > 0
    safe = jnp.where(pos, sig, 1.0)
    g = jnp.exp(-((l - mu) ** 2) / (2.0 * safe**2)) / (math.sqrt(2.0 * math.pi) * safe)
    g = jnp.where(l <= truncate * sig + 1e-6, g, 0.0)
    g = jnp.where(pos, g, (l == 0).astype(jnp.float32))
    if normalize:
        g = g / jnp.sum(g, axis=(-2, -1), keepdims=True)
    return g


def slice_kernels(cell_km: float, mu, sigma, n_slices: int, dt_h: float, *, radius: int,
                  truncate: float = 3.0, normalize: bool = True, growth: str = "sqrt"):
    """The diffusion kernels of a forecast (eqs. 17–18).

    Returns ``[2R+1, 2R+1]`` for ``growth="none"`` (one kernel for every slice) or
    ``[S, 2R+1, 2R+1]`` for ``"sqrt"`` (slice s uses ``sigma · min(sqrt(s dt_h / 1 h),
    1)``; slice 0 is the identity). Weights at ``l > truncate · sigma_t`` are 0, so a
    larger static ``radius`` only pads with zeros. Concrete ``mu``/``sigma`` are computed
    in float64 NumPy (as :func:`~uah_jax.threats.diffusion.diffusion_kernel`), traced ones
    in float32 JAX.
    """
    if not (_is_tracer(mu) or _is_tracer(sigma)):
        return jnp.asarray(_kernels_np(float(cell_km), float(mu), float(sigma), int(n_slices),
                                       float(dt_h), int(radius), float(truncate),
                                       bool(normalize), growth))
    fac = _sigma_factors(n_slices, dt_h, growth)
    sig = jnp.asarray(sigma, jnp.float32)
    if growth == "none":
        return _kernel_jnp(cell_km, mu, sig, radius, truncate, normalize)
    return _kernel_jnp(cell_km, mu, sig * jnp.asarray(fac, jnp.float32), radius, truncate,
                       normalize)


# ---------------------------------------------------------------------------------------
# Public entry point
# ---------------------------------------------------------------------------------------

class _Prepared(NamedTuple):
    cfg: ForecastConfig
    fparams: ForecastParams
    n_slices: int
    init: ThreatState
    params: StepParams
    radius: jnp.ndarray
    kind: jnp.ndarray
    active: jnp.ndarray
    kernel: jnp.ndarray


def _split_options(options) -> tuple[ForecastConfig, ForecastParams]:
    unknown = sorted(set(options) - set(OPTION_NAMES))
    if unknown:
        raise ValueError(f"unknown forecast option(s) {unknown}; accepted: {list(OPTION_NAMES)}")
    cfg = ForecastConfig(**{k: v for k, v in options.items() if k in _CONFIG_NAMES})
    fp = ForecastParams(**{k: v for k, v in options.items() if k in _PARAM_NAMES})
    return cfg, fp


def _prepare_all(scenario: Scenario, t0, horizon_h, states, options) -> _Prepared:
    cfg, fp = _split_options(options)
    if not isinstance(scenario, Scenario):
        raise TypeError(f"`scenario` (={scenario!r}) must be a Scenario")
    if not _is_tracer(t0) and (isinstance(t0, bool) or not math.isfinite(float(t0))):
        raise ValueError(f"`t0` (={t0!r}) must be a finite number (h)")
    horizon = default_horizon(scenario) if horizon_h is None else float(horizon_h)
    if not (math.isfinite(horizon) and horizon > 0):
        raise ValueError(f"`horizon_h` (={horizon_h!r}) must be a finite number > 0")
    n_slices = int(math.ceil(horizon / cfg.dt_h - 1e-9)) + 1
    k_real = len(scenario.threats)
    slots = threat_slots(scenario, cfg.pad_to)
    k = slots.size
    if k == 0:
        raise ValueError("`scenario` has no threats to forecast (give `pad_to` >= 1 for an "
                         "empty forecast of fixed shape)")
    _check_params(fp, min(m.max_slope_deg for m in slots.motion))
    sigma_c = None if _is_tracer(fp.sigma) else float(fp.sigma)
    if cfg.max_sigma is None:
        if sigma_c is None:
            raise ValueError("`max_sigma` (=None) must be given when `sigma` is traced "
                             "(it sets the kernel's static size)")
        max_sigma = sigma_c
    else:
        max_sigma = float(cfg.max_sigma)
        if sigma_c is not None and sigma_c > max_sigma:
            raise ValueError(f"`sigma` (={fp.sigma!r}) must be <= `max_sigma` (={max_sigma})")
    init = _motion.initial_states(scenario, pad_to=k)
    if states is not None:
        init = _check_states(states, k_real, k, scenario)
    t_total = t0 + (n_slices - 1) * cfg.dt_h
    plist = [_motion._step_params_np(slots.motion[i], int(slots.intention[i]), dt=cfg.dt_h,
                                     t_total=1.0, slope_block=cfg.slope_block,
                                     speed_model=cfg.speed_model) for i in range(k)]
    params = jax.tree.map(lambda *a: jnp.asarray(np.stack(a)), *plist)
    f32 = jnp.float32
    if _is_tracer(fp.flat_deg):
        flat = jnp.asarray(fp.flat_deg, f32) * f32(math.pi / 180.0)
    else:
        flat = jnp.asarray(math.radians(float(fp.flat_deg)), f32)
    look = jnp.asarray(fp.lookahead_cells * scenario.cell_km, f32)
    active = jnp.asarray(slots.active)
    mobile = active & ~(cfg.hold_stopped & (init.speed == 0.0))
    bk = lambda a: jnp.broadcast_to(jnp.asarray(a, f32), (k,))  # noqa: E731
    params = params._replace(t_total=bk(t_total), flat=bk(flat), lookahead_km=bk(look),
                             mobile=mobile)
    r = kernel_radius(scenario.cell_km, max_sigma, cfg.truncate)
    kernel = slice_kernels(scenario.cell_km, fp.mu, fp.sigma, n_slices, cfg.dt_h, radius=r,
                           truncate=cfg.truncate, normalize=cfg.normalize_kernel,
                           growth=cfg.sigma_growth)
    return _Prepared(cfg, fp, n_slices, init, params, jnp.asarray(slots.radius),
                     jnp.asarray(slots.kind), active, kernel)


def _prepare(scenario: Scenario, t0, horizon_h, states, options):
    """``(cfg, n_slices, init, params, radius, kind, active, kernel)`` of a forecast
    (for stage benchmarks; ``kernel`` is the last slice's ``[k, k]`` kernel)."""
    p = _prepare_all(scenario, t0, horizon_h, states, options)
    kernel = p.kernel if p.kernel.ndim == 2 else p.kernel[-1]
    return p.cfg, p.n_slices, p.init, p.params, p.radius, p.kind, p.active, kernel


def _check_states(states, k_real: int, k: int, scenario: Scenario) -> ThreatState:
    if not isinstance(states, ThreatState):
        raise TypeError(f"`states` (={type(states).__name__}) must be a ThreatState "
                        "(see uah_jax.threats.initial_states)")
    n = tuple(np.shape(states.x))
    if any(tuple(np.shape(a)) != n for a in states) or len(n) != 1 or n[0] not in (k_real, k):
        raise ValueError(f"`states` fields must all have shape ({k_real},) (one per threat) "
                         f"or ({k},) (padded), got {[np.shape(a) for a in states]}")
    x0, x1, y0, y1 = scenario.bounds[:4]
    if any(_is_tracer(a) for a in states):
        if n[0] != k:
            raise ValueError(f"traced `states` must be padded to ({k},)")
        return ThreatState(jnp.asarray(states.x, jnp.float32),
                           jnp.asarray(states.y, jnp.float32),
                           jnp.mod(jnp.asarray(states.heading, jnp.int32), 8),
                           jnp.asarray(states.speed, jnp.float32))
    x, y, h, v = (np.asarray(a) for a in states)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y)) and np.all(np.isfinite(v))):
        raise ValueError("`states` must be finite")
    if np.any(v < 0):
        raise ValueError(f"`states.speed` (={v.tolist()}) must be >= 0")
    if np.any((x < x0) | (x > x1) | (y < y0) | (y > y1)):
        raise ValueError(f"`states` positions (x={x.tolist()}, y={y.tolist()}) must lie "
                         "inside the map")
    pad = k - n[0]
    f = lambda a, dt, fill: jnp.asarray(np.concatenate(  # noqa: E731
        [a.astype(dt), np.full(pad, fill, dt)]))
    return ThreatState(f(x, np.float32, x0), f(y, np.float32, y0),
                       f(np.mod(h.astype(np.int64), 8), np.int32, 0), f(v, np.float32, 0.0))


def forecast(key, scenario: Scenario, t0: float = 0.0, horizon_h: float | None = None, *,
             states: ThreatState | None = None, **options) -> Forecast:
    """Monte Carlo forecast of the scenario's ground threats (sec. 3.2; ``docs/model.md``).

    Args:
        key: a typed PRNG key (``jax.random.key``).
        scenario: the :class:`~uah_jax.Scenario` (terrain, threats, Table 3 parameters).
        t0: time (h) of the observed states (slice 0); reaches the program as data.
        horizon_h: forecast length, h; default :func:`default_horizon` (1.5 × the
            straight S→T flight time). With ``dt_h`` it sets the number of slices
            ``S = ceil(horizon_h / dt_h) + 1`` (a shape).
        states: observed current states (a :class:`~uah_jax.threats.motion.ThreatState`
            with ``[K]`` arrays, e.g. from the replanning driver); default the
            scenario's initial threats. Types, intentions and radii come from the
            scenario. They reach the program as data.
        **options: any :class:`ForecastConfig` field (shapes and structure:
            ``particles=512``, ``dt_h=1/30``, ``crop_cells=48``, ``pad_to``,
            ``sigma_growth="sqrt"``, ``speed_model="recover"``, ``max_sigma``, ...) or
            :class:`ForecastParams` field (traced numbers: ``coverage=0.95``,
            ``sigma=2.0``, ``mu=0.0``, ``flat_deg=0.5``, ``lookahead_cells=1.0``,
            ``obs_sigma_km=0.0``). Changing only the latter (and ``t0``, ``states``)
            reuses the compiled program; to sweep ``sigma``, fix ``max_sigma``.

    Returns:
        A :class:`Forecast`; ``forecast.field()`` is the cost's threat field.

    Raises:
        ValueError: unknown or invalid options, a bad ``t0``/``horizon_h``, or
            ``states`` of the wrong shape or outside the map.

    Examples:
        >>> import jax, jax.numpy as jnp, uah_jax
        >>> sc = uah_jax.scenarios.map1()
        >>> fc = uah_jax.forecast(jax.random.key(0), sc, particles=64)
        >>> problem = uah_jax.make_problem(sc, field=fc.field())
        >>> taus = jax.vmap(lambda c: uah_jax.forecast(
        ...     jax.random.key(0), sc, coverage=c, particles=64).tau)(jnp.array([0.8, 0.9]))
    """
    return _run(key, scenario, t0, horizon_h, states, options, _pipeline)


def forecast_zones(key, scenario: Scenario, t0: float = 0.0, horizon_h: float | None = None,
                   *, states: ThreatState | None = None, live_h=None, **options) -> Forecast:
    """:func:`forecast` without its distance table: stages 1–4 only (simulate →
    occupancy → diffusion → zones), the same zones as :func:`forecast` with the same
    arguments.

    The distance table is most of a forecast's time (``docs/model.md`` §4.6); the zones
    alone answer point queries (:meth:`Forecast.distance_at`), which is all the
    replanning driver's collision warning needs. ``table`` and ``exact`` are ``None``;
    :func:`add_table` computes them when a plan needs the cost's field.

    Args:
        live_h: compute only the slices up to ``t0 + live_h`` (h; may be traced); the
            later slices keep the shapes but are empty (zero probability, no zone,
            particles held at their last computed state) and cost ~nothing. The
            computed slices equal the full forecast's bit for bit (same key, same
            compiled program). ``None``: every slice. The replanning driver checks the
            rest of a plan this way, with ``live_h`` just past the plan's arrival.
        others: as :func:`forecast`.

    Raises: as :func:`forecast`, and ``ValueError`` for a negative or non-finite
    ``live_h``.
    """
    def program(*args, cfg, n_slices):
        if live_h is None:
            n_live = jnp.int32(n_slices)
        elif _is_tracer(live_h):
            n_live = jnp.clip(jnp.ceil(jnp.asarray(live_h, jnp.float32) / cfg_dt - 1e-6)
                              .astype(jnp.int32) + 1, 1, n_slices)
        else:
            n_live = jnp.int32(min(n_slices, int(math.ceil(live_h / cfg_dt - 1e-9)) + 1))
        return _zone_stage_jit(*args, n_live, cfg=cfg, n_slices=n_slices)

    if live_h is not None and not _is_tracer(live_h):
        if isinstance(live_h, bool) or not math.isfinite(float(live_h)) or live_h < 0:
            raise ValueError(f"`live_h` (={live_h!r}) must be None or a finite number >= 0")
    cfg_dt = float(options.get("dt_h", ForecastConfig.dt_h))
    return _run(key, scenario, t0, horizon_h, states, options, program)


def add_table(fc: Forecast, scenario: Scenario, *, distance_rows: int = 48,
              field_dtype: str = "float32", check: bool = True) -> Forecast:
    """The forecast ``fc`` (from :func:`forecast_zones`) with its distance table and
    ``exact`` flags (``docs/model.md`` §4.5–4.6); give the ``distance_rows`` and
    ``field_dtype`` the zones were forecast with (the defaults are :func:`forecast`'s).
    """
    cfg = ForecastConfig(distance_rows=min(int(distance_rows), fc.zone_crop.shape[-1]),
                         crop_cells=fc.zone_crop.shape[-1], field_dtype=field_dtype,
                         check=check)
    table, exact = _table_stage(fc.zone_crop, fc.origin, scenario.terrain_model(),
                                rows=cfg.distance_rows, field_dtype=cfg.field_dtype)
    out = fc._replace(table=table, exact=exact)
    if check and not any(_is_tracer(leaf) for leaf in jax.tree.leaves(out)):
        _warn(out, fits=False, exact=True, stacklevel=3)
    return out


def _warn(fc: Forecast, *, fits: bool, exact: bool, stacklevel: int) -> None:
    ok_fit, ok_exact = (bool(v) for v in jax.device_get(
        (jnp.all(fc.fits | ~fc.active[:, None]) if fits else True,
         jnp.all(fc.exact) if exact else True)))
    if not ok_fit:
        warnings.warn("a particle cloud overflowed its crop (`Forecast.fits`); its "
                      "occupancy is clipped to the crop: raise `crop_cells`", stacklevel=stacklevel)
    if not ok_exact:
        warnings.warn("a no-fly zone spans more rows than `distance_rows`; its "
                      "distances are upper bounds (`Forecast.exact`): raise "
                      "`distance_rows`", stacklevel=stacklevel)


def _run(key, scenario, t0, horizon_h, states, options, program) -> Forecast:
    p = _prepare_all(scenario, t0, horizon_h, states, options)
    cfg = p.cfg
    terrain = scenario.terrain_model()
    h, w = terrain.heights.shape
    if p.kernel.shape[-1] > min(cfg.crop_cells, h, w):
        raise ValueError(f"`crop_cells` (={cfg.crop_cells}) must be >= the diffusion kernel's "
                         f"size ({p.kernel.shape[-1]} cells for sigma up to "
                         f"{cfg.max_sigma if cfg.max_sigma is not None else p.fparams.sigma} km)")
    f32 = lambda v: v if _is_tracer(v) else jnp.float32(v)  # noqa: E731
    fc = program(key, p.init, p.params, terrain, p.kernel, f32(p.fparams.coverage),
                 f32(p.fparams.obs_sigma_km), f32(t0), p.radius, p.kind, p.active,
                 cfg=_static(cfg), n_slices=p.n_slices)
    if cfg.check and not any(_is_tracer(leaf) for leaf in jax.tree.leaves(fc)):
        _warn(fc, fits=True, exact=fc.exact is not None, stacklevel=4)
    return fc


def _static(cfg: ForecastConfig) -> ForecastConfig:
    """The config with every field that reaches the program as data (or only as an array
    shape) reset to its default, so e.g. ``dt_h`` or ``slope_block`` do not recompile by
    themselves."""
    base = ForecastConfig()
    dyn = ("dt_h", "truncate", "max_sigma", "sigma_growth", "speed_model", "slope_block",
           "hold_stopped", "pad_to", "check")
    return dataclasses.replace(cfg, **{f: getattr(base, f) for f in dyn})
