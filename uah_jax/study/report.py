"""Tables and pictures of a study: markdown, CSV, JSON and PNGs under the output folder.

Files (all written atomically):

* ``summary.md`` — the paper's claim first (:func:`claim_table`: ``abc`` against both
  CTS-ABC readings per problem), then per problem, one row per algorithm: success rate
  (paths; whole-path verdict, and "sampled": the verdict at the cost's points), median
  [IQR], mean ± std, best, worst, gap of the median to the best-known J, iterations to
  converge, evaluations and gradient calls, time per seed, and wins / losses in the
  Holm-corrected Mann-Whitney tests; then the skipped cells with their reasons;
* ``summary.csv`` — the same rows, every column; ``pairwise.csv`` — every pairwise test;
* ``results.json`` — settings, machine, summaries, pairwise tests, skipped cells;
* ``convergence_<problem>.png``, ``finals.png``, ``success.png``, ``paths_<problem>.png``.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from uah_jax.study.timing import write_json, write_text

__all__ = ["markdown", "write_tables", "write_pictures"]

_COLUMNS = ("problem", "algorithm", "success_rate", "sampled_success_rate", "median", "q25",
            "q75", "iqr", "mean", "std", "best", "worst", "gap", "best_known",
            "converged_median", "evals_median", "grads_median", "seconds_per_seed", "seconds",
            "compile_seconds", "evals_per_second", "n")


def _fmt(v, spec=".4g") -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    return format(v, spec)


def _wins(pairwise_rows, algo) -> tuple[int, int]:
    w = sum(1 for r in pairwise_rows if r["better"] == algo)
    lose = sum(1 for r in pairwise_rows if r["better"] is not None and r["better"] != algo
               and algo in (r["a"], r["b"]))
    return w, lose


#: The entries the paper's claim is about, against ``abc``.
CLAIM = ("cts-abc", "cts-abc-anchored")


def claim_table(result, alpha: float = 0.05) -> str:
    """The paper's claim "CTS-ABC beats ABC" as a markdown table: per problem the median
    final objective of ``abc`` and each CTS-ABC reading, and the Holm-corrected
    Mann–Whitney verdict against ``abc`` ("better" / "worse" at ``alpha``, else "tie");
    ``""`` when the study has no ``abc`` with a CTS-ABC entry beside it."""
    rows = []
    for problem, cells in result.cells.items():
        there = [a for a in CLAIM if a in cells]
        if "abc" not in cells or not there:
            continue
        pair = {frozenset((r["a"], r["b"])): r for r in result.pairwise.get(problem, [])}
        verdicts = []
        for a in CLAIM:
            r = pair.get(frozenset(("abc", a)))
            if r is None or r.get("mw_p_holm") is None:
                verdicts.append("–")
                continue
            q = float(r["mw_p_holm"])
            word = ("tie" if q >= alpha or r["better"] is None
                    else "**better**" if r["better"] == a else "worse")
            verdicts.append(f"{word} (p = {q:.2g})")
        meds = [_fmt(cells[a].summary["median"]) if a in cells else "–"
                for a in ("abc",) + CLAIM]
        rows.append(f"| {problem} | " + " | ".join(meds + verdicts) + " |")
    if not rows:
        return ""
    head = ("| problem | abc | cts-abc (printed) | cts-abc-anchored | printed vs abc (Holm p) "
            "| anchored vs abc (Holm p) |\n|---|---:|---:|---:|---|---|")
    return head + "\n" + "\n".join(rows) + "\n"


def markdown(result, settings: dict | None = None, machine_info: dict | None = None) -> str:
    """The study's summary as markdown (see the module docstring)."""
    lines = []
    if settings:
        lines.append(f"Seeds per cell: {settings['seeds']}; budget: {settings['evals']} "
                     f"evaluations per seed; base seed {settings['seed']}; paths with n = "
                     f"{settings['n_waypoints']}; functions D = {settings['dim']}"
                     f"{' (shifted optima)' if settings.get('shifted') else ''}.")
    if machine_info:
        lines.append(f"Machine: {machine_info['platform']}, {machine_info['cpus']} CPUs, "
                     f"JAX {machine_info['jax']}, devices {machine_info['devices']}.")
    claim = claim_table(result)
    if claim:
        lines += ["", "### CTS-ABC against ABC (median final objective; Holm-corrected "
                  "Mann–Whitney U, 5 %)", "", claim.rstrip("\n")]
    for problem, cells in result.cells.items():
        pair = result.pairwise.get(problem, [])
        is_path = any("success_rate" in c.summary for c in cells.values())
        lines += ["", f"### {problem}", ""]
        head = ["algorithm"] + (["success", "sampled"] if is_path else []) + [
            "median [IQR]", "mean ± std", "best", "worst"] + (["gap"] if is_path else []) + [
            "iters to converge", "evals", "grads", "ms / seed", "wins–losses"]
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + "---|" * len(head))
        order = sorted(cells, key=lambda a: (-cells[a].summary.get("success_rate", 0.0),
                                             cells[a].summary["median"]))
        for algo in order:
            s = cells[algo].summary
            w, lose = _wins(pair, algo)
            row = [algo]
            if is_path:
                row.append(f"{100 * s.get('success_rate', float('nan')):.0f} %")
                sampled = s.get("sampled_success_rate")
                row.append("–" if sampled is None else f"{100 * sampled:.0f} %")
            row += [f"{_fmt(s['median'])} [{_fmt(s['iqr'], '.3g')}]",
                    f"{_fmt(s['mean'])} ± {_fmt(s['std'], '.3g')}", _fmt(s["best"]),
                    _fmt(s["worst"])]
            if is_path:
                gap = s.get("gap")
                row.append("–" if gap is None else f"{100 * gap:+.1f} %")
            row += [_fmt(s.get("converged_median"), ".0f"), _fmt(s.get("evals_median"), ".0f"),
                    _fmt(s.get("grads_median"), ".0f"),
                    _fmt(1e3 * s["seconds_per_seed"], ".2f"), f"{w}–{lose}"]
            lines.append("| " + " | ".join(row) + " |")
        skipped = result.skipped.get(problem, {})
        if skipped:
            lines.append("")
            lines.append("Skipped: " + "; ".join(f"{a} ({why})" for a, why in skipped.items()))
    return "\n".join(lines) + "\n"


