"""Paired statistics of the replanning strategies flown on the same worlds.

Every strategy (``"static"``, ``"predict"``, ``"replan"``, ``"static-replan"``,
``docs/model.md`` §7) flies the *same* true worlds — the same world keys, so the same true
threat tracks (Fig. 2's loop meets identical threats whatever it plans). The natural
comparison is therefore *paired*: the per-world difference of a metric between two
strategies removes the world-to-world variation (an easy world is easy for everyone),
which an unpaired test would leave in the noise.

The per-world metrics (true exposure in minutes and km, path length, replans, compute
time) are far from normal: the exposure is zero on most worlds and heavy-tailed on the
rest. So the test is the two-sided **Wilcoxon signed-rank** test of the differences
(:func:`signed_rank_test`: zero differences dropped, mid-ranks for ties, the exact null
distribution for small untied samples, else the tie-corrected normal approximation), not
a t-test; and since several strategies are compared against several baselines on one
metric, the p-values of one metric are **Holm**-corrected together
(:func:`uah_jax.study.stats.holm`, the many-seed study's correction, ``docs/model.md``
§9.3). Wins / losses / ties count the worlds where a strategy is lower / higher / within
the metric's tolerance — lower is better for every metric.

Pure NumPy (no SciPy at run time); the tests check it against ``scipy.stats.wilcoxon``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from uah_jax.study.stats import holm

__all__ = [
    "DEFAULT_METRICS", "DEFAULT_TIE_TOL", "PairedComparison", "SignedRank",
    "paired_comparison", "signed_rank_test",
]

#: The per-world metrics compared by default (those present are used), lower is better.
DEFAULT_METRICS = ("exposure_min", "exposure_km", "length_km", "replans", "compute_s")

#: Default tie tolerance per metric: two worlds' values within it are a tie (and a zero
#: difference for the signed-rank test). Exposure and length are sums of floats, so a
#: micro-unit absorbs rounding; replans are integers (0.5 separates them); compute
#: times are never equal by chance. Metrics not listed get 0.0.
DEFAULT_TIE_TOL = {"exposure_min": 1e-6, "exposure_km": 1e-6, "length_km": 1e-6,
                   "replans": 0.5, "compute_s": 0.0}

_DEFAULT_BASELINES = ("static", "predict")
_LABELS = {"exposure_min": "exposure (min)", "exposure_km": "exposure (km)",
           "length_km": "length (km)", "replans": "replans", "compute_s": "compute (s)"}
_EXACT_MAX_N = 50


class SignedRank(NamedTuple):
    """The result of :func:`signed_rank_test`.

    Attributes:
        statistic: ``min(W+, W-)``, the smaller signed-rank sum (SciPy's two-sided one).
        pvalue: two-sided p-value.
        n: the number of non-zero differences (the pairs the test uses).
        z: the normal score ``(W+ - n(n+1)/4) / sd`` (positive when ``x`` tends to be
            above ``y``; SciPy reports ``-|z|``), ``nan`` for the exact method.
        method: ``"exact"`` or ``"approx"``.
    """

    statistic: float
    pvalue: float
    n: int
    z: float
    method: str


def _midranks(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ranks 1..n of ``a`` with ties given their mean rank, and the tie-group sizes."""
    _, inverse, counts = np.unique(a, return_inverse=True, return_counts=True)
    start = np.cumsum(counts) - counts            # ranks before each group
    mid = start + (counts + 1) / 2.0
    return mid[inverse.reshape(-1)], counts


def _null_counts(n: int) -> np.ndarray:
    """Number of subsets of ``{1..n}`` with each sum ``0..n(n+1)/2``: the exact null
    distribution of W+ times ``2**n`` (every sign pattern equally likely)."""
    counts = np.zeros(n * (n + 1) // 2 + 1, np.int64)
    counts[0] = 1
    top = 0
    for r in range(1, n + 1):
        top += r
        counts[r:top + 1] += counts[:top + 1 - r].copy()
    return counts


def signed_rank_test(x, y, *, zero_tol: float = 0.0, method: str = "auto") -> SignedRank:
    """Two-sided Wilcoxon signed-rank test of the paired differences ``d = x - y``.

    Paired because ``x[i]`` and ``y[i]`` are two strategies on the same world; rank-based
    because the per-world metrics are heavy-tailed with many zeros. Differences with
    ``|d| <= zero_tol`` are dropped (Wilcoxon's treatment, SciPy's
    ``zero_method="wilcox"``); tied ``|d|`` get mid-ranks. The p-value is exact (the null
    distribution of the rank sum by dynamic programming over subsets of ranks) when at most
    50 differences remain and none of their ``|d|`` tie; otherwise it is the normal
    approximation with the tie-corrected variance
    ``n(n+1)(2n+1)/24 - sum(t^3 - t)/48`` and no continuity correction (SciPy's
    ``method="asymptotic", correction=False``). With no non-zero difference there is no
    evidence either way: ``pvalue = 1``, ``statistic = 0``.

    Args:
        x, y: ``[N]`` paired samples (finite).
        zero_tol: differences with ``|d| <= zero_tol`` count as zero (``>= 0``).
        method: ``"auto"`` (as above), ``"exact"`` (raises where the exact distribution
            does not apply: ties or more than 50 pairs) or ``"approx"``.

    Returns:
        A :class:`SignedRank`.

    Raises:
        ValueError: on shapes that differ or are not 1-D, non-finite values, a negative
            ``zero_tol`` or an unknown ``method``.

    Examples:
        >>> r = signed_rank_test([1.0, 2.0, 3.0, 4.0], [0.0, 0.0, 0.0, 0.0])
        >>> r.statistic, r.pvalue, r.method
        (0.0, 0.125, 'exact')
    """
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    if x.ndim != 1 or x.shape != y.shape:
        raise ValueError(f"`x` and `y` must be 1-D of one length (got shapes {x.shape} "
                         f"and {y.shape})")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError("`x` and `y` must be finite (found NaN or inf)")
    if not (math.isfinite(zero_tol) and zero_tol >= 0):
        raise ValueError(f"`zero_tol` (={zero_tol}) must be finite and >= 0")
    if method not in ("auto", "exact", "approx"):
        raise ValueError(f"`method` (={method!r}) must be 'auto', 'exact' or 'approx'")
    d = x - y
    d = d[np.abs(d) > zero_tol]
    n = int(d.size)
    if n == 0:
        return SignedRank(0.0, 1.0, 0, math.nan, "exact" if method != "approx" else "approx")
    ranks, ties = _midranks(np.abs(d))
    w_plus = float(np.sum(ranks[d > 0]))
    w_minus = float(np.sum(ranks[d < 0]))
    statistic = min(w_plus, w_minus)
    tied = bool(np.any(ties > 1))
    if method == "exact" and (tied or n > _EXACT_MAX_N):
        raise ValueError(f"`method='exact'` needs untied |d| and n <= {_EXACT_MAX_N} "
                         f"(n = {n}, ties = {tied})")
    if method == "exact" or (method == "auto" and not tied and n <= _EXACT_MAX_N):
        counts = _null_counts(n)
        k = int(round(w_plus))                    # integral: no ties
        total = 2.0 ** n
        cdf = float(np.sum(counts[:k + 1])) / total
        sf = float(np.sum(counts[k:])) / total
        return SignedRank(statistic, min(1.0, 2.0 * min(cdf, sf)), n, math.nan, "exact")
    mean = n * (n + 1) / 4.0
    var = n * (n + 1) * (2 * n + 1) / 24.0 - float(np.sum(ties**3 - ties)) / 48.0
    z = (w_plus - mean) / math.sqrt(var)
    pvalue = math.erfc(abs(z) / math.sqrt(2.0))   # 2 * P(Z > |z|)
    return SignedRank(statistic, min(1.0, pvalue), n, z, "approx")


# --------------------------------------------------------------------------- comparison

def _finite_or_none(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _none_to_nan(v):
    return math.nan if v is None else v


def _fmt(v: float, sig: int = 3) -> str:
    """A number in ``sig`` significant digits, fixed-point where that stays short."""
    if not math.isfinite(v):
        return "nan"
    if v == 0:
        return "0"
    mag = math.floor(math.log10(abs(v)))
    if -3 <= mag < 5:
        return f"{v:.{max(0, sig - 1 - mag)}f}"
    return f"{v:.{sig - 1}e}"


def _fmt_mean_se(mean: float, se: float) -> str:
    """``mean ± se`` with the standard error in two significant digits and the mean to
    the same decimal place."""
    if math.isfinite(mean) and math.isfinite(se) and se <= 1e-9 * max(1.0, abs(mean)):
        se = 0.0  # rounding noise of equal values (the same plan in every world)
    if not (math.isfinite(mean) and math.isfinite(se)) or se <= 0:
        return f"{_fmt(mean)} ± {_fmt(se, 2)}"
    dec = 1 - math.floor(math.log10(se))
    if dec > 6 or abs(mean) >= 1e6:
        return f"{_fmt(mean)} ± {_fmt(se, 2)}"
    dec = max(dec, 0)
    return f"{mean:.{dec}f} ± {se:.{dec}f}"


def _fmt_p(p: float) -> str:
    """``p=3e-05`` style, at most 7 characters (``p<1e-300`` for an underflowed 0)."""
    if not math.isfinite(p):
        return "p=nan"
    if p == 0:
        return "p<1e-300"
    if p < 1e-3:
        return f"p={p:.0e}"
    if p < 1e-2:
        return f"p={p:.1g}"
    return f"p={p:.2g}"


def _align(rows: list[list[str]], gap: str = "  ") -> list[str]:
    widths = [max(len(r[j]) for r in rows) for j in range(len(rows[0]))]
    out = []
    for r in rows:
        cells = [r[0].ljust(widths[0])] + [c.rjust(w) for c, w in zip(r[1:], widths[1:])]
        out.append(gap.join(cells).rstrip())
    return out


@dataclasses.dataclass(frozen=True, eq=False)
class PairedComparison:
    """Per-world metrics of several strategies on the same worlds, summarised and tested.

    Built by :func:`paired_comparison`; see there for the fields' meaning.

    Attributes:
        strategies: the strategies, in the caller's order.
        metrics: the metrics compared (lower is better).
        n_worlds: N, the number of worlds every strategy flew.
        baselines: the strategies every other one is tested against.
        tie_tol: metric -> tie tolerance used.
        summary: one dict per (strategy, metric): ``strategy``, ``metric``, ``n``,
            ``mean``, ``se``, ``std``, ``median``.
        tests: one dict per (strategy, baseline, metric), strategy != baseline:
            ``strategy``, ``baseline``, ``metric``, ``n``, ``wins``, ``losses``, ``ties``,
            ``mean_diff``, ``se_diff`` (of strategy - baseline), ``statistic``,
            ``n_nonzero``, ``z`` (of strategy - baseline: negative when the strategy
            tends to be lower; ``nan`` for an exact test), ``p``, ``p_holm``, ``method``
            (:class:`SignedRank`).
        per_world: strategy -> metric -> ``[N]`` float64 (read-only).
    """

    strategies: tuple[str, ...]
    metrics: tuple[str, ...]
    n_worlds: int
    baselines: tuple[str, ...]
    tie_tol: dict[str, float]
    summary: list[dict]
    tests: list[dict]
    per_world: dict[str, dict[str, np.ndarray]]

    def summary_row(self, strategy: str, metric: str) -> dict:
        """The summary row of ``strategy`` on ``metric``."""
        for r in self.summary:
            if r["strategy"] == strategy and r["metric"] == metric:
                return r
        raise KeyError(f"no summary for strategy {strategy!r}, metric {metric!r}")

    def comparison(self, strategy: str, baseline: str, metric: str) -> dict:
        """The test row of ``strategy`` against ``baseline`` on ``metric``."""
        for r in self.tests:
            if (r["strategy"], r["baseline"], r["metric"]) == (strategy, baseline, metric):
                return r
        raise KeyError(f"no test of {strategy!r} against {baseline!r} on {metric!r}")

    def _metrics(self, metrics) -> tuple[str, ...]:
        if metrics is None:
            return self.metrics
        metrics = tuple(metrics)
        unknown = [m for m in metrics if m not in self.metrics]
        if unknown:
            raise ValueError(f"`metrics` {unknown} not among {list(self.metrics)}")
        return metrics

    def _cells(self, metrics) -> tuple[list[str], list[list[str]], list[tuple[str, list]]]:
        """Header, summary rows and per-baseline test rows as strings."""
        header = ["strategy"] + [_LABELS.get(m, m) for m in metrics]
        summ = []
        for s in self.strategies:
            row = [s]
            for m in metrics:
                r = self.summary_row(s, m)
                row.append(_fmt_mean_se(r["mean"], r["se"]))
            summ.append(row)
        blocks = []
        for b in self.baselines:
            rows = []
            for s in self.strategies:
                if s == b:
                    continue
                row = [s]
                for m in metrics:
                    t = self.comparison(s, b, m)
                    row.append(f"{t['wins']}/{t['losses']}/{t['ties']} {_fmt_p(t['p_holm'])}")
                rows.append(row)
            blocks.append((b, rows))
        return header, summ, blocks

    def _intro(self) -> list[str]:
        return [f"{self.n_worlds} worlds, every strategy on the same ones; mean ± standard "
                "error, lower is better.",
                "Paired tests: two-sided Wilcoxon signed-rank, Holm-corrected per metric; "
                "W/L/T = worlds lower/higher/tied."]

    def table(self, metrics=None) -> str:
        """A plain-text table for a terminal: ``mean ± SE`` per strategy and metric, then
        per baseline ``W/L/T`` and the Holm-adjusted p per strategy and metric (columns
        aligned; under 120 characters wide for the default metrics)."""
        metrics = self._metrics(metrics)
        header, summ, blocks = self._cells(metrics)
        rows = [header] + summ + [r for _, brow in blocks for r in brow]
        aligned = _align(rows)
        width = max(len(line) for line in aligned)
        lines = self._intro() + ["", aligned[0], "-" * width, *aligned[1:1 + len(summ)]]
        k = 1 + len(summ)
        for b, brow in blocks:
            lines += ["", f"paired against {b}:", *aligned[k:k + len(brow)]]
            k += len(brow)
        return "\n".join(lines)

    def markdown(self, metrics=None) -> str:
        """The same as :meth:`table`, as Markdown tables (for README / BENCHMARKS)."""
        metrics = self._metrics(metrics)
        header, summ, blocks = self._cells(metrics)

        def md(head, rows):
            out = ["| " + " | ".join(head) + " |",
                   "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
            out += ["| " + " | ".join(r) + " |" for r in rows]
            return out

        lines = [" ".join(self._intro()), "", *md(header, summ)]
        for b, brow in blocks:
            lines += ["", f"Paired against `{b}` (W/L/T, Holm p):", "",
                      *md([f"vs {b}"] + header[1:], brow)]
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able (lists, floats; NaN -> ``None``): ``json.dumps(allow_nan=False)``
        accepts it and :meth:`from_dict` reads it back."""
        def clean(rows):
            return [{k: _finite_or_none(v) for k, v in r.items()} for r in rows]

        return {
            "strategies": list(self.strategies),
            "metrics": list(self.metrics),
            "n_worlds": int(self.n_worlds),
            "baselines": list(self.baselines),
            "tie_tol": {k: float(v) for k, v in self.tie_tol.items()},
            "summary": clean(self.summary),
            "tests": clean(self.tests),
            "per_world": {s: {m: [float(v) for v in a] for m, a in ms.items()}
                          for s, ms in self.per_world.items()},
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> PairedComparison:
        """Inverse of :meth:`to_dict`."""
        def restore(rows):
            return [{k: _none_to_nan(v) for k, v in r.items()} for r in rows]

        return cls(strategies=tuple(d["strategies"]), metrics=tuple(d["metrics"]),
                   n_worlds=int(d["n_worlds"]), baselines=tuple(d["baselines"]),
                   tie_tol={k: float(v) for k, v in d["tie_tol"].items()},
                   summary=restore(d["summary"]), tests=restore(d["tests"]),
                   per_world=_frozen_arrays(d["per_world"]))


def _frozen_arrays(per_world) -> dict[str, dict[str, np.ndarray]]:
    out = {}
    for s, ms in per_world.items():
        out[s] = {}
        for m, a in ms.items():
            arr = np.array(a, np.float64)
            arr.setflags(write=False)
            out[s][m] = arr
    return out


def _se(a: np.ndarray) -> float:
    return float(np.std(a, ddof=1) / math.sqrt(a.size)) if a.size > 1 else 0.0


def paired_comparison(per_world: Mapping[str, Mapping[str, Any]], *,
                      baselines: Sequence[str] | None = None,
                      metrics: Sequence[str] | None = None,
                      tie_tol: Mapping[str, float] | None = None) -> PairedComparison:
    """Summarise and test per-world metrics of strategies flown on the same worlds.

    Per strategy and metric: n, mean, standard error (``std(ddof=1) / sqrt(n)``, 0 for
    n = 1), std and median. Per strategy against each baseline (strategy != baseline)
    and metric: wins (strategy lower by more than the metric's tie tolerance), losses,
    ties, the mean per-world difference ± its standard error, and the two-sided Wilcoxon
    signed-rank p (:func:`signed_rank_test`, differences within the tie tolerance dropped
    as zeros, so wins + losses is the test's n) — paired because world ``i`` carries the
    same true threats for every strategy. The p-values of one metric are Holm-adjusted
    together over every distinct pair of strategies tested (a pair of two baselines,
    e.g. static vs predict, is one test shown in both orientations and counted once).

    Args:
        per_world: ``{strategy: {metric: [N] values}}``, the same N and the same world
            order for every strategy (e.g. ``exposure_min``, ``exposure_km``,
            ``length_km``, ``replans``, ``compute_s``).
        baselines: the strategies to test against; ``None``: those of
            ``("static", "predict")`` present. Named ones must be present.
        metrics: the metrics to compare; ``None``: those of :data:`DEFAULT_METRICS`
            present in ``per_world`` (then every strategy must have each).
        tie_tol: metric -> tolerance, overriding :data:`DEFAULT_TIE_TOL`
            (``exposure_min`` 1e-6 min, ``exposure_km`` 1e-6 km, ``length_km`` 1e-6 km,
            ``replans`` 0.5, ``compute_s`` 0.0; any other metric 0.0). Entries for
            metrics not compared are ignored.

    Returns:
        A :class:`PairedComparison` (``table()``, ``markdown()``, ``to_dict()``).

    Raises:
        ValueError: no strategy; a strategy missing a metric; arrays not 1-D, of
            different lengths or empty; NaN or inf values; an unknown baseline; a
            negative tolerance; no metric to compare.
    """
    if not isinstance(per_world, Mapping) or not per_world:
        raise ValueError("`per_world` must be a non-empty mapping strategy -> "
                         "{metric: [N] values}")
    strategies = tuple(per_world)
    for s in strategies:
        if not isinstance(per_world[s], Mapping):
            raise ValueError(f"`per_world[{s!r}]` must be a mapping metric -> [N] values "
                             f"(got {type(per_world[s]).__name__})")
    if metrics is None:
        present = set().union(*(set(per_world[s]) for s in strategies))
        metrics = tuple(m for m in DEFAULT_METRICS if m in present)
        if not metrics:
            raise ValueError(f"`per_world` has none of the default metrics "
                             f"{list(DEFAULT_METRICS)}; pass `metrics`")
    else:
        metrics = tuple(metrics)
        if not metrics:
            raise ValueError("`metrics` must name at least one metric")
    arrays: dict[str, dict[str, np.ndarray]] = {s: {} for s in strategies}
    n_worlds = None
    for s in strategies:
        for m in metrics:
            if m not in per_world[s]:
                raise ValueError(f"strategy {s!r} has no metric {m!r} "
                                 f"(it has {sorted(per_world[s])})")
            a = np.asarray(per_world[s][m], np.float64)
            if a.ndim != 1 or a.size == 0:
                raise ValueError(f"`per_world[{s!r}][{m!r}]` must be a non-empty 1-D "
                                 f"array (got shape {a.shape})")
            if not np.all(np.isfinite(a)):
                bad = np.flatnonzero(~np.isfinite(a))
                raise ValueError(f"`per_world[{s!r}][{m!r}]` has NaN or inf at world(s) "
                                 f"{bad[:10].tolist()}")
            if n_worlds is None:
                n_worlds = a.size
                first = (s, m)
            elif a.size != n_worlds:
                raise ValueError(f"`per_world[{s!r}][{m!r}]` has {a.size} worlds, "
                                 f"`per_world[{first[0]!r}][{first[1]!r}]` {n_worlds}: "
                                 "every strategy must fly the same worlds")
            arrays[s][m] = a
    if baselines is None:
        baselines = tuple(b for b in _DEFAULT_BASELINES if b in strategies)
    else:
        baselines = tuple(baselines)
        unknown = [b for b in baselines if b not in strategies]
        if unknown:
            raise ValueError(f"`baselines` {unknown} not among the strategies "
                             f"{list(strategies)}")
    tol = {m: float(DEFAULT_TIE_TOL.get(m, 0.0)) for m in metrics}
    for m, v in (tie_tol or {}).items():
        if m in tol:
            tol[m] = float(v)
    for m, v in tol.items():
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"`tie_tol[{m!r}]` (={v}) must be finite and >= 0")

    summary = []
    for s in strategies:
        for m in metrics:
            a = arrays[s][m]
            summary.append(dict(strategy=s, metric=m, n=int(a.size), mean=float(np.mean(a)),
                                se=_se(a), std=float(np.std(a, ddof=1)) if a.size > 1 else 0.0,
                                median=float(np.median(a))))

    pairs = [(s, b) for b in baselines for s in strategies if s != b]
    tests = []
    for m in metrics:
        done: dict[frozenset, tuple[SignedRank, str]] = {}   # pair -> (test, its x)
        rows = []
        for s, b in pairs:
            d = arrays[s][m] - arrays[b][m]
            pair = frozenset((s, b))
            if pair not in done:
                done[pair] = (signed_rank_test(arrays[s][m], arrays[b][m], zero_tol=tol[m]), s)
            r, x = done[pair]
            rows.append(dict(strategy=s, baseline=b, metric=m, n=int(d.size),
                             wins=int(np.sum(d < -tol[m])), losses=int(np.sum(d > tol[m])),
                             ties=int(np.sum(np.abs(d) <= tol[m])),
                             mean_diff=float(np.mean(d)), se_diff=_se(d),
                             statistic=r.statistic, n_nonzero=r.n,
                             z=r.z if x == s else -r.z, p=r.pvalue, p_holm=math.nan,
                             method=r.method))
        pair_list = list(done)
        adjusted = dict(zip(pair_list, holm([done[k][0].pvalue for k in pair_list])))
        for row in rows:
            row["p_holm"] = float(adjusted[frozenset((row["strategy"], row["baseline"]))])
        tests.extend(rows)

    return PairedComparison(strategies=strategies, metrics=metrics, n_worlds=int(n_worlds),
                            baselines=baselines, tie_tol=tol, summary=summary, tests=tests,
                            per_world=_frozen_arrays(arrays))
