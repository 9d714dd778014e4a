"""The lat/lon graticule on the pictures of a georeferenced scenario.

The lines are read back from the drawn artists and checked through pyproj directly
(``pyproj.Transformer`` from the scenario's CRS to EPSG:4326, not ``Geo.to_latlon``):
every vertex of a parallel has the latitude written on the right edge where it ends, to
1e-6 degrees, every vertex of a meridian the longitude written on the top edge. A picture
of a scenario without ``geo`` is the same picture as before, pixel for pixel, and never
touches pyproj.
"""

import io
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from helpers import no_jax

import uah_jax
from uah_jax.geo import Geo
from uah_jax.plot import (
    forecast_figures,
    geo_graticule,
    plot_diffusion_sequence,
    plot_distance_fields,
    plot_scenario,
    plot_zone_boundaries,
)
from uah_jax.plot.graticule import graticule_lines
from uah_jax.plot.mission import plot_mission_3d, plot_replanning
from uah_jax.plot.style import pyplot
from uah_jax.scenario import Scenario, TerrainSpec, Threat

pyproj = pytest.importorskip("pyproj")

EXTENT = (0.0, 120.0, 0.0, 80.0)  # non-square: 61 x 41 nodes at 2 km
#: A generated map centred at 60°N (azimuthal equidistant, true north up at the centre)
#: and the same map in UTM zone 32N, 3° east of its central meridian: grid north is
#: turned ~2.6° from true north there, so the meridians are slanted.
GEOS = {"aeqd": Geo.local(60.0, 10.0, at_km=(60.0, 40.0)),
        "utm": Geo("EPSG:32632", origin_e=610_000.0, origin_n=6_620_000.0)}


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    pyplot().close("all")


def _scenario(geo):
    sc = Scenario(name="north", bounds=EXTENT + (0.0, 1500.0), start=(5.0, 5.0, 600.0),
                  target=(115.0, 75.0, 600.0), cell_km=2.0,
                  terrain=TerrainSpec(style="map1", seed=3, geo=geo),
                  threats=(Threat("radar", 40.0, 40.0, radius_km=12.0),
                           Threat("gun", 90.0, 30.0, radius_km=6.0)))
    sc.heights()  # cached before any guard
    return sc


def _to_latlon(geo, x, y):
    """WGS84 (lat, lon) of local km through pyproj itself."""
    t = pyproj.Transformer.from_crs(pyproj.CRS.from_user_input(geo.crs), "EPSG:4326",
                                    always_xy=True)
    lon, lat = t.transform(geo.origin_e + 1000.0 * np.asarray(x),
                           geo.origin_n + 1000.0 * np.asarray(y))
    return np.asarray(lat), np.asarray(lon)


def _value(label):
    """``"59.8°N"`` -> 59.8, ``"0.5°W"`` -> -0.5, ``"180.0°"`` -> 180."""
    number, hemi = label.split("°")
    return -float(number) if hemi in ("S", "W") else float(number)


def _graticule_of(ax):
    lines = {k: [ln for ln in ax.get_lines() if ln.get_gid() == f"graticule-{k}"]
             for k in ("lat", "lon")}
    sec = {a.get_gid(): a for a in ax.child_axes}
    return lines, sec


def _check_exact(ax, geo, *, need_top=True):
    """Every labelled line is where its label says; returns the (right, top) labels."""
    (x0, x1), (y0, y1) = sorted(ax.get_xlim()), sorted(ax.get_ylim())
    lines, sec = _graticule_of(ax)
    assert lines["lat"] and lines["lon"]
    tol = 1e-9 * max(x1 - x0, y1 - y0)
    for ln in lines["lat"] + lines["lon"]:  # inside the axes' own limits
        xy = ln.get_xydata()
        assert len(xy) >= 2 and ln.get_label().startswith("_")  # not in any legend
        assert np.all((xy[:, 0] >= x0 - tol) & (xy[:, 0] <= x1 + tol))
        assert np.all((xy[:, 1] >= y0 - tol) & (xy[:, 1] <= y1 + tol))
    found = {}
    for edge, kind, coord, at in (("right", "lat", 1, (0, x1)), ("top", "lon", 0, (1, y1))):
        if edge == "top" and not need_top and "graticule-top" not in sec:
            continue
        axis = sec[f"graticule-{edge}"]
        ticks = axis.get_yticks() if edge == "right" else axis.get_xticks()
        labels = [t.get_text() for t in (axis.get_yticklabels() if edge == "right"
                                         else axis.get_xticklabels())]
        assert len(ticks) == len(labels) and (len(ticks) >= 2 or not need_top)
        for pos, label in zip(ticks, labels):
            value = _value(label)
            # the line that ends on this edge at this tick
            match = [ln for ln in lines[kind] for end in ln.get_xydata()[[0, -1]]
                     if abs(end[at[0]] - at[1]) <= tol and abs(end[coord] - pos) <= 1e-9]
            assert len(match) == 1, (edge, label)
            xy = match[0].get_xydata()
            lat, lon = _to_latlon(geo, xy[:, 0], xy[:, 1])
            got = lat if kind == "lat" else (lon - value + 180.0) % 360.0 - 180.0 + value
            np.testing.assert_allclose(got, value, rtol=0, atol=1e-6)
        found[edge] = labels
    return found, lines


