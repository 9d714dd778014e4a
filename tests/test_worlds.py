"""Worlds that are not the paper's: the options derived from each scenario
(:func:`uah_jax.defaults_for`, ``docs/model.md`` §11) against hand-worked values, and the
battery (``uah_jax.scenarios.worlds``) flown by ``uah-jax plan`` with every default:
exit 0, every plan a success, the recorded track never under the ground and ending at
T, an exported mission that parses back."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

import uah_jax
from uah_jax.cli import main
from uah_jax.defaults import defaults_for
from uah_jax.mission import Mission
from uah_jax.scenarios import worlds

DEM = Path(__file__).resolve().parents[2] / "shared" / "data" / "spso_christmas_terrain.tif"


def test_defaults_reproduce_the_papers_values(map1, map2):
    for sc in (map1, map2):
        d = defaults_for(sc)
        assert d.dt_h == 2.0 / 60.0 and d.sigma == 2.0 and d.max_sigma == 2.0
        assert d.grid_cell_km == sc.cell_km and d.segment_samples == 4
        assert d.obs_sigma_km == 0.5 and d.warn_tol_km == sc.cell_km


def test_defaults_follow_the_world_by_hand():
    s = worlds.fine_map()  # 20 km at 50 m, S (1, 2) -> T (19, 17), radii 1.5 and 1.0 km
    d = defaults_for(s)
    straight_h = math.hypot(18.0, 15.0) / 200.0
    assert d.horizon_h == pytest.approx(1.5 * straight_h)
    assert d.dt_h == pytest.approx(straight_h / 30)  # shorter than the paper's 2 min
    # 401 nodes a side -> every 2nd node (<= 256), and 0.1 km <= R_min / 4 = 0.25 km.
    assert d.grid_cell_km == pytest.approx(0.1)
    # radar 25 km/h and gun 35 km/h: mean 30 -> 2 km one hour ahead; the widest slice.
    assert d.sigma == pytest.approx(2.0)
    n_slices = math.ceil(d.horizon_h / d.dt_h - 1e-9) + 1
    assert d.max_sigma == pytest.approx(2.0 * math.sqrt((n_slices - 1) * d.dt_h))
    reach = math.floor(3 * d.max_sigma / 0.1 + 1e-9)
    need = (35.0 * d.horizon_h + 4 * (1.0 / 60)) / 0.1 + 2 * reach
    assert d.crop_cells == max(64, math.ceil(need))
    assert d.distance_rows == math.ceil(0.75 * d.crop_cells)
    assert d.obs_sigma_km == pytest.approx(1.0 / 60) and d.track_step_km == pytest.approx(0.05)
    seg = math.hypot(18.0, 15.0) / 17
    assert d.segment_samples == max(4, math.ceil(seg / 0.2) - 1)
    # A given value wins and feeds the later rules.
    g = defaults_for(s, dt_h=0.01, grid_cell_km=0.05)
    assert g.rules["dt_h"] == g.rules["grid_cell_km"] == "given"
    assert g.dt_h == 0.01 and g.warn_tol_km == 0.05 and g.crop_cells > d.crop_cells


def test_forecast_runs_on_a_fine_grid_with_defaults():
    """The README's crash: a 50 m map used to refuse the default forecast (crop 64 <
    kernel 241 cells); now the grid, kernel and crops follow the scenario."""
    import jax

    s = worlds.fine_map()
    fc = uah_jax.forecast(jax.random.key(0), s, particles=64)
    assert float(fc.cell_km) == pytest.approx(0.1)
    assert fc.grid_shape == (201, 201) and fc.extent[1] == pytest.approx(20.0)
    assert bool(np.all(np.asarray(fc.fits))) and bool(np.all(np.asarray(fc.exact)))


def _battery():
    out = [pytest.param(name, marks=pytest.mark.slow) for name in worlds.WORLDS]
    out.append(pytest.param("dem", marks=[pytest.mark.slow, pytest.mark.skipif(
        not DEM.exists(), reason="../shared/data/ absent")]))
    return out


@pytest.mark.parametrize("name", _battery())
def test_battery_flies_with_defaults(name, tmp_path):
    if name in ("dem", "island"):
        sc = worlds.island(DEM if name == "dem" else None, tmp_path)
    else:
        sc = worlds.WORLDS[name]()
    path = tmp_path / "world.json"
    sc.to_json(path)
    placed = sc if sc.geo is not None else sc.replace(terrain=dataclasses.replace(
        sc.terrain, geo=uah_jax.Geo.local(-33.9, 151.2)))
    placed.to_json(path)
    plan_file = tmp_path / "mission.plan"
    rc = main(["plan", str(path), "--worlds", "0", "--out", str(tmp_path / "out"),
               "--export", str(plan_file)])
    assert rc == 0
    m = Mission.load(tmp_path / "out")
    assert m.status == "complete"
    assert all(p.success for p in m.plans), [(p.index, p.feasible, p.clear) for p in m.plans]
    tr = np.asarray(m.track_xyz)
    ground = np.asarray(placed.terrain_model().height(tr[:, 0], tr[:, 1]))
    assert np.all(tr[:, 2] >= ground - 1e-3)  # never under the ground
    np.testing.assert_allclose(tr[-1], placed.target, atol=1e-6)
    # The track's spacing: no gap longer than the derived step (3-D arc, km).
    d = defaults_for(placed)
    step = np.sqrt(np.sum((np.diff(tr, axis=0) * [1, 1, 1e-3]) ** 2, axis=1))
    assert step.max() <= d.track_step_km * (1 + 1e-6)
    plan = json.loads(plan_file.read_text())
    items = plan["mission"]["items"]
    assert len(items) >= 2
    lat, lon = placed.geo.to_latlon([placed.target[0]], [placed.target[1]])
    last = items[-1]["params"]
    assert last[4] == pytest.approx(float(lat[0]), abs=1e-6)
    assert last[5] == pytest.approx(float(lon[0]), abs=1e-6)
