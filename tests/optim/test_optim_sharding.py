"""Sharded ``solve_many`` on forced host devices (run in a subprocess: XLA_FLAGS must be
set before JAX is imported)."""

import textwrap

from helpers import run_with_cpu_devices

SCRIPT = textwrap.dedent(
    """
    import json
    import jax, jax.numpy as jnp, numpy as np
    from uah_jax import optim
    from uah_jax import testfns
    assert len(jax.devices()) == 2, jax.devices()
    lo, hi = testfns.box("sphere", 4)
    shift = testfns.default_shift("sphere", 4)
    out = {}
    for n in (5,):  # 5 seeds on 2 devices: padded to 6, padding dropped
        keys = jax.random.split(jax.random.key(0), n)
        cfg = dict(colony_size=8, max_iter=10, data=shift)
        a = optim.solve_many("abc", keys, testfns.sphere, lo, hi, **cfg)
        b = optim.solve_many("abc", keys, testfns.sphere, lo, hi, devices=2, **cfg)
        c = optim.solve_many("abc", keys, testfns.sphere, lo, hi, devices="all",
                             **cfg)
        out[n] = dict(
            shapes=[list(b.best_x.shape), list(b.history.shape), list(b.info.n_scouts.shape)],
            early=float(np.max(np.abs(np.asarray(a.history[:, :3] - b.history[:, :3])
                                      / np.asarray(a.history[:, :3])))),
            same_all=bool(np.array_equal(np.asarray(b.history), np.asarray(c.history))),
            finite=bool(np.all(np.isfinite(np.asarray(b.history)))),
        )
    print("RESULT" + json.dumps(out))
    """
)


def test_sharded_solve_many_matches_unsharded():
    out = run_with_cpu_devices(SCRIPT)
    for n in ("5",):
        r = out[n]
        assert r["shapes"] == [[int(n), 4], [int(n), 10], [int(n), 10]]
        assert r["early"] < 1e-4
        assert r["same_all"] and r["finite"]
