"""Pictures of distance fields and of option sweeps draw exactly the arrays they are given;
notebook figures become palette PNGs of the same picture.

As in ``test_plot.py``: every check reads the drawn artists back, and the functions run
under a transfer guard that fails on any JAX computation on NumPy data.
"""

import io
from types import SimpleNamespace

import numpy as np
import pytest
from helpers import no_jax

from uah_jax.plot import compact_figures, plot_distance_fields, plot_forecast_sweep
from uah_jax.plot.notebook import figure_png
from uah_jax.plot.study import plot_sweeps
from uah_jax.plot.style import pyplot
from uah_jax.scenario import THREAT_KINDS

EXTENT = (0.0, 40.0, 0.0, 30.0)  # 41 x 31 nodes at 1 km


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    pyplot().close("all")


def _distance(k=3, s=5, seed=0):
    """Distances (km) to discs that grow over the slices, 0 inside them."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:31, :41].astype(float)
    d = np.empty((k, s, 31, 41))
    for i in range(k):
        cx, cy = rng.uniform(8, 32), rng.uniform(8, 22)
        for t in range(s):
            d[i, t] = np.maximum(np.hypot(xx - cx, yy - cy) - (1 + t), 0.0)
    return d


def test_distance_picture_shows_the_nearest_zone_distance_of_active_threats():
    d = _distance()
    active = np.array([True, False, True])
    with no_jax():
        fig = plot_distance_fields(d, np.zeros((31, 41)), EXTENT, times=np.linspace(0, 0.4, 5),
                                   radius=np.array([4.0, 4.0, 6.0]), kinds=["radar", "gun", 2],
                                   active=active, n_times=3)
    images = [a.get_images()[0] for a in fig.axes if a.get_images()]
    assert len(images) == 3
    for im, s in zip(images, (0, 2, 4)):  # first, middle and last slice
        np.testing.assert_array_equal(im.get_array(), np.minimum(d[0, s], d[2, s]))
    titles = [a.get_title() for a in fig.axes if a.get_images()]
    assert titles == ["t = 0 min", "t = 12 min", "t = 24 min"]
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    # inactive threat 2 skipped; a type code is named as in THREAT_KINDS
    assert legend == ["1: radar: d_b = R_max", f"3: {THREAT_KINDS[2]}: d_b = R_max"]
    assert images[0].get_clim() == (0.0, 12.0)  # twice the largest R_max by default


def test_sweep_picture_draws_one_line_per_value_and_a_band_over_keys():
    rng = np.random.default_rng(1)
    times = np.linspace(0.0, 1.0, 7)
    v = rng.random((3, 2, 7))  # [V, K, S]
    with no_jax():
        fig = plot_forecast_sweep(times, v, ["a", "b", "c"], kinds=["radar", "gun"],
                                  ylabel="area")
    axes = [a for a in fig.axes if a.get_visible()]
    assert len(axes) == 2
    for k, ax in enumerate(axes):
        lines = ax.get_lines()
        assert [ln.get_label() for ln in lines] == ["a", "b", "c"]
        for i, ln in enumerate(lines):
            np.testing.assert_allclose(ln.get_xdata(), 60 * times)
            np.testing.assert_allclose(ln.get_ydata(), v[i, k])
        assert not ax.collections  # no batch axis, no band
    vb = rng.random((2, 4, 2, 7))  # [V, B, K, S]
    with no_jax():
        fig = plot_forecast_sweep(times, vb, ["x", "y"], active=np.array([False, True]))
    axes = [a for a in fig.axes if a.get_visible()]
    assert len(axes) == 1 and axes[0].get_title() == "threat 2"
    for i, ln in enumerate(axes[0].get_lines()):
        np.testing.assert_allclose(ln.get_ydata(), vb[i, :, 1].mean(0))
    band = axes[0].collections[0].get_paths()[0].vertices[:, 1]
    assert band.min() == pytest.approx(vb[0, :, 1].min())
    assert band.max() == pytest.approx(vb[0, :, 1].max())


def test_sweep_picture_rejects_bad_shapes():
    with pytest.raises(ValueError, match="values"):
        plot_forecast_sweep(np.arange(3), np.zeros((2, 3)), ["a", "b"])
    with pytest.raises(ValueError, match="labels"):
        plot_forecast_sweep(np.arange(3), np.zeros((2, 1, 3)), ["a"])


def test_sensitivity_picture_draws_the_median_over_seeds():
    rng = np.random.default_rng(2)
    limits = np.array([1, 5, 25, 100, 500])
    f_limit = rng.uniform(1e3, 1e5, (5, 8))
    taus = np.array([0.1, 0.4, 0.7])
    f_tau = rng.uniform(-1.0, 1.0, (3, 4))  # not all positive: linear y
    with no_jax():
        fig = plot_sweeps({"limit": (limits, f_limit), "tau1": (taus, f_tau)})
    ax1, ax2 = fig.axes
    med = ax1.get_lines()[0]
    np.testing.assert_allclose(med.get_xdata(), limits)
    np.testing.assert_allclose(med.get_ydata(), np.median(f_limit, axis=1))
    seeds = ax1.get_lines()[1]
    assert len(seeds.get_xdata()) == f_limit.size
    assert ax1.get_xscale() == "log" and ax1.get_yscale() == "log"
    assert ax2.get_xscale() == "linear" and ax2.get_yscale() == "linear"
    assert [ax1.get_xlabel(), ax2.get_xlabel()] == ["limit", "tau1"]
    np.testing.assert_allclose(ax2.get_lines()[0].get_ydata(), np.median(f_tau, axis=1))
    with pytest.raises(ValueError, match="finals"):
        plot_sweeps({"bad": (taus, np.zeros(3))})


def test_figure_png_is_a_palette_image_of_the_figure():
    from PIL import Image

    plt = pyplot()
    fig = plt.figure(figsize=(4, 3), dpi=50)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.imshow(np.linspace(0, 1, 400).reshape(20, 20), cmap="terrain", aspect="auto")
    ax.set_axis_off()
    with no_jax():
        data = figure_png(fig, dpi=50, colors=64)
    im = Image.open(io.BytesIO(data))
    assert im.format == "PNG" and im.mode == "P"
    assert len(im.getcolors()) <= 64
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=50, bbox_inches="tight")  # as the inline backend
    full = np.asarray(Image.open(buf).convert("RGB"), float)
    assert im.size == (full.shape[1], full.shape[0]) == (210, 160)  # 4 x 3 in + 0.1 in pad
    assert np.abs(np.asarray(im.convert("RGB"), float) - full).mean() < 4.0  # same picture
    with pytest.raises(ValueError, match="colors"):
        figure_png(fig, colors=300)


def test_compact_figures_registers_the_png_formatter():
    formatters = pytest.importorskip("IPython.core.formatters")
    from matplotlib.figure import Figure

    png = formatters.PNGFormatter()
    shell = SimpleNamespace(display_formatter=SimpleNamespace(formatters={"image/png": png}))
    assert compact_figures(dpi=40, colors=16, shell=shell)
    fig = pyplot().figure(figsize=(2, 2))
    fig.add_subplot().plot([0, 1], [1, 0])
    data = png(fig)
    assert data == figure_png(fig, dpi=40, colors=16)
    assert png.lookup_by_type(Figure) is not None
    assert compact_figures() is False  # no IPython shell running here
