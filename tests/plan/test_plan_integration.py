"""End to end: the optimisers plan on the path cost through the public adapters."""

import jax
import numpy as np

import uah_jax
from uah_jax import straight_line


def test_path_objective_adapters_match_the_cost():
    p = uah_jax.make_problem(uah_jax.scenarios.map1(), n_waypoints=6)
    E = 0.5 * (p.lower + p.upper)
    assert float(uah_jax.path_objective(E, p)) == float(uah_jax.path_cost(p, E))
    assert float(uah_jax.smooth_path_objective(E, p, 0.3)) == \
        float(uah_jax.smooth_path_cost(p, E, 0.3))


def test_cts_abc_then_refine_beats_the_straight_line_on_map1():
    s = uah_jax.scenarios.map1()
    p = uah_jax.make_problem(s, n_waypoints=8)
    straight = float(uah_jax.path_cost(p, straight_line(p)))
    r = uah_jax.optim.solve("cts-abc-anchored+refine", jax.random.key(1), uah_jax.path_objective,
                            p.lower, p.upper, data=p, colony_size=20, max_iter=40,
                            smooth=uah_jax.smooth_path_objective, temperature=(1.0, 0.01),
                            refine_steps=30)
    best = float(r.best_f)
    assert np.isfinite(best) and best < 0.5 * straight
    assert best == float(uah_jax.path_cost(p, r.best_x))  # reported cost is the exact cost
    t = uah_jax.cost_terms(p, r.best_x)
    assert float(t.g3) == 0.0  # no terrain collision
    assert int(r.n_grads) == 30