@pytest.mark.parametrize("name", sorted(GEOS))
def test_scenario_picture_lines_have_the_labelled_latlon(name):
    geo = GEOS[name]
    sc = _scenario(geo)
    with no_jax():
        fig = plot_scenario(sc)
    ax = fig.axes[0]
    found, lines = _check_exact(ax, geo)
    _, sec = _graticule_of(ax)
    assert sec["graticule-top"].get_xlabel() == "WGS84 lat/lon"
    assert all(lab.endswith("N") for lab in found["right"])
    assert all(lab.endswith("E") for lab in found["top"])
    # Complete: every multiple of the step that the right (top) edge spans is labelled
    # there. The step is read from the labels (the finest 1-2-5 step with <= 6 lines).
    y = np.linspace(0.0, 80.0, 2001)
    lat_edge, _ = _to_latlon(geo, np.full_like(y, 120.0), y)
    values = np.array([_value(v) for v in found["right"]])
    step = round(float(np.min(np.diff(values))), 9)
    expect = np.arange(np.ceil(lat_edge.min() / step), np.floor(lat_edge.max() / step) + 1)
    np.testing.assert_allclose(values, expect * step, atol=1e-9)
    x = np.linspace(0.0, 120.0, 2001)
    _, lon_edge = _to_latlon(geo, x, np.full_like(x, 80.0))
    values = np.array([_value(v) for v in found["top"]])
    step = round(float(np.min(np.diff(values))), 9)
    expect = np.arange(np.ceil(lon_edge.min() / step), np.floor(lon_edge.max() / step) + 1)
    np.testing.assert_allclose(values, expect * step, atol=1e-9)
    if name == "utm":  # a slanted meridian: its x changes along it (by tan 2.6° of 80 km)
        xy = lines["lon"][0].get_xydata()
        assert abs(xy[0, 0] - xy[-1, 0]) > 2.0


@pytest.fixture
def no_pyproj(monkeypatch):
    """pyproj made unimportable, and the cached transformers dropped, so any transform
    fails."""
    from uah_jax import georef

    georef._transformer.cache_clear()
    georef._crs.cache_clear()
    monkeypatch.setitem(sys.modules, "pyproj", None)
    yield
    georef._transformer.cache_clear()
    georef._crs.cache_clear()


def test_map1_picture_is_unchanged_and_never_touches_pyproj(monkeypatch, no_pyproj):
    """Map 1 has no ``geo``: no graticule artist, no secondary axes, and the very same
    pixels as with the graticule call removed; pyproj is not even importable here."""
    sc = uah_jax.scenarios.map1()
    assert sc.geo is None

    def render():
        fig = plot_scenario(sc)
        fig.canvas.draw()
        ax = fig.axes[0]
        assert ax.child_axes == [] and not any(
            str(a.get_gid()).startswith("graticule") for a in ax.get_children())
        out = np.asarray(fig.canvas.buffer_rgba()).copy()
        pyplot().close(fig)
        return out

    with no_jax():
        with_call = render()
        calls = []
        monkeypatch.setattr("uah_jax.plot.scenario.geo_graticule",
                            lambda ax, geo, **kw: calls.append(geo))
        without = render()
    assert calls == [None]
    np.testing.assert_array_equal(with_call, without)


