"""Monte Carlo ground-threat forecast → occupancy → diffusion → no-fly zones → distances.

The pipeline of the paper's Fig. 8 and Fig. 10 (sec. 3.2; SPEC §4), one jitted program:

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
   and that node's terrain height (:func:`~uah_jax.threats.distance.zone_distance_table`);
6. **pack** them for the cost as a :class:`~uah_jax.threats.grid_field.GridField`.

Slice ``s`` is at time ``t0 + s · dt_h`` (slice 0 = the observed state); the motion step
equals the slice interval (SPEC §8).

**Crops.** A threat's particle cloud at one slice covers a few km (Table 3's threats
slow down at every turn), so steps 2–4 work on a ``crop_cells × crop_cells`` window of
the grid placed on the cloud (the rest of the grid is exactly 0); only the distance
field covers the whole map. This makes a Map 2 forecast ~20 times cheaper. If a cloud
plus the kernel does not fit its crop, the particles outside are moved to the crop's
border (``Forecast.fits`` is ``False`` there and :func:`forecast` warns): raise
``crop_cells``. The dense ``[K, S, H, W]`` arrays (``prob``, ``zones``, ``occupancy``,
``distance``, ``near_height``) are properties computed on demand.

Shapes depend only on the grid, the number of threats (or ``pad_to``), ``particles``,
``crop_cells`` and the number of slices ``S = ceil(horizon_h / dt_h) + 1``: repeated
forecasts with the same configuration reuse one compiled program.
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
from uah_jax.threats.diffusion import diffuse, diffusion_kernel
from uah_jax.threats.distance import zone_distance_table
from uah_jax.threats.grid_field import FAR_KM, GridField
from uah_jax.threats.motion import StepParams, ThreatState
from uah_jax.threats.zones import no_fly_zones

__all__ = ["Forecast", "ForecastConfig", "forecast", "default_horizon", "simulate",
           "crop_origins", "occupancy_crops"]


@dataclasses.dataclass(frozen=True)
class ForecastConfig:
    """Options of :func:`forecast` (frozen, hashable; each one is a keyword there).

    Attributes:
        particles: Monte Carlo particles per threat.
        dt_h: motion step = slice interval, h (default 2 simulated minutes).
        mu, sigma: diffusion error mean and standard deviation, km (eq. 17);
            ``sigma=0`` disables diffusion.
        truncate: kernel radius in sigmas (3).
        normalize_kernel: ``True``: kernel sums to 1 and each slice keeps its mass;
            ``False``: the paper's raw kernel (eq. 17).
        coverage: mass fraction held by a no-fly zone, in (0, 1].
        slope_block: block candidate directions steeper than the type's max slope
            (extension, SPEC §3; ``False``: only eqs. 10–11 act).
        flat_deg: slope (degrees) at or below which terrain counts as flat (eqs. 10–11).
        lookahead_cells: minimal slope look-ahead, in terrain cells (see
            :func:`~uah_jax.threats.motion.step_params`).
        hold_stopped: a threat whose (observed) speed is exactly 0 is a static threat
            (SPEC §5.2, "speed 0, no prediction"): its particles stay put.
        crop_cells: side of the window that holds a cloud's histogram, diffusion and
            zone (see module docstring); clipped to the grid.
        distance_rows: rows of the distance column pass; distances are exact when a
            zone spans at most this many rows (``Forecast.exact``); <= ``crop_cells``.
        field_dtype: ``"float32"`` (default) or ``"float16"``, storage of the table
            (float16 halves its memory but is ~2x slower to read on CPU: the
            conversion runs inside XLA's gather loop).
        pad_to: pad the threat axis to this many (inactive) slots; ``None``: no padding.
        check: warn when a cloud overflows its crop or a zone its distance rows (one
            device-to-host read after the forecast).
    """

    particles: int = 512
    dt_h: float = 2.0 / 60.0
    mu: float = 0.0
    sigma: float = 2.0
    truncate: float = 3.0
    normalize_kernel: bool = True
    coverage: float = 0.95
    slope_block: bool = True
    flat_deg: float = 0.5
    lookahead_cells: float = 1.0
    hold_stopped: bool = True
    crop_cells: int = 48
    distance_rows: int = 16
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
        for nm in ("dt_h", "mu", "sigma", "truncate", "coverage", "flat_deg",
                   "lookahead_cells"):
            v = getattr(self, nm)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                bad(nm, "must be a finite number")
        if self.dt_h <= 0:
            bad("dt_h", "must be > 0")
        if self.sigma < 0:
            bad("sigma", "must be >= 0")
        if self.truncate <= 0:
            bad("truncate", "must be > 0")
        if not 0 < self.coverage <= 1:
            bad("coverage", "must be in (0, 1]")
        if self.flat_deg < 0:
            bad("flat_deg", "must be >= 0")
        if self.lookahead_cells < 0:
            bad("lookahead_cells", "must be >= 0")
        if self.distance_rows > self.crop_cells:
            bad("distance_rows", f"must be <= `crop_cells` (={self.crop_cells})")
        if self.field_dtype not in ("float16", "float32"):
            bad("field_dtype", "must be 'float16' or 'float32'")
        if self.pad_to is not None and (isinstance(self.pad_to, bool)
                                        or not isinstance(self.pad_to, (int, np.integer))
                                        or self.pad_to < 1):
            bad("pad_to", "must be None or an integer >= 1")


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
        exact: ``[K, S]`` bool, the distance field is exact on the whole map.
        table: ``[H, W, S, K, 2]`` distances (km, clipped to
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
        """The fast approximate :class:`~uah_jax.threats.disc_field.DiscField` (zones as
        discs moving along fitted polynomials; no table reads)."""
        from uah_jax.threats.disc_field import disc_field

        return disc_field(self, degree)

    def field(self) -> GridField:
        """The :class:`~uah_jax.threats.grid_field.GridField` the cost consumes unchanged:
        ``make_problem(scenario, field=forecast.field())``."""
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
    """1.5 × the straight S→T flight time at the UAH speed, h (SPEC §8)."""
    sx, sy, _ = scenario.start
    tx, ty, _ = scenario.target
    return 1.5 * math.hypot(tx - sx, ty - sy) / scenario.uah.speed_kmh


# ---------------------------------------------------------------------------------------
# Stages (pure, jit-able)
# ---------------------------------------------------------------------------------------

def simulate(key, init: ThreatState, params: StepParams, terrain: Terrain, t0, n_slices: int,
             particles: int) -> ThreatState:
    """Particle states ``[K, S, P]`` (slice 0 = ``init``); ``init``/``params`` are ``[K]``."""
    k = init.x.shape[0]
    u = jax.random.uniform(key, (n_slices - 1, k, particles), jnp.float32)
    state0 = jax.tree.map(lambda a: jnp.broadcast_to(a[:, None], (k, particles)), init)
    one = jax.vmap(jax.vmap(_motion.step_with_uniform, in_axes=(0, 0, None, None, None)),
                   in_axes=(0, 0, 0, None, None))

    def body(state, xs):
        u_s, s = xs
        t = t0 + s.astype(jnp.float32) * params.dt[0]
        new, _ = one(u_s, state, params, terrain, t)
        return new, new

    steps = jnp.arange(n_slices - 1, dtype=jnp.int32)
    _, traj = lax.scan(body, state0, (u, steps))  # [S-1, K, P]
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


def _pipeline(key, init, params, terrain, kernel, coverage, t0, radius, kind, active, *,
              cfg: ForecastConfig, n_slices: int) -> Forecast:
    h, w = terrain.heights.shape
    crop = int(min(cfg.crop_cells, h, w))
    rows = int(min(cfg.distance_rows, crop))
    reach = (kernel.shape[0] - 1) // 2
    tracks = simulate(key, init, params, terrain, t0, n_slices, cfg.particles)
    row, col, origin, fits = crop_origins(tracks, terrain, crop, reach)
    occ = occupancy_crops(row, col, origin, active, crop)  # [K, S, C, C]
    prob = diffuse(occ, kernel, normalize=cfg.normalize_kernel)
    zones, tau = no_fly_zones(prob, coverage, batch_size=prob.shape[0] * prob.shape[1])
    k, s = prob.shape[:2]
    # Distances in the table's [H, W, S, K] order: slice-major N = s * K + k.
    zs = jnp.swapaxes(zones, 0, 1).reshape((s * k, crop, crop))
    os_ = jnp.swapaxes(origin, 0, 1).reshape((s * k, 2))
    dist, near_h, exact = zone_distance_table(zs, os_, (h, w), terrain.cell_km,
                                              terrain.heights, rows=rows)
    table = jnp.stack([jnp.minimum(dist, FAR_KM), near_h], axis=-1)
    table = table.astype(jnp.dtype(cfg.field_dtype)).reshape((h, w, s, k, 2))
    exact = jnp.swapaxes(exact.reshape((s, k)), 0, 1)
    times = t0 + jnp.arange(n_slices, dtype=jnp.float32) * params.dt[0]
    return Forecast(times, origin, occ, prob, zones, tau, fits, exact, table, tracks, radius,
                    kind, active, terrain.x_min, terrain.y_min, terrain.cell_km)


_pipeline_jit = jax.jit(_pipeline, static_argnames=("cfg", "n_slices"))


# ---------------------------------------------------------------------------------------
# Public entry point
# ---------------------------------------------------------------------------------------

def _prepare(scenario: Scenario, t0, horizon_h, states, options):
    unknown = sorted(set(options) - {f.name for f in dataclasses.fields(ForecastConfig)})
    if unknown:
        raise ValueError(f"unknown forecast option(s) {unknown}; known: "
                         f"{sorted(f.name for f in dataclasses.fields(ForecastConfig))}")
    cfg = ForecastConfig(**options)
    if not isinstance(scenario, Scenario):
        raise TypeError(f"`scenario` (={scenario!r}) must be a Scenario")
    if isinstance(t0, bool) or not math.isfinite(float(t0)):
        raise ValueError(f"`t0` (={t0!r}) must be a finite number (h)")
    horizon = default_horizon(scenario) if horizon_h is None else float(horizon_h)
    if not (math.isfinite(horizon) and horizon > 0):
        raise ValueError(f"`horizon_h` (={horizon_h!r}) must be a finite number > 0")
    n_slices = int(math.ceil(horizon / cfg.dt_h - 1e-9)) + 1
    k_real = len(scenario.threats)
    k = k_real if cfg.pad_to is None else int(cfg.pad_to)
    if k < k_real:
        raise ValueError(f"`pad_to` (={cfg.pad_to}) must be >= the number of threats "
                         f"({k_real})")
    if k == 0:
        raise ValueError("`scenario` has no threats to forecast")
    init = _motion.initial_states(scenario, pad_to=k)
    if states is not None:
        init = _check_states(states, k_real, k, scenario)
    t_total = float(t0) + (n_slices - 1) * cfg.dt_h
    speeds = np.asarray(init.speed)
    plist = []
    for i in range(k):
        thr = scenario.threats[min(i, k_real - 1)] if k_real else None
        mob = i < k_real and not (cfg.hold_stopped and speeds[i] == 0.0)
        plist.append(_motion.step_params(
            scenario.motion[thr.kind], thr.intention, dt=cfg.dt_h, t_total=t_total,
            flat_deg=cfg.flat_deg, lookahead_km=cfg.lookahead_cells * scenario.cell_km,
            slope_block=cfg.slope_block, mobile=mob))
    params = jax.tree.map(lambda *a: jnp.stack(a), *plist)
    radius = np.ones(k, np.float32)
    kind = np.zeros(k, np.int32)
    active = np.zeros(k, bool)
    for i, thr in enumerate(scenario.threats):
        radius[i], kind[i], active[i] = thr.radius_km, thr.code, True
    kernel = diffusion_kernel(scenario.cell_km, cfg.mu, cfg.sigma, truncate=cfg.truncate,
                              normalize=cfg.normalize_kernel)
    return cfg, n_slices, init, params, jnp.asarray(radius), jnp.asarray(kind), \
        jnp.asarray(active), jnp.asarray(kernel)


def _check_states(states, k_real: int, k: int, scenario: Scenario) -> ThreatState:
    if not isinstance(states, ThreatState):
        raise TypeError(f"`states` (={type(states).__name__}) must be a ThreatState "
                        "(see uah_jax.threats.initial_states)")
    arrs = [np.asarray(a) for a in states]
    n = arrs[0].shape
    if any(a.shape != n for a in arrs) or len(n) != 1 or n[0] not in (k_real, k):
        raise ValueError(f"`states` fields must all have shape ({k_real},) (one per threat) "
                         f"or ({k},) (padded), got {[a.shape for a in arrs]}")
    x, y, h, v = arrs
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y)) and np.all(np.isfinite(v))):
        raise ValueError("`states` must be finite")
    if np.any(v < 0):
        raise ValueError(f"`states.speed` (={v.tolist()}) must be >= 0")
    x0, x1, y0, y1 = scenario.bounds[:4]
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
    """Monte Carlo forecast of the scenario's ground threats (sec. 3.2; SPEC §4).

    Args:
        key: a typed PRNG key (``jax.random.key``).
        scenario: the :class:`~uah_jax.Scenario` (terrain, threats, Table 3 parameters).
        t0: time (h) of the observed states (slice 0).
        horizon_h: forecast length, h; default :func:`default_horizon` (1.5 × the
            straight S→T flight time).
        states: observed current states (a :class:`~uah_jax.threats.motion.ThreatState`
            with ``[K]`` arrays, e.g. from the replanning driver); default the
            scenario's initial threats. Types, intentions and radii come from the
            scenario.
        **options: any :class:`ForecastConfig` field (``particles=512``,
            ``dt_h=1/30``, ``sigma=2.0``, ``coverage=0.95``, ...).

    Returns:
        A :class:`Forecast`; ``forecast.field()`` is the cost's threat field.

    Raises:
        ValueError: unknown or invalid options, a bad ``t0``/``horizon_h``, or
            ``states`` of the wrong shape or outside the map.

    Examples:
        >>> import jax, uah_jax
        >>> sc = uah_jax.scenarios.map1()
        >>> fc = uah_jax.threats.forecast(jax.random.key(0), sc, particles=64)
        >>> problem = uah_jax.make_problem(sc, field=fc.field())
    """
    cfg, n_slices, init, params, radius, kind, active, kernel = _prepare(
        scenario, t0, horizon_h, states, options)
    terrain = scenario.terrain_model()
    h, w = terrain.heights.shape
    if kernel.shape[0] > min(cfg.crop_cells, h, w):
        raise ValueError(f"`crop_cells` (={cfg.crop_cells}) must be >= the diffusion kernel's "
                         f"size ({kernel.shape[0]} cells for sigma={cfg.sigma} km)")
    fc = _pipeline_jit(key, init, params, terrain, kernel, jnp.float32(cfg.coverage),
                       jnp.float32(t0), radius, kind, active, cfg=_static(cfg),
                       n_slices=n_slices)
    if cfg.check:
        ok_fit, ok_exact = (bool(v) for v in jax.device_get(
            (jnp.all(fc.fits | ~fc.active[:, None]), jnp.all(fc.exact))))
        if not ok_fit:
            warnings.warn("a particle cloud overflowed its crop (`Forecast.fits`); its "
                          "occupancy is clipped to the crop: raise `crop_cells`", stacklevel=2)
        if not ok_exact:
            warnings.warn("a no-fly zone spans more rows than `distance_rows`; its "
                          "distances are upper bounds (`Forecast.exact`): raise "
                          "`distance_rows`", stacklevel=2)
    return fc


def _static(cfg: ForecastConfig) -> ForecastConfig:
    """The config with every field that reaches the program as data reset to its default,
    so changing e.g. ``coverage`` or ``sigma`` (same kernel size) does not recompile."""
    base = ForecastConfig()
    dyn = ("dt_h", "mu", "sigma", "truncate", "coverage", "slope_block", "flat_deg",
           "lookahead_cells", "hold_stopped", "pad_to", "check")
    return dataclasses.replace(cfg, **{f: getattr(base, f) for f in dyn})
