"""Pictures of a many-seed study (matplotlib only; takes the cells' NumPy arrays).

* :func:`plot_convergence` — best-so-far against evaluations per algorithm: the median
  over seeds as a line, the interquartile range as a band (log scale when positive);
* :func:`plot_finals` — final values per algorithm as box plots, one panel per problem;
* :func:`plot_success` — success rates (feasible and clear) per algorithm and map;
* :func:`plot_best_paths` — the best path of each algorithm over the terrain.
"""

from __future__ import annotations

import numpy as np

from uah_jax.plot._style import THREAT_CYCLE, pyplot

__all__ = ["plot_convergence", "plot_finals", "plot_success", "plot_best_paths"]


def _colour(i: int) -> str:
    return THREAT_CYCLE[i % len(THREAT_CYCLE)]


def plot_convergence(cells: dict, *, title: str | None = None, fig=None):
    """Median and IQR band of the best-so-far curves.

    Args:
        cells: algorithm -> arrays with ``curve [N, G]`` and ``grid [G]`` (evaluations).
        title: figure title.
        fig: a figure to draw into.

    Returns:
        The matplotlib ``Figure``; line ``i`` is the median curve of the ``i``-th
        algorithm in ``cells`` order, over ``grid``.
    """
    plt = pyplot()
    if fig is None:
        fig = plt.figure(figsize=(8, 5), constrained_layout=True)
    ax = fig.add_subplot(1, 1, 1)
    positive = True
    for i, (algo, arr) in enumerate(cells.items()):
        curve = np.asarray(arr["curve"], np.float64)
        grid = np.asarray(arr["grid"], np.float64)
        finite = np.where(np.isfinite(curve), curve, np.nan)
        q25, q50, q75 = np.nanpercentile(finite, [25, 50, 75], axis=0)
        positive &= bool(np.all(q25[np.isfinite(q25)] > 0))
        ax.plot(grid, q50, color=_colour(i), lw=1.8, label=algo)
        ax.fill_between(grid, q25, q75, color=_colour(i), alpha=0.18, lw=0)
    if positive:
        ax.set_yscale("log")
    ax.set_xlabel("objective evaluations")
    ax.set_ylabel("best-so-far objective")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    ax.set_title(title or "convergence", fontsize=10)
    return fig


def plot_finals(problems: dict, *, fig=None):
    """Box plots of the final values, one panel per problem.

    Args:
        problems: problem -> algorithm -> arrays with ``final [N]``.
        fig: a figure to draw into.

    Returns:
        The matplotlib ``Figure``.
    """
    plt = pyplot()
    n = len(problems)
    ncol = min(3, n)
    nrow = int(np.ceil(n / ncol))
    if fig is None:
        fig = plt.figure(figsize=(5.2 * ncol, 4.2 * nrow), constrained_layout=True)
    for k, (problem, cells) in enumerate(problems.items()):
        ax = fig.add_subplot(nrow, ncol, k + 1)
        names = list(cells)
        data = [np.asarray(cells[a]["final"], np.float64) for a in names]
        kw = dict(showfliers=True, flierprops=dict(markersize=2))
        try:  # matplotlib >= 3.10 spells it orientation=, tick_labels=
            ax.boxplot(data, orientation="horizontal", tick_labels=names, **kw)
        except TypeError:
            ax.boxplot(data, vert=False, labels=names, **kw)
        if all(np.all(d > 0) for d in data):
            ax.set_xscale("log")
        ax.tick_params(labelsize=7)
        ax.set_title(problem, fontsize=9)
        ax.set_xlabel("final objective", fontsize=8)
        ax.grid(alpha=0.3, axis="x")
    return fig


def plot_success(problems: dict, *, fig=None):
    """Success rates (feasible and clear) per algorithm, grouped by map problem.

    Args:
        problems: problem -> algorithm -> arrays with ``success [N]`` (bool).
        fig: a figure to draw into.

    Returns:
        The matplotlib ``Figure``; bar heights are the success rates in percent.
    """
    plt = pyplot()
    algos = sorted({a for cells in problems.values() for a in cells})
    if fig is None:
        fig = plt.figure(figsize=(max(7.0, 0.9 * len(algos) * len(problems) / 2 + 4), 4.5),
                         constrained_layout=True)
    ax = fig.add_subplot(1, 1, 1)
    width = 0.8 / max(len(problems), 1)
    x = np.arange(len(algos))
    for k, (problem, cells) in enumerate(problems.items()):
        rate = [100.0 * float(np.mean(cells[a]["success"])) if a in cells and "success"
                in cells[a] else np.nan for a in algos]
        ax.bar(x + (k - (len(problems) - 1) / 2) * width, rate, width, label=problem,
               color=_colour(k))
    ax.set_xticks(x, algos, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(0, 105)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    ax.set_title("plans that are feasible and clear of every threat's R_max", fontsize=10)
    return fig


def plot_best_paths(scenario, paths: dict, *, title: str | None = None, fig=None):
    """The best path of each algorithm over the scenario (map and altitude profile).

    Args:
        scenario: the :class:`~uah_jax.Scenario`.
        paths: algorithm -> waypoints ``[n+2, 3]`` (NumPy).
        title: figure title.
        fig: a figure to draw into.

    Returns:
        The matplotlib ``Figure`` (see :func:`uah_jax.plot.plot_scenario`).
    """
    from uah_jax.plot.scenario import plot_scenario

    return plot_scenario(scenario, paths=list(paths.values()), labels=list(paths),
                         title=title, fig=fig)
