"""The many-seed study: problems × algorithms at an equal budget, resumable, with tables.

:func:`run` runs every (problem, algorithm) cell — all seeds of a cell in one compiled
batch, sharded over ``devices`` when given — and writes each finished cell atomically
to ``out/cells/`` (``<problem>__<algorithm>.npz`` with the raw per-seed finals, curves,
best points and counts, and a ``.json`` beside it with the cell's identity and summary)
as soon as it is done. Rerunning the same command skips the cells whose identity (problem,
algorithm, seeds, budget, sizes, base seed) matches a stored one, so an interrupted
study loses at most the cell it was running, and a finished study reproduces its
tables without recomputing. The seeds are ``jax.random.split(jax.random.key(seed), N)``
for every algorithm, so they pair across algorithms and do not depend on the number of
devices.

Several hosts: start the same command on each host with ``jax.distributed.initialize()``
and a disjoint ``--algos`` or ``--problems`` slice (or ``cells=`` subset) into one
shared ``out`` folder; the cell files merge by name, and a final run on any host with
the full lists finds every cell done and writes the combined tables.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uah_jax._checks import check_int
from uah_jax._io import atomic_write
from uah_jax.study import algorithms as _algos
from uah_jax.study import problems as _problems
from uah_jax.study import stats as _stats
from uah_jax.study.timing import machine, write_json, write_text

__all__ = ["StudyResult", "Cell", "run", "DEFAULT_EVALS", "DEFAULT_SEEDS"]

DEFAULT_EVALS = 20_000
DEFAULT_SEEDS = 100
_VERSION = 2  # 2: path cells judged by the whole-path verdict (sampled kept beside)


@dataclasses.dataclass
class Cell:
    """One finished (problem, algorithm) cell.

    Attributes:
        problem, algorithm: names.
        identity: what the cell was computed from (compared on resume).
        summary: :func:`uah_jax.study.stats.summarise` of the seeds, plus evaluations,
            gradient calls and times.
        arrays: ``final [N]``, ``curve [N, G]``, ``grid [G]``, ``best_x [N, D]``,
            ``n_evals [N]``, ``n_grads [N]``, ``converged_at [N]`` and, for paths,
            ``success [N]``, ``feasible``, ``clear`` and ``sampled_success`` (the
            verdict at the cost's sample points only).
    """

    problem: str
    algorithm: str
    identity: dict
    summary: dict
    arrays: dict


@dataclasses.dataclass
class StudyResult:
    """What :func:`run` returns (and writes under ``out``).

    Attributes:
        cells: ``{problem: {algorithm: Cell}}`` of the cells that ran or were loaded.
        skipped: ``{problem: {algorithm: reason}}`` for cells that cannot run here.
        pairwise: ``{problem: [row, ...]}`` from :func:`uah_jax.study.stats.pairwise`.
        out: the output folder.
        files: the tables and pictures written.
    """

    cells: dict
    skipped: dict
    pairwise: dict
    out: Path | None
    files: list

    def rows(self) -> list[dict]:
        """One flat dict per cell: problem, algorithm and its summary."""
        return [dict(problem=p, algorithm=a, **c.summary)
                for p, cells in self.cells.items() for a, c in cells.items()]


def _identity(problem: str, algorithm: str, seeds: int, evals: int, seed: int,
              n_waypoints: int, dim: int, shifted: bool) -> dict:
    return dict(version=_VERSION, problem=problem, algorithm=algorithm, seeds=int(seeds),
                evals=int(evals), seed=int(seed), n_waypoints=int(n_waypoints), dim=int(dim),
                shifted=bool(shifted))


def _cell_paths(out: Path, problem: str, algorithm: str) -> tuple[Path, Path]:
    stem = f"{problem}__{algorithm}".replace("/", "_").replace("+", "_plus_")
    return out / "cells" / f"{stem}.json", out / "cells" / f"{stem}.npz"


def _save_cell(out: Path, cell: Cell) -> None:
    """The ``.npz`` first, then the ``.json`` (which marks the cell done), each atomic."""
    jpath, npath = _cell_paths(out, cell.problem, cell.algorithm)
    atomic_write(npath, lambda fh: np.savez(fh, **cell.arrays), make_parents=True)
    digest = hashlib.sha256(npath.read_bytes()).hexdigest()
    write_json(jpath, dict(identity=cell.identity, summary=cell.summary, npz_sha256=digest))


def _load_cell(out: Path, identity: dict) -> Cell | None:
    jpath, npath = _cell_paths(out, identity["problem"], identity["algorithm"])
    if not (jpath.exists() and npath.exists()):
        return None
    try:
        meta = json.loads(jpath.read_text())
        if meta.get("identity") != identity:
            return None
        if hashlib.sha256(npath.read_bytes()).hexdigest() != meta.get("npz_sha256"):
            return None
        with np.load(npath, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, KeyError):
        return None
    return Cell(identity["problem"], identity["algorithm"], identity, meta["summary"], arrays)



def _compute_cell(problem, algorithm: str, keys, evals: int, identity: dict, devices,
                  chunk_size) -> Cell:
    from uah_jax.plan import assess_many

    batch = _algos.run_algorithm(algorithm, problem, keys, evals, devices=devices,
                                 chunk_size=chunk_size)
    arrays = dict(final=batch.final, curve=batch.curve, grid=batch.grid, best_x=batch.best_x,
                  n_evals=batch.n_evals, n_grads=batch.n_grads,
                  converged_at=batch.converged_at)
    success = None
    if problem.is_path:
        a = assess_many(problem.problem, batch.best_x)
        success = np.asarray(a.success)
        arrays["success"] = success
        arrays["feasible"] = np.asarray(a.feasible)
        arrays["clear"] = np.asarray(a.clear)
        arrays["sampled_success"] = np.asarray(a.sampled_success)
    best = problem.optimum if problem.optimum is not None else _problems.best_known(
        problem.name)
    summary = _stats.summarise(batch.final, success=success, best_known=best,
                               converged_at=batch.converged_at, seconds=batch.seconds)
    summary.update(evals_median=float(np.median(batch.n_evals)),
                   grads_median=float(np.median(batch.n_grads)),
                   seconds=float(batch.seconds), compile_seconds=float(batch.compile_seconds),
                   evals_per_second=float(np.sum(batch.n_evals) / max(batch.seconds, 1e-12)),
                   best_known=best)
    if success is not None:
        summary["sampled_success_rate"] = float(np.mean(arrays["sampled_success"]))
    return Cell(problem.name, algorithm, identity, summary, arrays)


def _progress(msg: str, stream) -> None:
    if stream is not None:
        print(msg, file=stream, flush=True)


def run(problems: Sequence[str] = _problems.DEFAULT_PROBLEMS,
        algorithms: Sequence[str] = _algos.DEFAULT_ALGORITHMS, *, seeds: int = DEFAULT_SEEDS,
        evals: int = DEFAULT_EVALS, out: str | os.PathLike | None = "uah_bench",
        seed: int = 0, n_waypoints: int = 20, dim: int = 30, shifted: bool = True,
        devices: Any = None, chunk_size: int | None = None, pictures: bool = True,
        progress=sys.stderr) -> StudyResult:
    """Runs (or resumes) a study and writes its tables and pictures.

    Args:
        problems: problem names (:func:`uah_jax.study.problems.get_problem`).
        algorithms: algorithm names (:data:`uah_jax.study.algorithms.DEFAULT_ALGORITHMS`).
        seeds: seeds per cell (one compiled batch).
        evals: the equal evaluation budget per seed.
        out: output folder (cells, tables, pictures); ``None`` keeps everything in
            memory (no resume).
        seed: base seed of the keys.
        n_waypoints: n of the path problems. dim: D of the test functions.
        shifted: shift the test functions' optima (default; the printed CTS-ABC is
            origin-biased).
        devices: shard each batch of seeds over devices
            (:func:`uah_jax.optim.solve_many`): ``None``, ``"all"``, an int or devices.
        chunk_size: seeds per ``lax.map`` chunk inside a batch (bounded memory).
        pictures: write the pictures.
        progress: a text stream for progress lines (``None``: quiet).

    Returns:
        :class:`StudyResult`.

    Raises:
        ValueError: an unknown problem or algorithm, or a bad size.
    """
    import jax

    check_int("seeds", seeds, 1)
    check_int("evals", evals, 3 * _algos.SN)
    known = set(_algos.DEFAULT_ALGORITHMS)
    bad = [a for a in algorithms if a not in known]
    if bad:
        raise ValueError(f"unknown algorithm(s) {bad}; known: {list(_algos.DEFAULT_ALGORITHMS)}")
    for p in problems:  # names first, before any long work
        if p not in _problems.DEFAULT_PROBLEMS and not p.endswith(".json"):
            raise ValueError(f"unknown problem {p!r}; known: "
                             f"{list(_problems.DEFAULT_PROBLEMS) + ['<scenario>.json']}")
    out = None if out is None else Path(out)
    keys = jax.random.split(jax.random.key(seed), seeds)
    cells: dict = {}
    skipped: dict = {}
    total = len(problems) * len(algorithms)
    done = 0
    t_start = time.perf_counter()
    for pname in problems:
        problem = None
        for algo in algorithms:
            done += 1
            ident = _identity(pname, algo, seeds, evals, seed, n_waypoints, dim, shifted)
            label = f"[{done}/{total}] {pname} x {algo}"
            cached = _load_cell(out, ident) if out is not None else None
            if cached is None and problem is None:
                problem = _problems.get_problem(pname, n_waypoints=n_waypoints, dim=dim,
                                                shifted=shifted)
            if cached is not None:
                cells.setdefault(cached.problem, {})[algo] = cached
                _progress(f"{label}: done before, loaded", progress)
                continue
            why = _algos.available(algo, problem)
            if why is not None:
                skipped.setdefault(problem.name, {})[algo] = why
                _progress(f"{label}: skipped ({why})", progress)
                continue
            _progress(f"{label}: {seeds} seeds x {evals} evaluations ...", progress)
            cell = _compute_cell(problem, algo, keys, evals, ident, devices, chunk_size)
            if out is not None:
                _save_cell(out, cell)
            cells.setdefault(cell.problem, {})[algo] = cell
            s = cell.summary
            extra = f", success {100 * s['success_rate']:.0f} %" if "success_rate" in s else ""
            _progress(f"{label}: median {s['median']:.4g}{extra}, "
                      f"{1e3 * s['seconds_per_seed']:.1f} ms/seed "
                      f"(elapsed {time.perf_counter() - t_start:.0f} s)", progress)
    pair = {p: _stats.pairwise({a: c.arrays["final"] for a, c in cs.items()})
            for p, cs in cells.items() if len(cs) > 1}
    result = StudyResult(cells, skipped, pair, out, [])
    if out is not None:
        from uah_jax.study import report

        result.files.extend(report.write_tables(result, machine_info=machine(),
                                                settings=dict(seeds=seeds, evals=evals,
                                                              seed=seed,
                                                              n_waypoints=n_waypoints,
                                                              dim=dim, shifted=shifted)))
        if pictures:
            result.files.extend(report.write_pictures(result))
        write_text(out / "files.txt", "\n".join(str(f) for f in result.files) + "\n")
    return result
