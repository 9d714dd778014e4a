"""One ordinary motion step by hand (eq. 16, second: position; eq. 16, first: the time
ramp of Xi_i under ``speed_model="paper"``), for every compass heading and turn."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from uah_jax.scenario import MotionTable
from uah_jax.terrain import Terrain
from uah_jax.threats import motion

TABLE = MotionTable()
_FLAT = Terrain.from_array(np.full((41, 41), 300.0, np.float32), 1.0)


def _state(heading, speed):
    f = jnp.float32
    return motion.ThreatState(f(20.0), f(20.0), jnp.int32(heading), f(speed))


@pytest.mark.parametrize("heading", range(8))
@pytest.mark.parametrize("u", [0.02, 0.3, 0.5, 0.7, 0.98])
def test_position_after_one_step_by_hand(heading, u):
    """Catches cos and sin swapped (or the old heading used) in the position update."""
    prm = motion.step_params(TABLE["gun"], 1, dt=0.1, t_total=1.0)
    new, info = motion.step_with_uniform(jnp.float32(u), _state(heading, 30.0), prm, _FLAT,
                                         0.0)
    h_new = (heading + int(info.turn)) % 8
    ang = math.radians(45.0 * h_new)
    assert int(new.heading) == h_new
    assert float(new.x) == pytest.approx(20.0 + 30.0 * math.cos(ang) * 0.1, abs=1e-5)
    assert float(new.y) == pytest.approx(20.0 + 30.0 * math.sin(ang) * 0.1, abs=1e-5)


def test_the_uniforms_reach_every_turn():
    """Guards the test above: its draws cover all five candidates (eq. 12's order)."""
    prm = motion.step_params(TABLE["gun"], 1, dt=0.1, t_total=1.0)
    turns = [int(motion.step_with_uniform(jnp.float32(u), _state(0, 30.0), prm, _FLAT,
                                          0.0)[1].turn) for u in (0.02, 0.3, 0.5, 0.7, 0.98)]
    assert turns == [-2, -1, 0, 1, 2]


@pytest.mark.parametrize("t", [0.0, 0.4, 1.5, 3.0])
def test_paper_speed_ramp_follows_the_step_time(t):
    """Catches eq. 16's Xi_i = t (1 - Pi_i) / T with t ignored, off by a step, or uncapped."""
    T, dt, v = 2.0, 0.1, 10.0
    mp = TABLE["radar"]
    prm = motion.step_params(mp, 1, dt=dt, t_total=T, speed_model="paper")
    new, info = motion.step_with_uniform(jnp.float32(0.5), _state(0, v), prm, _FLAT, t)
    assert int(info.turn) == 0  # u = 0.5 always falls in the keep interval [q/2, q/2 + p)
    ramp = min((t + dt) / T, 1.0)
    expect = v + ramp * (1.0 - mp.c1) * 1.0 * (mp.mean_speed_kmh - v)  # Xi_t = 1 on flat
    assert float(new.speed) == pytest.approx(expect, abs=1e-5)


def test_roulette_never_takes_a_blocked_candidate_at_the_ends_of_u():
    """Catches eq. 12's roulette comparing cum < u (u = 0 then takes a blocked -90 deg)."""
    # 700 m per km along y: +-90 deg candidates climb 35 deg (> radar's 30: blocked),
    # +-45 deg ones 26 deg (allowed); east is flat.
    y, x = np.mgrid[:41, :41].astype(np.float32)
    terrain = Terrain.from_array(500.0 + 700.0 * (y - 20.0), 1.0)
    prm = motion.step_params(TABLE["radar"], 1, dt=0.1, t_total=1.0)
    st = _state(0, 30.0)
    lo, info = motion.step_with_uniform(jnp.float32(0.0), st, prm, terrain, 0.0)
    np.testing.assert_allclose(np.asarray(info.probs)[[0, 4]], 0.0)
    assert int(info.turn) == -1
    hi, info = motion.step_with_uniform(jnp.float32(1.0 - 2.0**-24), st, prm, terrain, 0.0)
    assert int(info.turn) == 1
