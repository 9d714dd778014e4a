"""The forecast's particle tracks against a hand loop of the motion step (sec. 3.2):
the time each step sees (eq. 16's Xi_i = t (1 - Pi_i) / T under ``speed_model="paper"``),
the draws, and the parameters the forecast builds."""

import jax
import jax.numpy as jnp
import numpy as np

import uah_jax
from uah_jax.scenario import Scenario, TerrainSpec, Threat
from uah_jax.threats import motion

DT = 1.0 / 30.0


def _scenario():
    return Scenario(name="small", bounds=(0.0, 60.0, 0.0, 60.0, 0.0, 1000.0),
                    start=(1.0, 30.0, 600.0), target=(59.0, 30.0, 600.0), cell_km=1.0,
                    terrain=TerrainSpec(style="map1", seed=1),
                    threats=(Threat("radar", 20.0, 25.0, heading_deg=45.0, speed_kmh=8.0),
                             Threat("gun", 40.0, 35.0, heading_deg=180.0, speed_kmh=12.0,
                                    intention=2)))


_one = jax.jit(jax.vmap(motion.step_with_uniform, in_axes=(0, 0, None, None, None)))


def _hand_tracks(s, key, t0, n_slices, particles, freeze_t=False):
    """Tracks [K, S, P] by a Python loop over threats and steps (the draws are one
    uniform per (step, threat, particle), drawn at once from the forecast's key)."""
    terrain = s.terrain_model()
    u = jax.random.uniform(key, (n_slices - 1, len(s.threats), particles), jnp.float32)
    t_total = t0 + (n_slices - 1) * DT
    out = []
    for k, th in enumerate(s.threats):
        prm = motion.step_params(s.motion[th.kind], th.intention, dt=DT, t_total=t_total,
                                 flat_deg=0.5, lookahead_km=s.cell_km, slope_block=True,
                                 speed_model="paper")
        f = jnp.float32
        st = motion.ThreatState(jnp.full(particles, f(th.x)), jnp.full(particles, f(th.y)),
                                jnp.full(particles, int(th.heading_deg // 45), jnp.int32),
                                jnp.full(particles, f(th.speed_kmh)))
        rows = [st]
        for i in range(n_slices - 1):
            t = f(t0) + f(0 if freeze_t else i) * f(DT)
            st, _ = _one(u[i, k], st, prm, terrain, t)
            rows.append(st)
        out.append(jax.tree.map(lambda *a: jnp.stack(a), *rows))
    return jax.tree.map(lambda *a: np.asarray(jnp.stack(a)), *out)


def test_forecast_tracks_match_a_hand_loop_fed_each_step_time():
    """Catches the simulation loop freezing t at t0 (or another step time) in eq. 16."""
    s = _scenario()
    key, t0, particles = jax.random.key(3), 0.4, 32
    fc = uah_jax.forecast(key, s, t0=t0, horizon_h=0.5, particles=particles, dt_h=DT,
                          speed_model="paper", crop_cells=40, distance_rows=24, check=False)
    n_slices = int(np.asarray(fc.times).shape[0])
    assert n_slices == 16
    hand = _hand_tracks(s, key, t0, n_slices, particles)
    got = jax.tree.map(np.asarray, fc.tracks)
    np.testing.assert_array_equal(got.heading, hand.heading)
    for name in ("x", "y", "speed"):
        np.testing.assert_allclose(getattr(got, name), getattr(hand, name), rtol=1e-5,
                                   atol=1e-4, err_msg=name)
    # The check has teeth: with t frozen at t0 the speeds differ.
    frozen = _hand_tracks(s, key, t0, n_slices, particles, freeze_t=True)
    assert np.max(np.abs(frozen.speed - hand.speed)) > 0.05
