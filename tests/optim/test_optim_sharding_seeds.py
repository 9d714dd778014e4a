"""Sharded ``solve_many`` against an unsharded ``solve`` of each seed on its own (forced
host devices, in a subprocess: XLA_FLAGS must be set before JAX is imported)."""

import textwrap

from helpers import run_with_cpu_devices

SCRIPT = textwrap.dedent(
    """
    import json
    import jax, numpy as np
    from uah_jax import optim, testfns
    assert len(jax.devices()) == 2, jax.devices()
    lo, hi = testfns.box("sphere", 4)
    shift = testfns.default_shift("sphere", 4)
    keys = jax.random.split(jax.random.key(7), 3)  # 3 seeds on 2 devices: one padded
    out = {}
    for name in ("abc", "cts-abc"):
        cfg = dict(colony_size=8, max_iter=6, data=shift)
        b = optim.solve_many(name, keys, testfns.sphere, lo, hi, devices=2, **cfg)
        gaps, evals = [], []
        for i in range(keys.shape[0]):
            r = optim.solve(name, keys[i], testfns.sphere, lo, hi, **cfg)
            h, hb = np.asarray(r.history), np.asarray(b.history[i])
            gaps.append(float(np.max(np.abs(h - hb) / np.maximum(np.abs(h), 1e-30))))
            gaps.append(float(np.max(np.abs(np.asarray(r.best_x) - np.asarray(b.best_x[i])))))
            evals.append(int(np.asarray(r.n_evals)) == int(np.asarray(b.n_evals[i])))
        out[name] = dict(gap=max(gaps), evals=all(evals), n=int(b.best_x.shape[0]))
    print("RESULT" + json.dumps(out))
    """
)


def test_sharded_solve_many_equals_each_seed_solved_alone():
    """Catches sharding that mixes seeds up, drops or duplicates padding, or reorders keys."""
    out = run_with_cpu_devices(SCRIPT)
    for name, r in out.items():
        assert r["n"] == 3, name
        assert r["evals"], name
        assert r["gap"] < 1e-5, (name, r["gap"])
