"""Pictures of a many-seed study (matplotlib only; takes the cells' NumPy arrays).

* :func:`plot_convergence` — best-so-far against evaluations per algorithm: the median
  over seeds as a line, the interquartile range as a band (log scale when positive);
* :func:`plot_finals` — final values per algorithm as box plots, one panel per problem;
* :func:`plot_success` — success rates (feasible and clear) per algorithm and map;
* :func:`plot_best_paths` — the best path of each algorithm over the terrain;
* :func:`plot_sweeps` — final values against a swept option (median, IQR band, seeds).
"""

from __future__ import annotations

import numpy as np

from uah_jax.plot.style import THREAT_CYCLE, pyplot

__all__ = ["plot_convergence", "plot_finals", "plot_success", "plot_best_paths", "plot_sweeps"]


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


def plot_sweeps(sweeps: dict, *, ylabel: str = "final objective", title: str | None = None,
                fig=None):
    """Final values against a swept option, one panel per sweep.

    Each panel shows every seed's final value as a dot, the median over seeds as a line
    and the interquartile range as a band. The y axis is logarithmic when every value
    is positive; the x axis when the swept values are positive and span a factor of 50
    or more.

    Args:
        sweeps: x-axis label -> ``(values [V], finals [V, N])``: the swept values and
            the final objective of ``N`` seeds at each (e.g. from a ``jax.vmap`` over
            ``tau1``, nested over keys).
        ylabel: y-axis label of the first panel.
        title: figure title.
        fig: a figure to draw into.

    Returns:
        The matplotlib ``Figure``: one axes per sweep, in ``sweeps`` order, whose first
        line is the median over seeds against the swept values.

    Raises:
        ValueError: if ``finals`` is not ``[V, N]`` for ``V`` swept values.
    """
    plt = pyplot()
    n = max(len(sweeps), 1)
    if fig is None:
        fig = plt.figure(figsize=(4.0 * n + 0.4, 3.6), constrained_layout=True)
    axes = fig.subplots(1, n, squeeze=False)[0]
    for i, (ax, (name, (values, finals))) in enumerate(zip(axes, sweeps.items())):
        x = np.asarray(values, np.float64).reshape(-1)
        f = np.asarray(finals, np.float64)
        if f.ndim != 2 or f.shape[0] != x.shape[0]:
            raise ValueError(f"sweep {name!r}: `finals` must be [V, N] with V = {x.shape[0]}, "
                             f"got shape {f.shape}")
        finite = np.where(np.isfinite(f), f, np.nan)
        q25, q50, q75 = np.nanpercentile(finite, [25, 50, 75], axis=1)
        colour = _colour(i)
        ax.plot(x, q50, "-o", color=colour, lw=1.8, ms=4, label="median")
        ax.fill_between(x, q25, q75, color=colour, alpha=0.2, lw=0, label="IQR")
        ax.plot(np.repeat(x, f.shape[1]), f.reshape(-1), ".", color="k", ms=2.5, alpha=0.45,
                label="seeds")
        if np.all(finite[np.isfinite(finite)] > 0):
            ax.set_yscale("log")
        if np.all(x > 0) and x.max() / x.min() >= 50:
            ax.set_xscale("log")
        ax.set_xlabel(name, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        if i == 0:
            ax.set_ylabel(ylabel, fontsize=8)
            ax.legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig
