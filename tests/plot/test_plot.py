"""Pictures draw the library's data: paths, threats, zones, probabilities and tracks.

Every check reads the drawn artists back (line vertices, images, patches) and compares
them with the arrays passed in or with the library (``zone_boundary``, ``Terrain.height``).
Plot functions get NumPy arrays and must not run JAX: they run under a transfer guard
that fails on any host-to-device copy.
"""

import os
import subprocess
import sys
from types import SimpleNamespace

import jax
import numpy as np
import pytest
from helpers import no_jax
from matplotlib.colors import LogNorm

import uah_jax
from uah_jax.plot import (
    THREAT_COLOURS,
    forecast_figures,
    plot_diffusion_sequence,
    plot_particle_tracks,
    plot_scenario,
    plot_zone_boundaries,
)
from uah_jax.plot.style import ground_height, pyplot, save_figure
from uah_jax.scenario import THREAT_KINDS, Scenario, TerrainSpec, Threat
from uah_jax.threats.zones import zone_boundary

EXTENT = (0.0, 40.0, 0.0, 30.0)  # 41 x 31 nodes at 1 km


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    pyplot().close("all")


@pytest.fixture(scope="module")
def small():
    sc = Scenario(name="small", bounds=(0.0, 40.0, 0.0, 30.0, 0.0, 1000.0),
                  start=(2.0, 3.0, 400.0), target=(38.0, 27.0, 450.0), cell_km=1.0,
                  terrain=TerrainSpec(style="map1", seed=3),
                  threats=(Threat("radar", 10.0, 20.0, radius_km=6.0),
                           Threat("gun", 30.0, 8.0, heading_deg=90.0, radius_km=4.0),
                           Threat("radar", 25.0, 25.0, radius_km=3.0)))
    sc.heights()  # cached before any guard
    return sc


def _zones(seed=0, k=3, s=4):
    rng = np.random.default_rng(seed)
    z = np.zeros((k, s, 31, 41), bool)
    for i in range(k):
        for t in range(s):
            cy, cx, r = rng.integers(5, 26), rng.integers(5, 36), 2 + t
            yy, xx = np.mgrid[:31, :41]
            z[i, t] = (yy - cy) ** 2 + (xx - cx) ** 2 <= r * r
    z[0, -1, 0, :6] = True  # touches the map edge: edge counts as outside
    return z


def test_colours_cover_the_threat_kinds():
    assert tuple(THREAT_COLOURS) == THREAT_KINDS


def test_zone_boundary_numpy_and_jax_agree():
    z = _zones()
    with no_jax():
        b = zone_boundary(z)
    assert isinstance(b, np.ndarray) and b.dtype == bool and b.shape == z.shape
    bj = zone_boundary(jax.numpy.asarray(z))
    assert isinstance(bj, jax.Array)
    np.testing.assert_array_equal(b, np.asarray(bj))
    np.testing.assert_array_equal(np.asarray(jax.jit(zone_boundary)(z)), b)
    assert not np.any(b & ~z)
    assert b[0, -1, 0, :6].all()  # cells on the map edge are boundary cells


def test_ground_height_matches_the_library_terrain(small):
    rng = np.random.default_rng(1)
    x = rng.uniform(-5.0, 45.0, 400)  # beyond the border too: clamped like the library
    y = rng.uniform(-5.0, 35.0, 400)
    with no_jax():
        g = ground_height(small.heights(), x, y, x_min=0.0, y_min=0.0, cell_km=1.0)
    ref = np.asarray(small.terrain_model().height(x, y))
    np.testing.assert_allclose(g, ref, rtol=1e-5, atol=1e-3)


def test_plot_scenario_draws_the_given_paths_and_threats(small):
    problem = uah_jax.make_problem(small, n_waypoints=6)
    E = uah_jax.straight_line(problem)
    wp = np.asarray(uah_jax.decode(problem, E))
    wiggle = wp + np.array([0.0, 2.0, 50.0]) * np.sin(np.arange(len(wp)))[:, None]
    with no_jax():
        fig = plot_scenario(small, paths=[wp, wiggle], labels=["straight", "wiggle"])
    ax, prof = fig.axes[0], fig.axes[1]
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    for lab, p in (("straight", wp), ("wiggle", wiggle)):
        np.testing.assert_array_equal(lines[lab].get_xydata(), p[:, :2])
    # Threats: an R_max circle per threat at its position, coloured by type.
    rings = [c for c in ax.patches if not c.get_fill()]
    assert [(c.center, c.radius) for c in rings] == [((t.x, t.y), t.radius_km)
                                                    for t in small.threats]
    from matplotlib.colors import to_rgba

    assert [c.get_edgecolor() for c in rings] == [to_rgba(THREAT_COLOURS[t.kind])
                                                  for t in small.threats]
    # Profile: the path's altitudes at its waypoints (every 11th sample), the floor
    # terrain + H_safe at S and T from the library's terrain.
    plines = {ln.get_label(): ln for ln in prof.get_lines()}
    z = plines["straight"].get_ydata()
    np.testing.assert_allclose(z[::11], wp[:, 2])
    dist = plines["straight"].get_xdata()
    np.testing.assert_allclose(dist[::11], np.concatenate(
        [[0.0], np.cumsum(np.hypot(*np.diff(wp[:, :2], axis=0).T))]), rtol=1e-6)
    floor = plines["terrain + H_safe"].get_ydata()
    terrain = small.terrain_model()
    for i, pt in ((0, small.start), (-1, small.target)):
        assert floor[i] == pytest.approx(float(terrain.height(pt[0], pt[1]))
                                         + small.uah.h_safe, abs=1e-3)


