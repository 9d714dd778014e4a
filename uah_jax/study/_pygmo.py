"""pygmo's ``bee_colony`` on the study's test functions, one seed at a time, in worker
processes (NumPy and pygmo only: this file also runs as a script, without JAX).

pygmo calls a Python fitness once per point from C++, so a seed's run is bound by the
Python interpreter and holds the GIL: threads cannot share the work, processes can.
:func:`run_seeds` splits the seeds over ``workers`` processes, each running this file
on its share; a seed's result depends on its seed only, so the split changes nothing.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import subprocess
import sys
import tempfile

import numpy as np


@contextlib.contextmanager
def quiet_stdout():
    """Silences the process's stdout (C++ code prints there: pygmo's verbose log)."""
    sys.stdout.flush()
    saved = os.dup(1)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)


def np_functions():
    """NumPy twins of :mod:`uah_jax.testfns` (same formulas, ``(x, shift)``): pygmo calls
    its fitness once per point from C++, and a JAX dispatch per point would dominate."""

    def sphere(x, s):
        z = x - s
        return float(z @ z)

    def rosenbrock(x, s):
        y = x - s + 1.0
        return float(np.sum(100.0 * (y[1:] - y[:-1] ** 2) ** 2 + (1.0 - y[:-1]) ** 2))

    def rastrigin(x, s):
        z = x - s
        return float(10.0 * z.size + np.sum(z * z - 10.0 * np.cos(2.0 * np.pi * z)))

    def griewank(x, s):
        z = x - s
        i = np.arange(1, z.size + 1)
        return float(1.0 + z @ z / 4000.0 - np.prod(np.cos(z / np.sqrt(i))))

    def ackley(x, s):
        z = x - s
        r = np.sqrt(np.mean(z * z) + 1e-30)
        return float(-20.0 * np.exp(-0.2 * r) - np.exp(np.mean(np.cos(2.0 * np.pi * z)))
                     + 20.0 + np.e)

    return dict(sphere=sphere, rosenbrock=rosenbrock, rastrigin=rastrigin, griewank=griewank,
                ackley=ackley)


class PygmoUDP:
    """A pygmo user-defined problem around a NumPy objective of one point, counting the
    evaluations: only the first ``budget`` enter the record (``best``, ``best_x`` and
    ``trace``, the best-so-far after each counted evaluation), so a run that ends
    mid-generation past the budget is read at exactly ``budget`` evaluations."""

    def __init__(self, fn, lower, upper, budget):
        self._fn, self._lo, self._hi = fn, lower, upper
        self.budget = int(budget)
        self.best, self.best_x, self.trace = np.inf, None, []

    def fitness(self, x):
        f = self._fn(x)
        if len(self.trace) < self.budget:
            if f < self.best:
                self.best, self.best_x = f, np.array(x, np.float64)
            self.trace.append(self.best)
        return [f]

    def get_bounds(self):
        return (self._lo.tolist(), self._hi.tolist())


def _one_seed(fn, shift, lo, hi, evals: int, gens: int, sn: int, seed: int):
    """``(final, best_x [D], trace [<= evals], best after each generation)``."""
    import pygmo as pg

    prob = pg.problem(PygmoUDP(lambda x: fn(np.asarray(x), shift), lo, hi, evals))
    algo = pg.algorithm(pg.bee_colony(gen=gens, seed=seed))
    algo.set_verbosity(1)  # one log line per generation, for the iterations to converge
    with quiet_stdout():
        pop = algo.evolve(pg.population(prob, size=sn, seed=seed))
    udp = pop.problem.extract(PygmoUDP)
    trace = np.asarray(udp.trace, np.float64)
    log = algo.extract(pg.bee_colony).get_log()  # (gen, fevals, best, current best)
    gen_best = np.array([trace[min(int(row[1]), len(trace)) - 1] for row in log])
    return float(udp.best), udp.best_x, trace, gen_best


def _seeds_here(task: dict) -> list:
    fn = np_functions()[task["name"]]
    return [_one_seed(fn, task["shift"], task["lower"], task["upper"], task["evals"],
                      task["gens"], task["sn"], int(s)) for s in task["seeds"]]


def run_seeds(name: str, shift, lower, upper, evals: int, gens: int, sn: int, seeds,
              workers: int = 1) -> list:
    """pygmo's ``bee_colony`` (``gen=gens``, ``SN = sn``, its default ``limit``) on test
    function ``name`` for every seed; ``workers > 1`` splits the seeds over that many
    processes (results in seed order, the same as with one).

    Returns:
        per seed ``(final, best_x [D], trace [<= evals], best after each generation)``.

    Raises:
        RuntimeError: a worker process failed (its error output is in the message).
    """
    seeds = [int(s) for s in seeds]
    base = dict(name=name, shift=np.asarray(shift, np.float64),
                lower=np.asarray(lower, np.float64), upper=np.asarray(upper, np.float64),
                evals=int(evals), gens=int(gens), sn=int(sn))
    workers = max(1, min(int(workers), len(seeds)))
    if workers == 1:
        return _seeds_here(dict(base, seeds=seeds))
    shares = [list(a) for a in np.array_split(np.asarray(seeds, np.int64), workers)]
    with tempfile.TemporaryDirectory(prefix="uah_jax_pygmo_") as tmp:
        procs = []
        for i, share in enumerate(shares):
            src, dst = os.path.join(tmp, f"task{i}.pkl"), os.path.join(tmp, f"out{i}.pkl")
            with open(src, "wb") as f:
                pickle.dump(dict(base, seeds=share), f)
            procs.append((subprocess.Popen(
                [sys.executable, os.path.abspath(__file__), src, dst],
                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE), dst))
        out = []
        try:
            for proc, dst in procs:
                _, err = proc.communicate()
                if proc.returncode != 0:
                    raise RuntimeError(f"a pygmo worker failed (exit {proc.returncode}):\n"
                                       f"{err.decode(errors='replace')[-2000:]}")
                with open(dst, "rb") as f:
                    out.extend(pickle.load(f))
        finally:
            for proc, _ in procs:  # an interrupted or failed study leaves no workers
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
    return out


if __name__ == "__main__":  # a worker: python _pygmo.py TASK.pkl OUT.pkl
    with open(sys.argv[1], "rb") as f:
        _task = pickle.load(f)
    _res = _seeds_here(_task)
    with open(sys.argv[2] + ".tmp", "wb") as f:
        pickle.dump(_res, f)
    os.replace(sys.argv[2] + ".tmp", sys.argv[2])
