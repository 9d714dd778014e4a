"""The many-seed comparison study (``uah-jax bench``): problems × algorithms at an equal
evaluation budget, with statistics, pictures and resumable results.

Modules: :mod:`~uah_jax.study.problems` (problems by name),
:mod:`~uah_jax.study.algorithms` (registry entries, the planner and peers behind one
batched interface), :mod:`~uah_jax.study.stats` (summaries, Mann-Whitney / Wilcoxon with
Holm correction), :mod:`~uah_jax.study.runner` (:func:`run`: cells, resume),
:mod:`~uah_jax.study.report` (markdown, CSV, JSON, pictures) and
:mod:`~uah_jax.study.timing` (the timing, summary and atomic-JSON helpers every
benchmark script shares).
"""

from uah_jax.study.algorithms import DEFAULT_ALGORITHMS, PEERS, Batch, run_algorithm
from uah_jax.study.problems import DEFAULT_PROBLEMS, StudyProblem, get_problem
from uah_jax.study.runner import DEFAULT_EVALS, DEFAULT_SEEDS, Cell, StudyResult, run
from uah_jax.study.stats import holm, pairwise, summarise
from uah_jax.study.timing import Timing, machine, quantiles, timed, write_json, write_text

__all__ = [
    "Batch", "Cell", "DEFAULT_ALGORITHMS", "DEFAULT_EVALS", "DEFAULT_PROBLEMS",
    "DEFAULT_SEEDS", "PEERS", "StudyProblem", "StudyResult", "Timing", "get_problem", "holm",
    "machine", "pairwise", "quantiles", "run", "run_algorithm", "summarise", "timed",
    "write_json", "write_text",
]