def test_without_pyproj_a_georeferenced_picture_warns_and_draws_km_only(no_pyproj):
    sc = _scenario(GEOS["aeqd"])
    with pytest.warns(UserWarning, match="without its lat/lon graticule"):
        fig = plot_scenario(sc)
    assert fig.axes[0].child_axes == []


def _zones(shape, k=2, s=3):
    z = np.zeros((k, s) + shape, bool)
    yy, xx = np.mgrid[:shape[0], :shape[1]]
    for i, (cx, cy) in enumerate(((15, 25), (45, 12))[:k]):
        for t in range(s):
            z[i, t] = (yy - cy) ** 2 + (xx - cx - t) ** 2 <= 4
    return z


def test_zoom_windows_get_their_own_graticule():
    geo = GEOS["aeqd"]
    zones = _zones((41, 61))
    with no_jax():
        fig = plot_zone_boundaries(zones, np.zeros((41, 61)), EXTENT, kinds=["radar", "gun"],
                                   starts=np.array([[30.0, 50.0], [90.0, 24.0]]), geo=geo)
    main, panels = fig.axes[0], fig.axes[1:]
    assert len(panels) == 2
    _check_exact(main, geo)
    main_lat = {ln.get_label() for ln in _graticule_of(main)[0]["lat"]}
    for zx in panels:
        x0, x1 = zx.get_xlim()
        assert x1 - x0 < 20.0  # a zoom, not the whole map
        found, lines = _check_exact(zx, geo, need_top=False)
        assert found["right"]  # labelled on its own right edge
        # its own, finer lines: the main map's parallels are 0.2° (22 km) apart, so at
        # most one crosses a window under 20 km; the zoom has two or more, not all those
        assert len(lines["lat"]) >= 2
        assert not {ln.get_label() for ln in lines["lat"]} <= main_lat


def test_forecast_figures_of_a_georeferenced_scenario(tmp_path):
    sc = _scenario(GEOS["aeqd"])
    zones = _zones((41, 61))
    rng = np.random.default_rng(0)
    k, s, p = 2, 3, 8
    tracks = SimpleNamespace(x=np.array([30.0, 90.0])[:, None, None] + rng.normal(size=(k, s, p)),
                             y=np.array([50.0, 24.0])[:, None, None] + rng.normal(size=(k, s, p)),
                             heading=rng.integers(0, 8, (k, s, p)))
    fc = SimpleNamespace(active=np.ones(k, bool), times=np.linspace(0, 0.2, s),
                         prob=zones * 0.1, zones=zones, tracks=tracks, radius=np.full(k, 5.0))
    with no_jax():
        paths = forecast_figures(sc, fc, str(tmp_path), n_times=2, n_tracks=3, dpi=30)
    assert len(paths) == 3
    with no_jax():
        fig = plot_diffusion_sequence(zones * 0.1, fc.times, EXTENT, n_times=2, geo=sc.geo)
    for ax in fig.axes:
        if ax.get_images():
            _check_exact(ax, sc.geo, need_top=False)
    yy, xx = np.mgrid[:41, :61]
    d = np.broadcast_to(np.hypot(2.0 * xx - 60.0, 2.0 * yy - 40.0), (1, 2, 41, 61))
    with no_jax():
        fig = plot_distance_fields(d, np.zeros((41, 61)), EXTENT, n_times=2, geo=sc.geo)
    maps = [ax for ax in fig.axes if ax.get_images()]
    assert len(maps) == 2
    for ax in maps:
        _check_exact(ax, sc.geo)


def test_regraticule_after_zoom_replaces_the_lines():
    geo = GEOS["utm"]
    with no_jax():
        fig = plot_scenario(_scenario(geo))
    ax = fig.axes[0]
    ax.set_xlim(50.0, 70.0)
    ax.set_ylim(30.0, 45.0)
    g = geo_graticule(ax, geo)
    assert len(ax.child_axes) == 2  # the old secondary axes are gone
    _check_exact(ax, geo)
    n = len(g.parallels) + len(g.meridians)
    assert sum(len(v) for v in _graticule_of(ax)[0].values()) >= n
    assert geo_graticule(ax, None) is None and len(ax.child_axes) == 2  # None: untouched