def _csv(rows, columns) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow({k: r.get(k, "") for k in columns})
    return buf.getvalue()


def write_tables(result, *, machine_info: dict, settings: dict) -> list[Path]:
    """Writes ``summary.md``, ``summary.csv``, ``pairwise.csv`` and ``results.json``."""
    out = Path(result.out)
    files = [write_text(out / "summary.md", markdown(result, settings, machine_info)),
             write_text(out / "summary.csv", _csv(result.rows(), _COLUMNS))]
    prow = [dict(problem=p, **r) for p, rows in result.pairwise.items() for r in rows]
    files.append(write_text(out / "pairwise.csv", _csv(prow, (
        "problem", "a", "b", "median_a", "median_b", "mw_u", "mw_p", "mw_p_holm",
        "wilcoxon_p", "wilcoxon_p_holm", "better"))))
    files.append(write_json(out / "results.json", dict(
        settings=settings, machine=machine_info, summary=result.rows(),
        pairwise=prow, skipped=result.skipped)))
    return files


def write_pictures(result) -> list[Path]:
    """Writes the study's pictures (:mod:`uah_jax.plot.study`) as PNGs."""
    from uah_jax.plot import study as pics
    from uah_jax.plot.style import pyplot, save_figure

    out = Path(result.out)
    files = []
    data = {p: {a: c.arrays for a, c in cs.items()} for p, cs in result.cells.items()}
    for problem, cells in data.items():
        fig = pics.plot_convergence(cells, title=f"{problem}: best-so-far vs evaluations "
                                                 "(median, IQR band)")
        files.append(Path(save_figure(fig, str(out / f"convergence_{problem}.png"))))
        pyplot().close(fig)
    if data:
        fig = pics.plot_finals(data)
        files.append(Path(save_figure(fig, str(out / "finals.png"))))
        pyplot().close(fig)
    paths = {p: cs for p, cs in data.items()
             if any("success" in arr for arr in cs.values())}
    if paths:
        fig = pics.plot_success(paths)
        files.append(Path(save_figure(fig, str(out / "success.png"))))
        pyplot().close(fig)
    from uah_jax.study.problems import get_problem

    for problem, cells in paths.items():
        sp = _problem_for_pictures(result, problem, get_problem)
        if sp is None:
            continue
        import jax

        from uah_jax.cost.problem import decode

        best = {a: np.asarray(decode(sp.problem, jax.numpy.asarray(
            arr["best_x"][int(np.argmin(arr["final"]))]))) for a, arr in cells.items()}
        fig = pics.plot_best_paths(sp.scenario, best, title=f"{problem}: best path of each "
                                                              "algorithm")
        files.append(Path(save_figure(fig, str(out / f"paths_{problem}.png"))))
        pyplot().close(fig)
    return files


def _problem_for_pictures(result, problem, get_problem):
    """The study problem behind ``problem`` (rebuilt from the name the cell was run
    with, so a scenario .json is found again), or ``None`` if it cannot be rebuilt.
    Decoding a path needs only the planes and end points, so a ``-forecast`` problem is
    rebuilt without its forecast."""
    ident = next(iter(result.cells[problem].values())).identity
    try:
        return get_problem(ident["problem"].removesuffix("-forecast"),
                           n_waypoints=ident["n_waypoints"])
    except (ValueError, OSError):
        return None