def test_plot_scenario_rejects_bad_paths(small):
    with pytest.raises(ValueError, match=r"paths\[0\]"):
        plot_scenario(small, paths=[np.zeros((3, 2))])
    with pytest.raises(ValueError, match="labels"):
        plot_scenario(small, paths=[np.zeros((3, 3))], labels=["a", "b"])


def test_zone_picture_draws_the_library_boundary_cells():
    zones = _zones()
    heights = np.zeros((31, 41))
    with no_jax():
        fig = plot_zone_boundaries(zones, heights, EXTENT, kinds=["radar", "gun", 0],
                                   active=np.array([True, False, True]),
                                   starts=np.array([[5.0, 5.0], [6.0, 6.0], [7.0, 7.0]]),
                                   headings_deg=np.array([0.0, 90.0, 180.0]),
                                   radius=np.array([3.0, 3.0, 3.0]))
    drawn = {ln.get_gid(): ln for a in fig.axes for ln in a.get_lines() if ln.get_gid()}
    assert sorted(drawn) == ["zone-boundary-0", "zone-boundary-2"]  # inactive skipped
    expected = zone_boundary(zones[:, -1])
    for k in (0, 2):
        xy = drawn[f"zone-boundary-{k}"].get_xydata()
        cells = {(int(round(y)), int(round(x))) for x, y in xy}  # 1 km nodes from 0
        assert len(cells) == len(xy)
        assert cells == set(zip(*np.nonzero(expected[k])))


def test_diffusion_picture_shows_the_given_probabilities():
    rng = np.random.default_rng(2)
    prob = rng.random((2, 7, 31, 41)) * _zones(k=2, s=7)
    times = np.linspace(0.0, 0.6, 7)
    with no_jax():
        fig = plot_diffusion_sequence(prob, times, EXTENT, n_times=3, kinds=["gun", "radar"])
    images = [a.get_images()[0] for a in fig.axes if a.get_images()]
    assert len(images) == 2 * 3
    for n, im in enumerate(images):
        k, s = divmod(n, 3)
        np.testing.assert_array_equal(im.get_array(), prob[k, [0, 3, 6][s]])
    titles = [a.get_title() for a in fig.axes[:3]]
    assert titles == ["t = 0 min", "t = 18 min", "t = 36 min"]
    for k in range(2):  # a log scale per row: its largest value down 4 decades
        peak = prob[k, [0, 3, 6]].max()
        for im in images[3 * k: 3 * k + 3]:
            assert isinstance(im.norm, LogNorm)
            np.testing.assert_allclose([im.norm.vmin, im.norm.vmax], [peak * 1e-4, peak])


def test_diffusion_picture_scales():
    prob = np.zeros((1, 3, 31, 41))
    prob[0, 0, 15, 20] = 1.0  # a point, then a spread of 1 % per node
    prob[0, 1:, 10:21, 15:26] = 0.01
    with no_jax():
        fig = plot_diffusion_sequence(prob, np.arange(3.0), EXTENT, n_times=3, decades=2.5)
    ims = [a.get_images()[0] for a in fig.axes if a.get_images()]
    # 1 % is two decades below the peak, half a decade above the floor 10**-2.5: 0.5 / 2.5
    assert ims[1].norm(0.01) == pytest.approx(0.2) and ims[1].norm(1.0) == pytest.approx(1.0)
    assert ims[1].norm(1e-3) == pytest.approx(0.0)  # below the floor: the lowest colour
    # zoomed on the visible nodes x = 15..25 km (centre 20, half width 5 + a margin of 2 %
    # of the 40 km map, 0.8 km; 4 km on maps of 200 km and more)
    np.testing.assert_allclose(fig.axes[0].get_xlim(), (14.2, 25.8))
    with no_jax():
        fig = plot_diffusion_sequence(prob, np.arange(3.0), EXTENT, n_times=3, decades=1)
    assert fig.axes[1].get_images()[0].norm(0.01) == pytest.approx(0.0)  # floor 0.1
    with no_jax():
        fig = plot_diffusion_sequence(prob, np.arange(3.0), EXTENT, n_times=3, decades=None)
    im = fig.axes[1].get_images()[0]
    assert not isinstance(im.norm, LogNorm) and (im.norm.vmin, im.norm.vmax) == (0.0, 1.0)
    with pytest.raises(ValueError, match="decades"):
        plot_diffusion_sequence(prob, np.arange(3.0), EXTENT, decades=0)