def test_steps_and_labels_across_hemispheres_and_the_antimeridian():
    # 80 km of latitude at 60°N is 0.72°: 0.1° would be 7 lines > 6, so 0.2°.
    g = graticule_lines(GEOS["aeqd"], EXTENT, n_lat=6, n_lon=6)
    assert g.lat_step == 0.2 and [ln.label for ln in g.parallels] == [
        "59.8°N", "60.0°N", "60.2°N"]
    # 120 km at 60°N is 2.16° of longitude: 0.5° gives 5 meridians (9.0 .. 11.0).
    assert g.lon_step == 0.5 and [ln.value for ln in g.meridians] == [
        9.0, 9.5, 10.0, 10.5, 11.0]
    south = Geo.local(-33.86, 151.21, at_km=(5.0, 5.0))  # a 10 km map: 0.02° steps
    g = graticule_lines(south, (0.0, 10.0, 0.0, 10.0), n_lat=5, n_lon=5)
    assert g.lat_step == 0.02 and all(ln.label.endswith("S") for ln in g.parallels)
    assert [ln.label for ln in g.parallels][:1] == ["33.90°S"]
    across = Geo.local(-17.0, 180.0, at_km=(50.0, 50.0))  # Fiji, across 180°
    g = graticule_lines(across, (0.0, 100.0, 0.0, 100.0), n_lat=5, n_lon=5)
    labels = [ln.label for ln in g.meridians]
    assert "180.0°" in labels and "179.8°E" in labels and "179.8°W" in labels
    for ln in g.meridians:
        for piece in ln.pieces:
            _, lon = _to_latlon(across, piece[:, 0], piece[:, 1])
            np.testing.assert_allclose((lon - ln.value + 180.0) % 360.0 - 180.0, 0.0,
                                       atol=1e-6)
    with pytest.raises(ValueError, match="extent"):
        graticule_lines(across, (1.0, 1.0, 0.0, 2.0))


def _mission(sc):
    rng = np.random.default_rng(1)
    wp = np.array([[5.0, 5.0, 600.0], [60.0, 30.0, 700.0], [115.0, 75.0, 600.0]])
    plan = SimpleNamespace(waypoints=wp, label="pre-plan", index=0, field_kind="disc")
    return SimpleNamespace(scenario=sc.to_dict(), plans=[plan], track_xyz=wp,
                           warning_points=np.zeros((0, 3)), kinds=["radar", "gun"],
                           threat_xy=np.array([40.0, 90.0])[:, None, None]
                           + rng.normal(size=(2, 4, 2)), radius=np.array([12.0, 6.0]),
                           strategy="replan", n_replans=0, status="arrived")


def test_mission_pictures_of_a_georeferenced_record():
    sc = _scenario(GEOS["aeqd"])
    mission = _mission(sc)
    heights = np.asarray(sc.heights())
    with no_jax():
        fig = plot_replanning(mission, heights)
    _check_exact(fig.axes[0], sc.geo)
    with no_jax():
        fig = plot_mission_3d(mission, heights)
    ax = fig.axes[0]
    lines, _ = _graticule_of(ax)
    assert lines["lat"] and lines["lon"]
    from uah_jax.plot.style import ground_height

    for ln in lines["lat"]:  # exact in x, y; draped 5 m over the terrain
        x, y, z = (np.asarray(v) for v in ln.get_data_3d())
        lat, _ = _to_latlon(sc.geo, x, y)
        value = _value(ln.get_label().split()[-1])
        np.testing.assert_allclose(lat, value, atol=1e-6)
        np.testing.assert_allclose(z, ground_height(heights, x, y, x_min=0.0, y_min=0.0,
                                                    cell_km=2.0) + 5.0, atol=1e-6)
    texts = [t.get_text() for t in ax.texts if t.get_gid() == "graticule-label"]
    assert any(t.endswith("N") for t in texts) and any(t.endswith("E") for t in texts)
    plain = _mission(_scenario(None))  # a record without geo: no graticule
    with no_jax():
        for fig in (plot_replanning(plain, heights), plot_mission_3d(plain, heights)):
            assert not any(str(a.get_gid()).startswith("graticule")
                           for a in fig.axes[0].get_children())
            assert fig.axes[0].child_axes == []
    buf = io.BytesIO()
    fig.savefig(buf, format="png")  # the 3-D picture draws
