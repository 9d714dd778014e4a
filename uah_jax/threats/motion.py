"""One step of the stochastic ground-threat motion model (paper sec. 3.2.1–3.2.2).

A threat's state is its position (x, y) km, its compass heading index h in 0..7
(multiples of 45°, counter-clockwise from +x) and its speed v km/h. One step of length
``dt`` hours:

1. **Candidates** k in (-2, -1, 0, +1, +2): headings (h + k) mod 8, i.e. straight,
   ±45°, ±90° (alpha_2 = 2 alpha_1, Fig. 4). For each, the signed terrain slope theta_k
   of the ground line over one look-ahead step ``L = max(v dt, lookahead_km)``.
2. **Keep-heading probability** p = Pi_i · Pi_v · Pi_t (eq. 3): Pi_i is the intention
   factor C_1 or C_2 (Table 1), Pi_v = tau_1 if v >= v_mean else tau_2 (eqs. 6–8), and
   Pi_t the terrain factor of the *straight-ahead* candidate (eqs. 10, 11): with
   ``frac = |theta_0| / sum_k |theta_k|`` over the five candidates,

   ============  ======================  ======================
   |theta_0|     intention 1 (eq. 10)    intention 2 (eq. 11)
   ============  ======================  ======================
   <= flat       zeta                    1 - zeta
   <= max slope  (1 - zeta)(1 - frac)    zeta (1 - frac)
   > max slope   0                       0
   ============  ======================  ======================

   "flat" is ``|theta| <= flat_deg`` (0.5° by default; the paper's ``|theta| = 0``
   never holds on a real height map). Reading: eqs. 10–11 give Pi_t for the candidate
   the threat is *keeping*, so only theta_0 enters p; the other candidates' slopes
   enter through the denominator and through slope blocking below.
3. **Turn probabilities** (eq. 2): (1 - p)/3 for ±45°, (1 - p)/6 for ±90°.
4. **Slope blocking** (extension, ``slope_block``, on by default): a candidate with
   ``|theta_k| > max slope`` gets probability 0 and the rest are renormalised; if all five
   are blocked the threat stays where it is, heading and speed unchanged.
5. **Roulette** (eq. 12): one uniform u in [0, 1) against the cumulative probabilities
   in the order k = -2, -1, 0, +1, +2.
6. **Position** (eq. 16, typo ``y = x + ...`` fixed): ``x += v cos(h' pi/4) dt``,
   ``y += v sin(h' pi/4) dt`` with the *previous* speed v (eq. 16's ``v_t``) and the new
   heading h'; z is the terrain height. A step that would leave the map is replaced by
   staying in place and turning 180° (h' + 4).
7. **Speed** (eqs. 13–16), switch ``speed_model``. A turn of k·45° first sets
   ``v1 = v (1 - |k| pi/4 / pi)`` (the paper's "reduced according to the turning
   angle"); a straight step keeps ``v1 = v`` (eq. 13). Eq. 14 accelerates a threat
   slower than v_mean, ``v' = v1 + Gamma (v_mean - v1)`` with ``Gamma = Xi_i Xi_t``
   (eq. 15) and ``Xi_t = (pi - atan(dh_km / (v dt))) / pi`` (eq. 16) using the previous
   speed v (eq. 16 is circular as printed) and the height change of the step taken.

   * ``"recover"`` (default): the acceleration acts on *every* step, after the turn
     slow-down ("at the end of a turning manoeuvre ... the ground threat will perform
     an acceleration manoeuvre"), with ``Xi_i = 1 - Pi_i`` (no time ramp). The mean
     speed then stays near 0.6–0.85 v_mean.
   * ``"paper"``: the literal reading: acceleration only on straight steps, with
     ``Xi_i = min(t_next / T, 1) (1 - Pi_i)``. Here ``t_next = t + dt`` is the time at
     the end of the step (the paper's "current update step" t counts from 1) and T is
     ``params.t_total`` (the paper's "total simulation steps"; t/T is the same ratio in
     hours). Threats turn on 55–84 % of steps with Table 3's values, so their speed
     collapses to a few km/h within ~10 steps while t/T is near 0.

   Speed is clipped to ``[0, 2 v_mean]``. A threat that turns back at the map edge
   keeps the speed of its chosen candidate.

Everything is a pure function of ``(key, state, params, terrain, t)``: one step jits, a
trajectory is a ``lax.scan`` and particles/threats are ``vmap`` (see
:mod:`uah_jax.threats.forecast`).

:func:`step_with_uniform`'s optional keywords ``turn_factor``, ``toward`` and ``chase``
bend steps 3 and 5 for a true world that moves unlike the forecast's model
(:mod:`uah_jax.mission.world`); left at ``None`` they change nothing.

References: Wang et al., eqs. 2–16, Tables 1 and 3.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from uah_jax._checks import check_choice, check_float, check_int
from uah_jax.scenario import MotionParams, Scenario
from uah_jax.terrain import Terrain
from uah_jax.threats.slots import threat_slots

__all__ = [
    "ThreatState", "StepParams", "StepInfo", "step", "step_with_uniform", "step_params",
    "initial_states", "TURNS", "SPEED_MODELS",
]

#: The speed update readings of eqs. 13-16 (see the module docstring).
SPEED_MODELS = ("recover", "paper")
#: The candidate turns k (in units of 45°), in the roulette order of eq. 12.
TURNS = (-2, -1, 0, 1, 2)
_TURNS = np.asarray(TURNS, np.int32)
# cos / sin of the 8 compass headings (exact zeros at 90°, 180°, 270°).
_COS8 = np.round(np.cos(np.arange(8) * np.pi / 4), 15).astype(np.float32)
_SIN8 = np.round(np.sin(np.arange(8) * np.pi / 4), 15).astype(np.float32)


class ThreatState(NamedTuple):
    """Kinematic state of one threat (or of a batch: any common shape).

    Attributes:
        x, y: position, km.
        heading: int32 compass index 0..7 (heading = index · 45°, counter-clockwise from +x).
        speed: km/h.
    """

    x: jnp.ndarray
    y: jnp.ndarray
    heading: jnp.ndarray
    speed: jnp.ndarray


class StepParams(NamedTuple):
    """Dynamic per-threat parameters of :func:`step` (arrays, so sweeps can ``vmap``).

    Build with :func:`step_params`. All fields are scalars for one threat (or share a
    leading batch shape).

    Attributes:
        pi_i: intention factor Pi_i = C_1 or C_2 of the threat's type (Table 1).
        intention: int32, 1 or 2 (selects eq. 10 or eq. 11).
        tau1, tau2: speed factors (eqs. 6–8).
        zeta: terrain factor (eqs. 10, 11).
        max_slope: maximum climbing angle, rad.
        mean_speed: v_mean, km/h.
        dt: step length, h.
        t_total: T of eq. 16's Xi_i, h (end of the simulated horizon).
        flat: flat-terrain threshold, rad (0.5° by default).
        lookahead_km: minimal look-ahead length for the slopes, km.
        slope_block: bool; block candidates steeper than ``max_slope`` (extension).
        mobile: bool; ``False`` holds the threat where it is (a static threat).
        recover: bool; ``True`` for ``speed_model="recover"`` (see module docstring).
    """

    pi_i: jnp.ndarray
    intention: jnp.ndarray
    tau1: jnp.ndarray
    tau2: jnp.ndarray
    zeta: jnp.ndarray
    max_slope: jnp.ndarray
    mean_speed: jnp.ndarray
    dt: jnp.ndarray
    t_total: jnp.ndarray
    flat: jnp.ndarray
    lookahead_km: jnp.ndarray
    slope_block: jnp.ndarray
    mobile: jnp.ndarray
    recover: jnp.ndarray


class StepInfo(NamedTuple):
    """Diagnostics of one step.

    Attributes:
        turn: int32 chosen turn k in -2..2 (0 when all candidates were blocked).
        probs: ``[5]`` candidate probabilities after blocking/renormalisation (order of
            :data:`TURNS`); all zero when every candidate was blocked.
        p: keep-heading probability of eq. 3 (before blocking).
        slopes: ``[5]`` signed candidate slopes theta_k, rad.
        bounced: bool; the step would have left the map (stayed, turned 180°).
    """

    turn: jnp.ndarray
    probs: jnp.ndarray
    p: jnp.ndarray
    slopes: jnp.ndarray
    bounced: jnp.ndarray


def step_params(motion: MotionParams, intention: int, *, dt: float, t_total: float,
                flat_deg: float = 0.5, lookahead_km: float = 0.0, slope_block: bool = True,
                mobile: bool = True, speed_model: str = "recover") -> StepParams:
    """:class:`StepParams` of one threat from its type's Table 3 row.

    Args:
        motion: the type's :class:`~uah_jax.scenario.MotionParams`
            (e.g. ``scenario.motion["radar"]``).
        intention: 1 or 2.
        dt: step length, h (> 0).
        t_total: horizon T for Xi_i (eq. 16), h (> 0).
        flat_deg: |slope| at or below which terrain counts as flat, degrees.
        lookahead_km: minimal look-ahead for the candidate slopes, km (the look-ahead is
            ``max(v dt, lookahead_km)``; use the terrain cell so a slow threat still
            sees the terrain at the grid's resolution).
        slope_block: block candidates steeper than the type's max slope (extension).
        mobile: ``False`` makes :func:`step` the identity (a static threat).
        speed_model: ``"recover"`` (default: a threat below its mean speed accelerates
            on every step, eq. 14 with ``Xi_i = 1 - Pi_i``) or ``"paper"`` (only on
            straight steps, with eq. 16's ramp ``Xi_i = t (1 - Pi_i) / T``); see the
            module docstring.

    Raises:
        ValueError: for a bad ``intention``, ``dt``, ``t_total``, ``flat_deg``,
            ``lookahead_km`` or ``speed_model``.
    """
    check_choice("speed_model", speed_model, SPEED_MODELS)
    check_int("intention", intention, 1, 2)
    check_float("dt", dt, 0.0, lo_open=True)
    check_float("t_total", t_total, 0.0, lo_open=True)
    if not check_float("flat_deg", flat_deg, 0.0) < motion.max_slope_deg:
        raise ValueError(f"`flat_deg` (={flat_deg!r}) must be in [0, max_slope_deg="
                         f"{motion.max_slope_deg})")
    check_float("lookahead_km", lookahead_km, 0.0)
    return jax.tree.map(jnp.asarray, _step_params_np(
        motion, intention, dt=dt, t_total=t_total, flat_deg=flat_deg,
        lookahead_km=lookahead_km, slope_block=slope_block, mobile=mobile,
        speed_model=speed_model))


def _step_params_np(motion: MotionParams, intention: int, *, dt: float, t_total: float,
                    flat_deg: float = 0.5, lookahead_km: float = 0.0,
                    slope_block: bool = True, mobile: bool = True,
                    speed_model: str = "recover") -> StepParams:
    """:func:`step_params` as NumPy scalars, unvalidated (the forecast stacks K of them
    on the host and moves them to the device once)."""
    f = np.float32
    return StepParams(
        pi_i=f(motion.c1 if intention == 1 else motion.c2),
        intention=np.int32(intention), tau1=f(motion.tau1),
        tau2=f(motion.tau2), zeta=f(motion.zeta), max_slope=f(math.radians(motion.max_slope_deg)),
        mean_speed=f(motion.mean_speed_kmh), dt=f(dt), t_total=f(t_total),
        flat=f(math.radians(flat_deg)), lookahead_km=f(lookahead_km),
        slope_block=np.bool_(bool(slope_block)), mobile=np.bool_(bool(mobile)),
        recover=np.bool_(speed_model == "recover"))


def initial_states(scenario: Scenario, pad_to: int | None = None) -> ThreatState:
    """The scenario's threats as a batched :class:`ThreatState` ``[K]``.

    A threat's ``speed_kmh=None`` becomes its type's mean speed; padded slots (``pad_to``)
    sit at the map's lower-left corner with speed 0.

    Raises:
        ValueError: if ``pad_to`` is smaller than the number of threats.
    """
    slots = threat_slots(scenario, pad_to)
    return ThreatState(jnp.asarray(slots.x), jnp.asarray(slots.y), jnp.asarray(slots.heading),
                       jnp.asarray(slots.speed))


def _terrain_factor(abs0, sum_abs, params: StepParams):
    """Pi_t of the straight-ahead candidate (eqs. 10, 11)."""
    frac = abs0 / jnp.where(sum_abs > 0, sum_abs, 1.0)
    zeta = params.zeta
    one = params.intention == 1
    flat_val = jnp.where(one, zeta, 1.0 - zeta)
    slope_val = jnp.where(one, 1.0 - zeta, zeta) * (1.0 - frac)
    return jnp.where(abs0 <= params.flat, flat_val,
                     jnp.where(abs0 <= params.max_slope, slope_val, 0.0))


def step_with_uniform(u, state: ThreatState, params: StepParams, terrain: Terrain, t, *,
                      turn_factor=None, toward=None, chase=None):
    """:func:`step` with its one uniform draw ``u`` in [0, 1) given (for batched RNG).

    The keywords bend the model for a *true* world that moves differently from the one
    the forecast assumes (:mod:`uah_jax.mission.world`, ``docs/model.md``); left at
    ``None`` they add no operation, so the model's steps are unchanged bit for bit.

    Args:
        u, state, params, terrain, t: as for :func:`step`.
        turn_factor: scales the turn probability ``1 - p`` of eqs. 2–3, clipped to
            [0, 1] (the keep probability becomes its complement): ``< 1`` keeps headings
            longer than the model, ``> 1`` turns more often. A factor of 1 reproduces the
            model exactly.
        toward: a point ``[2]`` (x, y km), e.g. the helicopter. Where ``chase`` holds,
            the threat takes, instead of eq. 12's roulette, the candidate whose direction
            is closest to its bearing to the point (largest projection on it), among the
            candidates not slope-blocked; then it moves as the model moves (eq. 16, the
            map-edge rule, the speed update). All blocked, or the point exactly at the
            threat: the roulette's outcome stands.
        chase: bool, whether this step chases ``toward`` (default: always, when
            ``toward`` is given).

    Returns:
        ``(new_state, info)``: a :class:`ThreatState` and a :class:`StepInfo`
        (``info.p`` and ``info.probs`` are those after ``turn_factor``; ``info.turn``
        the turn taken, chased or drawn).
    """
    x, y, h, v = state
    f32 = jnp.float32
    turns = jnp.asarray(_TURNS)
    cand = jnp.mod(h + turns, 8)  # [5]
    cos8, sin8 = jnp.asarray(_COS8), jnp.asarray(_SIN8)
    look = jnp.maximum(v * params.dt, params.lookahead_km)
    cx, sx = cos8[cand], sin8[cand]
    slopes = terrain.slope_between(x, y, x + look * cx, y + look * sx)  # [5] rad
    absl = jnp.abs(slopes)
    pi_t = _terrain_factor(absl[2], jnp.sum(absl), params)
    pi_v = jnp.where(v >= params.mean_speed, params.tau1, params.tau2)
    p = params.pi_i * pi_v * pi_t
    q = 1.0 - p
    if turn_factor is not None:
        # q in [0, 1], so q * 1 = q and p stays p exactly for a factor of 1.
        q_new = jnp.clip(q * turn_factor, 0.0, 1.0)
        p = jnp.where(q_new == q, p, 1.0 - q_new)
        q = q_new
    raw = jnp.stack([q / 6.0, q / 3.0, p, q / 3.0, q / 6.0])
    allowed = jnp.logical_or(~params.slope_block, absl <= params.max_slope)
    w = jnp.where(allowed, raw, 0.0)
    cum = jnp.cumsum(w)
    total = cum[-1]
    stuck = total <= 0
    cum_n = cum / jnp.where(stuck, 1.0, total)
    idx = jnp.minimum(jnp.sum((cum_n <= u).astype(jnp.int32)), 4)
    if toward is not None:
        dx, dy = toward[0] - x, toward[1] - y
        gain = jnp.where(allowed, cx * dx + sx * dy, -jnp.inf)  # |d| cos(angle to bearing)
        go = (dx * dx + dy * dy) > 0
        if chase is not None:
            go = go & chase
        idx = jnp.where(go, jnp.argmax(gain).astype(idx.dtype), idx)
    probs = jnp.where(stuck, 0.0, w / jnp.where(stuck, 1.0, total))
    turn = jnp.where(stuck, 0, turns[idx])
    h_new = jnp.mod(h + turn, 8)
    nx = x + v * cos8[h_new] * params.dt
    ny = y + v * sin8[h_new] * params.dt
    hh, ww = terrain.heights.shape
    x_max = terrain.x_min + (ww - 1) * terrain.cell_km
    y_max = terrain.y_min + (hh - 1) * terrain.cell_km
    outside = (nx < terrain.x_min) | (nx > x_max) | (ny < terrain.y_min) | (ny > y_max)
    bounce = outside & ~stuck
    nx = jnp.where(outside | stuck, x, nx)
    ny = jnp.where(outside | stuck, y, ny)
    h_new = jnp.where(bounce, jnp.mod(h_new + 4, 8), h_new)
    # Speed (eqs. 13–16).
    dh_km = (terrain.height(nx, ny) - terrain.height(x, y)) * 1e-3
    xi_t = (math.pi - jnp.arctan2(dh_km, v * params.dt)) / math.pi
    frac_t = jnp.minimum((t + params.dt) / params.t_total, 1.0)
    xi_i = frac_t * (1.0 - params.pi_i)
    accel = v + xi_i * xi_t * (params.mean_speed - v)
    straight = turn == 0
    slowed = v * (1.0 - jnp.abs(turn).astype(f32) / 4.0)
    v_paper = jnp.where(straight, jnp.where(v < params.mean_speed, accel, v), slowed)
    # "recover": after the turn slow-down (none on a straight step), accelerate by eq. 14
    # with Gamma = (1 - Pi_i) Xi_t on every step.
    v1 = jnp.where(straight, v, slowed)
    v_rec = jnp.where(v1 < params.mean_speed,
                      v1 + (1.0 - params.pi_i) * xi_t * (params.mean_speed - v1), v1)
    v_new = jnp.where(params.recover, v_rec, v_paper)
    v_new = jnp.where(stuck, v, jnp.clip(v_new, 0.0, 2.0 * params.mean_speed))
    new = ThreatState(nx, ny, h_new.astype(jnp.int32), v_new.astype(f32))
    mob = params.mobile
    new = jax.tree.map(lambda a, b: jnp.where(mob, a, b), new, state)
    info = StepInfo(jnp.where(mob, turn, 0).astype(jnp.int32), probs, p, slopes,
                    bounce & mob)
    return new, info


def step(key, state: ThreatState, params: StepParams, terrain: Terrain, t):
    """One motion step of one threat (see the module docstring for every rule).

    Args:
        key: a typed PRNG key (``jax.random.key``); one uniform is drawn (eq. 12).
        state: the threat's :class:`ThreatState` (scalars).
        params: its :class:`StepParams` (from :func:`step_params`).
        terrain: the :class:`~uah_jax.Terrain`; the map is the terrain's node rectangle.
        t: time (h) at the start of the step (for Xi_i of eq. 16).

    Returns:
        ``(new_state, info)``: the :class:`ThreatState` after ``params.dt`` hours and a
        :class:`StepInfo`. ``vmap`` over keys/states/params for many particles.

    Examples:
        >>> import jax, uah_jax
        >>> from uah_jax.threats import motion
        >>> sc = uah_jax.scenarios.map1()
        >>> s0 = jax.tree.map(lambda a: a[0], motion.initial_states(sc))
        >>> prm = motion.step_params(sc.motion["radar"], 1, dt=1 / 30, t_total=2.0)
        >>> s1, info = motion.step(jax.random.key(0), s0, prm, sc.terrain_model(), 0.0)

    References: eqs. 2–16 of the paper; `docs/model.md`.
    """
    u = jax.random.uniform(key, (), jnp.float32)
    return step_with_uniform(u, state, params, terrain, t)
