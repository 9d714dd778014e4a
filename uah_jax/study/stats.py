"""Statistics of a study: per-cell summaries and pairwise tests between algorithms.

Per (problem, algorithm) cell: median, IQR, mean ± std, best and worst final value over
the seeds; for paths the success rate (feasible and clear, :func:`uah_jax.assess`) and
the gap of the median to the best-known J; iterations to converge; time per seed.

Between every pair of algorithms on a problem: the two-sided Mann-Whitney U test of the
final values, and, because every algorithm runs the same seeds (keys), the two-sided
Wilcoxon signed-rank test of the per-seed differences; p-values Holm-corrected per
problem and per test. These use ``scipy.stats`` (the ``bench`` and ``dev`` extras); without
SciPy the tests are skipped and the summaries still computed.
"""

from __future__ import annotations

import itertools

import numpy as np

from uah_jax.study.timing import quantiles

__all__ = ["summarise", "pairwise", "holm"]


def summarise(final, *, success=None, best_known=None, converged_at=None,
              seconds=None) -> dict:
    """Summary of one cell.

    Args:
        final: ``[N]`` final objective values.
        success: ``[N]`` bool, or ``None`` (test functions).
        best_known: the problem's best-known value, or ``None``.
        converged_at: ``[N]`` iterations to converge, or ``None``.
        seconds: wall time of the batch, s, or ``None``.

    Returns:
        A flat dict: ``median``, ``q25``, ``q75``, ``iqr``, ``mean``, ``std``, ``best``,
        ``worst``, ``n``, and where given ``success_rate``, ``gap`` (median / best-known
        - 1), ``converged_median``, ``seconds_per_seed``.
    """
    final = np.asarray(final, np.float64)
    q = quantiles(final)
    out = dict(median=q["median"], q25=q["q25"], q75=q["q75"], iqr=q["iqr"], mean=q["mean"],
               std=q["std"], best=q["min"], worst=q["max"], n=q["n"])
    if success is not None:
        out["success_rate"] = float(np.mean(np.asarray(success, bool)))
    if best_known is not None and np.isfinite(best_known) and best_known != 0:
        out["gap"] = float(q["median"] / best_known - 1.0)
    if converged_at is not None:
        out["converged_median"] = float(np.median(np.asarray(converged_at)))
    if seconds is not None:
        out["seconds_per_seed"] = float(seconds) / max(len(final), 1)
    return out


def holm(pvalues) -> np.ndarray:
    """Holm's step-down adjusted p-values (same order as given; NaNs stay NaN)."""
    p = np.asarray(pvalues, np.float64)
    out = np.full_like(p, np.nan)
    ok = ~np.isnan(p)
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        return out
    order = idx[np.argsort(p[idx], kind="stable")]
    m = order.size
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        out[i] = running
    return out


def pairwise(finals: dict[str, np.ndarray]) -> list[dict]:
    """Pairwise tests between the algorithms of one problem.

    Args:
        finals: algorithm -> ``[N]`` final values on the same seeds.

    Returns:
        One dict per unordered pair: ``a``, ``b``, ``median_a``, ``median_b``,
        ``mw_u``, ``mw_p``, ``mw_p_holm``, ``wilcoxon_p``, ``wilcoxon_p_holm``
        (``nan`` without SciPy or where a test is undefined), and ``better``: the name
        with the lower median when ``mw_p_holm < 0.05``, else ``None``.
    """
    try:
        from scipy import stats
    except ImportError:  # pragma: no cover - scipy is in the dev and bench extras
        stats = None
    rows = []
    for a, b in itertools.combinations(sorted(finals), 2):
        xa, xb = np.asarray(finals[a], np.float64), np.asarray(finals[b], np.float64)
        row = dict(a=a, b=b, median_a=float(np.median(xa)), median_b=float(np.median(xb)),
                   mw_u=np.nan, mw_p=np.nan, wilcoxon_p=np.nan)
        if stats is not None:
            res = stats.mannwhitneyu(xa, xb, alternative="two-sided")
            row["mw_u"], row["mw_p"] = float(res.statistic), float(res.pvalue)
            if xa.shape == xb.shape and np.any(xa != xb):
                row["wilcoxon_p"] = float(stats.wilcoxon(xa, xb).pvalue)
        rows.append(row)
    for test in ("mw_p", "wilcoxon_p"):
        adj = holm([r[test] for r in rows])
        for r, v in zip(rows, adj):
            r[test + "_holm"] = float(v)
    for r in rows:
        sig = r["mw_p_holm"] < 0.05
        r["better"] = (r["a"] if r["median_a"] < r["median_b"] else r["b"]) if sig else None
    return rows