def test_track_picture_draws_particle_tracks():
    rng = np.random.default_rng(3)
    tx = 20 + np.cumsum(rng.normal(size=(2, 9, 40)), axis=1)
    ty = 15 + np.cumsum(rng.normal(size=(2, 9, 40)), axis=1)
    with no_jax():
        fig = plot_particle_tracks(tx, ty, np.zeros((31, 41)), EXTENT, n_tracks=5)
    ax = fig.axes[0]
    tracks = [ln.get_xydata() for ln in ax.get_lines() if len(ln.get_xdata()) == 9]
    assert len(tracks) == 2 * 5
    for n, xy in enumerate(tracks):
        k = n // 5
        assert any(np.array_equal(xy, np.stack([tx[k, :, p], ty[k, :, p]], -1))
                   for p in range(40))
    ends = [ln.get_xydata() for ln in ax.get_lines() if ln.get_marker() == "."]
    assert len(ends) == 2
    for k, xy in enumerate(ends):  # the final positions of the drawn tracks
        np.testing.assert_array_equal(xy, np.stack([t[-1] for t in tracks[5 * k:5 * k + 5]]))


def test_forecast_figures_from_a_forecast_like_result(small, tmp_path):
    k, s, p = 3, 4, 16
    rng = np.random.default_rng(4)
    zones = _zones(k=k, s=s)
    tracks = SimpleNamespace(x=20 + rng.normal(size=(k, s, p)), y=15 + rng.normal(size=(k, s, p)),
                             heading=rng.integers(0, 8, (k, s, p)))
    fc = SimpleNamespace(active=np.ones(k, bool), times=np.linspace(0, 0.3, s),
                         prob=zones * 0.1, zones=zones, tracks=tracks, radius=np.full(k, 5.0))
    with no_jax():
        paths = forecast_figures(small, fc, str(tmp_path / "f"), n_times=2, n_tracks=3)
    assert [p.rsplit("/", 1)[1] for p in paths] == [
        "small_diffusion.png", "small_zones.png", "small_tracks.png"]
    assert sorted(q.name for q in (tmp_path / "f").iterdir()) == sorted(
        q.rsplit("/", 1)[1] for q in paths)  # no temporary files left
    for q in paths:
        with open(q, "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"


def test_save_figure_is_atomic(tmp_path, monkeypatch):
    plt = pyplot()
    fig = plt.figure()
    target = tmp_path / "a.png"
    target.write_bytes(b"old")

    def broken(fh, **kw):
        fh.write(b"\x89PNG half")
        raise RuntimeError("disk trouble")

    monkeypatch.setattr(fig, "savefig", broken)
    with pytest.raises(RuntimeError, match="disk trouble"):
        save_figure(fig, target)
    assert target.read_bytes() == b"old"
    assert [q.name for q in tmp_path.iterdir()] == ["a.png"]
    monkeypatch.undo()
    assert save_figure(fig, target) == str(target)
    assert target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [q.name for q in tmp_path.iterdir()] == ["a.png"]
    umask = os.umask(0)
    os.umask(umask)
    fresh = tmp_path / "b.png"
    save_figure(fig, fresh)
    assert fresh.stat().st_mode & 0o777 == 0o666 & ~umask  # like any file the user writes


def test_import_uah_jax_does_not_import_matplotlib():
    code = ("import sys, uah_jax, uah_jax.plot; "
            "assert 'matplotlib' not in sys.modules, 'matplotlib imported'; "
            "assert 'uah_jax.cli' not in sys.modules, 'the library imported the CLI'")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr


def test_zoom_windows_follow_the_map_size():
    """The zone zooms keep the paper-sized 4 km margin and 16 km width on large maps and
    shrink with a small one (2 % and 8 % of its side): a 5 km island's zone is not drawn
    in a 16 km window."""
    from uah_jax.plot.forecast import _window

    mask = np.zeros((11, 11), bool)
    mask[5, 5] = True  # one node at the centre
    for side, half in ((200.0, 8.0), (400.0, 8.0), (5.0, 0.2)):
        x0, x1, y0, y1 = _window(mask, (0.0, side, 0.0, side))
        assert (x1 - x0) == pytest.approx(2 * half) and (y1 - y0) == pytest.approx(2 * half)
        assert 0.5 * (x0 + x1) == pytest.approx(side / 2)
