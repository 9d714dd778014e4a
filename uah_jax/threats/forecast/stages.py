"""The forecast's pipeline stages (pure, jit-able), in the order the data flows:

1. :func:`simulate`: particle tracks ``[K, S, P]`` of the motion model;
2. :func:`crop_origins`: each particle's node and the crop placed on each cloud;
3. :func:`occupancy_crops`: the particle fractions per node of the crops;
4. diffusion (eqs. 17–18, :func:`~uah_jax.threats.diffusion.diffuse`) and the no-fly
   zones (:func:`~uah_jax.threats.zones.no_fly_zones`), in chunks of slices;
5. :func:`table_stage`: the exact distance keys of the zones
   (:func:`~uah_jax.threats.distance.zone_distance_keys`), then the cost's packed table.

:func:`zones_stage` composes stages 1–4 into a
:class:`~uah_jax.threats.forecast.result.Forecast` without its table. The compiled
programs are module attributes (:data:`zones_program`, :data:`keys_program`,
:data:`pack_program`; their ``_cache_size()`` counts compilations). Their static
arguments are a :class:`~uah_jax.threats.forecast.config.ForecastConfig` and the number
of slices (zones), the distance rows (keys), the number of threats and the table's dtype
(pack).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax

from uah_jax.terrain import Terrain
from uah_jax.threats.diffusion import DIRECT_TAPS, diffuse
from uah_jax.threats.distance import decode_keys, zone_distance_keys
from uah_jax.threats.forecast.config import ForecastConfig
from uah_jax.threats.forecast.result import Forecast
from uah_jax.threats.grid_field import FAR_KM
from uah_jax.threats.motion import StepParams, ThreatState, step_with_uniform
from uah_jax.threats.zones import no_fly_zones

__all__ = ["simulate", "crop_origins", "occupancy_crops", "zones_stage", "table_stage",
           "near_pairs",
           "zones_program", "keys_program", "pack_program"]


def simulate(key, init: ThreatState, params: StepParams, terrain: Terrain, t0, n_slices: int,
             particles: int, obs_sigma=0.0, active=None, n_live=None) -> ThreatState:
    """Particle states ``[K, S, P]`` (slice 0 = ``init``); ``init``/``params`` are ``[K]``.

    ``particles`` independent copies of each threat follow the motion model of
    :mod:`uah_jax.threats.motion` for ``S - 1`` steps (``lax.scan`` over time, ``vmap``
    over threats and particles; one uniform per particle and step, all drawn at once
    from the key). With ``obs_sigma > 0`` (km) each particle of an ``active`` threat
    starts at the given position plus an independent normal offset (observation noise),
    clipped to the map. With ``n_live`` (an int, may be traced) only slices ``0 ..
    n_live - 1`` are simulated; later slices repeat the last live state (the skipped
    steps are not run). Every step's uniforms are drawn for all ``S - 1`` steps
    regardless, so the live slices are bit-identical to the full simulation's.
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
    one = jax.vmap(jax.vmap(step_with_uniform, in_axes=(0, 0, None, None, None)),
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


def zones_stage(key, init, params, terrain, kernel, coverage, obs_sigma, t0, radius, kind,
                active, n_live, near=None, *, cfg: ForecastConfig,
                n_slices: int) -> Forecast:
    """Stages 1–4 (simulate → zones) on slices ``0 .. n_live - 1`` (traced int32; the
    rest empty); ``table`` and ``exact`` are ``None``.

    ``near = (x [P], y [P], t [P], valid [P])``: timed points (km, h) of the only
    question the zones will answer, "is a valid point within R_max of a zone at its
    time?" (the replanning driver's collision check). Then only the (threat, slice)
    pairs that a valid point could be within R_max of are diffused and thresholded
    (:func:`near_pairs`); the others stay empty, and ``occupancy_crop`` and
    ``prob_crop`` are ``None``. Each computed pair is the one the full forecast
    computes, so the answer at those points is the full forecast's.
    """
    h, w = terrain.heights.shape
    crop = int(min(cfg.crop_cells, h, w))
    reach = (kernel.shape[-1] - 1) // 2
    tracks = simulate(key, init, params, terrain, t0, n_slices, cfg.particles, obs_sigma,
                      active, n_live)
    row, col, origin, fits = crop_origins(tracks, terrain, crop, reach)
    times = t0 + jnp.arange(n_slices, dtype=jnp.float32) * params.dt[0]
    if near is None:
        occ, prob, zones, tau = _live_zones(row, col, origin, active, kernel, coverage,
                                            n_live, crop=crop, normalize=cfg.normalize_kernel)
    else:
        live = jnp.arange(n_slices) < jnp.asarray(n_live, jnp.int32)
        need, near_kp = near_pairs(row, col, origin, active, radius, times, terrain, near,
                                   crop=crop, reach=reach,
                                   direct=kernel.shape[-1] ** 2 <= DIRECT_TAPS)
        need = need & live[None, :]
        # Only the zones are kept: a picture for the check reads nothing else (and the
        # [K, S, C, C] occupancy and probability buffers would cost more than the
        # few pairs computed).
        occ = prob = None
        zones, tau = _pair_zones(row, col, origin, active, kernel, coverage, need,
                                 crop=crop, normalize=cfg.normalize_kernel)
        # ... and the check's distances themselves, for its near pairs only
        near_d = _near_distance(zones, origin, active, times, terrain, near, near_kp)
    return Forecast(times, origin, occ, prob, zones, tau, fits, None, None, tracks, radius,
                    kind, active, terrain.x_min, terrain.y_min, terrain.cell_km,
                    None if near is None else near_d)


def _live_zones(row, col, origin, active, kernel, coverage, n_live, *, crop: int,
                normalize: bool):
    """Stages 3–4 (occupancy → diffusion → zones) in chunks of ``q`` slices (``K q <=
    32`` crops, so a chunk stays in cache over the bisection passes of the zone
    threshold), in a loop over the chunks that hold live slices only (slices ``<
    n_live``), written into the ``[K, S, C, C]`` results: a short-horizon refresh of the
    replanning driver pays only for the slices it reads. Dead slices have zero occupancy
    and probability, empty zones and ``tau = 0``. Every grid is processed as alone, so
    the live slices do not depend on ``n_live`` (bit for bit)."""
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


def near_pairs(row, col, origin, active, radius, times, terrain: Terrain, near, *,
               crop: int, reach: int, direct: bool = True):
    """``(need [K, S], near [K, P])`` bool: the (threat, slice) pairs whose zone a valid
    point of ``near`` could be within R_max of, in :meth:`~uah_jax.threats.forecast.
    result.Forecast.distance_at`'s reading (linear in time between the two slices around
    the point's time), and the (threat, point) pairs that could be.

    A zone is a set of crop nodes with probability > 0 (:func:`~uah_jax.threats.zones.
    no_fly_zones`), and diffusion spreads a particle's node over at most ``reach`` nodes
    in each axis (a ``[2 reach + 1]^2`` kernel, applied directly), so the zone of a pair
    lies in the box of its particles' nodes (as :func:`occupancy_crops` places them,
    clipped to the crop) grown by ``reach`` and cut to the crop; an FFT diffusion
    (``direct=False``: round-off may reach further) gets the whole crop. The distance
    from a point to that box is a lower bound on its distance to the zone. A point is
    *near* a threat when the bound is within R_max plus one cell (slack for float32
    round-off) at any slice within two of its time; every slice within two of a near
    point's time is then needed (the two it reads, and one either side so that a
    differently rounded slice index cannot miss one). A point that is not near any
    computed slice is farther than R_max from the threat's zones at its time, so an
    empty zone there (distance +inf) gives the same answer: no conflict.
    """
    x, y, t, valid = (jnp.asarray(a) for a in near)
    k, s, _ = row.shape
    lr = jnp.clip(row - origin[..., 0:1], 0, crop - 1) + origin[..., 0:1]
    lc = jnp.clip(col - origin[..., 1:2], 0, crop - 1) + origin[..., 1:2]
    o_lo, o_hi = origin, origin + crop - 1  # [K, S, 2]
    if direct:
        r_lo = jnp.maximum(jnp.min(lr, axis=-1) - reach, o_lo[..., 0])
        r_hi = jnp.minimum(jnp.max(lr, axis=-1) + reach, o_hi[..., 0])
        c_lo = jnp.maximum(jnp.min(lc, axis=-1) - reach, o_lo[..., 1])
        c_hi = jnp.minimum(jnp.max(lc, axis=-1) + reach, o_hi[..., 1])
    else:
        r_lo, r_hi, c_lo, c_hi = o_lo[..., 0], o_hi[..., 0], o_lo[..., 1], o_hi[..., 1]
    cell = terrain.cell_km
    f32 = jnp.float32
    x0 = terrain.x_min + c_lo.astype(f32) * cell  # [K, S]
    x1 = terrain.x_min + c_hi.astype(f32) * cell
    y0 = terrain.y_min + r_lo.astype(f32) * cell
    y1 = terrain.y_min + r_hi.astype(f32) * cell
    px, py = x[None, None, :], y[None, None, :]
    dx = jnp.maximum(jnp.maximum(x0[..., None] - px, px - x1[..., None]), 0.0)
    dy = jnp.maximum(jnp.maximum(y0[..., None] - py, py - y1[..., None]), 0.0)
    lb = jnp.sqrt(dx * dx + dy * dy)  # [K, S, P] km
    if s > 1:
        ts = (t - times[0]) / (times[1] - times[0])  # [P] fractional slice
    else:
        ts = jnp.zeros_like(t)
    ts = jnp.clip(ts, 0.0, s - 1.0)
    window = (jnp.abs(jnp.arange(s, dtype=f32)[:, None] - ts[None, :]) < 2.0) & valid[None, :]
    close = (lb <= jnp.asarray(radius, f32)[:, None, None] + cell) & window[None]
    near_kp = jnp.any(close, axis=1) & active[:, None]  # [K, P]
    return jnp.any(near_kp[:, None, :] & window[None], axis=-1), near_kp  # [K, S], [K, P]


def _near_distance(zones, origin, active, times, terrain: Terrain, near, near_kp):
    """``[K, P]`` km: :meth:`~uah_jax.threats.forecast.result.Forecast.distance_at` of
    the ``near`` points for the (threat, point) pairs of ``near_kp`` (the same
    arithmetic, pair by pair, in groups of 16), +inf for the others (farther than R_max
    from that threat's zones: no conflict)."""
    x, y, t, _ = (jnp.asarray(a) for a in near)
    k, s, c, _ = zones.shape
    n_pt = x.shape[0]
    if s > 1:
        ts = jnp.clip((t - times[0]) / (times[1] - times[0]), 0.0, s - 1.0)
        s0 = jnp.clip(jnp.floor(ts).astype(jnp.int32), 0, s - 2)
        s1, fs = s0 + 1, ts - s0
    else:
        s0 = s1 = jnp.zeros(x.shape, jnp.int32)
        fs = jnp.zeros_like(x)
    g, n_pairs = 16, k * n_pt
    flat = near_kp.reshape(-1)
    n = jnp.sum(flat.astype(jnp.int32))
    (idx,) = jnp.nonzero(flat, size=n_pairs + g, fill_value=n_pairs)
    ci = jnp.arange(c, dtype=jnp.float32)[None, :]

    def at(ki, pi, si):  # [G] km, as Forecast.distance_at's `at`
        z = zones[ki, si]  # [G, C, C]
        o = origin[ki, si].astype(jnp.float32)  # [G, 2]
        gx = terrain.x_min + (o[:, 1:2] + ci) * terrain.cell_km  # [G, C]
        gy = terrain.y_min + (o[:, 0:1] + ci) * terrain.cell_km
        dx2 = (x[pi][:, None] - gx) ** 2
        dy2 = (y[pi][:, None] - gy) ** 2
        d2 = jnp.where(z, dy2[:, :, None] + dx2[:, None, :], jnp.inf)
        d = jnp.sqrt(jnp.min(d2, axis=(-2, -1)))
        return jnp.where(active[ki], d, jnp.inf)

    def body(j, out):
        f = lax.dynamic_slice_in_dim(idx, j * g, g)
        ok = f < n_pairs
        f = jnp.where(ok, f, 0)
        ki, pi = f // n_pt, f % n_pt
        d0, d1 = at(ki, pi, s0[pi]), at(ki, pi, s1[pi])
        both = jnp.isfinite(d0) & jnp.isfinite(d1)
        d = jnp.where(both, d0 + fs[pi] * (d1 - d0), jnp.inf)
        return out.at[jnp.where(ok, ki, k), pi].set(d, mode="drop")

    return lax.fori_loop(0, (n + g - 1) // g, body, jnp.full((k, n_pt), jnp.inf, jnp.float32))


def _pair_zones(row, col, origin, active, kernel, coverage, need, *, crop: int,
                normalize: bool):
    """Stages 3–4 for the (threat, slice) pairs ``need [K, S]`` only, in groups of 8
    pairs (a check needs a dozen or so pairs: small groups waste little on the last
    one): ``(zones [K, S, C, C], tau [K, S])``, the other pairs empty with ``tau = 0``.
    Each pair is processed as alone, with its own slice's kernel."""
    k, s, p = row.shape
    g = 8
    n_pairs = k * s
    flat = need.reshape(-1)
    n = jnp.sum(flat.astype(jnp.int32))
    (idx,) = jnp.nonzero(flat, size=n_pairs + g, fill_value=n_pairs)
    f32 = jnp.float32

    def body(j, bufs):
        zone_b, tau_b = bufs
        f = lax.dynamic_slice_in_dim(idx, j * g, g)  # [G] flat pair indices
        ok = f < n_pairs
        f = jnp.where(ok, f, 0)
        ki, si = f // s, f % s
        r, cl, o = row[ki, si][:, None], col[ki, si][:, None], origin[ki, si][:, None]
        occ = occupancy_crops(r, cl, o, active[ki] & ok, crop)  # [G, 1, C, C]
        kr = kernel[si][:, None] if kernel.ndim == 3 else kernel
        prob = diffuse(occ, kr, normalize=normalize)
        zones, tau = no_fly_zones(prob, coverage, batch_size=g)
        kd = jnp.where(ok, ki, k)  # out of range: dropped
        put = lambda buf, a: buf.at[kd, si].set(a[:, 0], mode="drop")  # noqa: E731
        return put(zone_b, zones), put(tau_b, tau)

    init = (jnp.zeros((k, s, crop, crop), bool), jnp.zeros((k, s), f32))
    return lax.fori_loop(0, (n + g - 1) // g, body, init)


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


#: :func:`zones_stage`, compiled (static: ``cfg``, ``n_slices``).
zones_program = jax.jit(zones_stage, static_argnames=("cfg", "n_slices"))
#: The distance keys of the zones, compiled (static: ``rows``).
keys_program = jax.jit(_keys_stage, static_argnames=("rows",))
#: The keys decoded into the cost's table, compiled (static: ``k``, ``field_dtype``).
pack_program = jax.jit(_pack_stage, static_argnames=("k", "field_dtype"))


def table_stage(zones, origin, terrain: Terrain, *, rows: int, field_dtype: str):
    """Stage 5: ``(table [H, W, S, K, 2], exact [K, S])`` of zone crops ``[K, S, C, C]``:
    the exact distance keys, then the decoded, interleaved table, as **two** programs.
    (In one program XLA fuses the chain of ``rows`` mins into the strided decoding of
    both table lanes and runs it once per lane, unvectorised, which is much slower.)
    Under an outer ``jit``/``vmap`` the two are traced together and fuse anyway: correct,
    only slower."""
    key, exact, code = keys_program(zones, origin, terrain, rows=rows)
    table = pack_program(key, code, terrain.cell_km, k=zones.shape[0],
                         field_dtype=field_dtype)
    return table, exact
