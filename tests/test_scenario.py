"""Scenario validation, JSON round trips, presets, terrain generation, sampling and DEMs."""

import json
import math
import os
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from reference import bilinear_ref

import uah_jax
from uah_jax import CostParams, MotionParams, Scenario, Terrain, TerrainSpec, Threat, UAHParams
from uah_jax.terrain import generate, load_heights

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data")
DEM_TIF = os.path.join(DATA, "spso_christmas_terrain.tif")
DEM_NPY = os.path.join(DATA, "spso_christmas_terrain.npy")
needs_dem = pytest.mark.skipif(not os.path.exists(DEM_TIF), reason="../shared/data is absent")


def _base(**kw):
    args = dict(name="t", bounds=(0.0, 100.0, 0.0, 50.0, 0.0, 1000.0), start=(1.0, 1.0, 100.0),
                target=(99.0, 49.0, 100.0), cell_km=1.0, terrain=TerrainSpec(style="map1"))
    args.update(kw)
    return Scenario(**args)


# -- validation: every rule, with its message ------------------------------------------

@pytest.mark.parametrize("kw,match", [
    (dict(start=(150.0, 1.0, 100.0)), r"`start` \(=\(150.0, 1.0, 100.0\)\) lies outside the map"),
    (dict(target=(99.0, 60.0, 100.0)), r"`target` .* lies outside the map"),
    (dict(start=(1.0, 1.0, 2000.0)),
     r"`start` .* lies outside the map box .* z in \[0.0, 1000.0\]"),
    (dict(target=(1.0, 1.0, 200.0)), r"`target` .* must differ from `start` in \(x, y\)"),
    (dict(start=(1.0, float("nan"), 100.0)), r"`start` .* must be finite"),
    (dict(bounds=(0.0, 100.0, 0.0, float("inf"), 0.0, 1.0)), r"`bounds` .* must be finite"),
    (dict(bounds=(100.0, 0.0, 0.0, 50.0, 0.0, 1000.0)), r"`bounds` .* x_min < x_max"),
    (dict(bounds=(0.0, 100.0, 0.0, 50.0)), r"`bounds` .* must have 6 entries"),
    (dict(cell_km=0.0), r"`cell_km` \(=0.0\) must be > 0"),
    (dict(cell_km=3.0), r"`cell_km` \(=3.0\) must divide the map's x extent"),
    (dict(threats=(Threat("radar", 500.0, 10.0),)),
     r"`threats\[0\]` \(=\(500.0, 10.0\)\) lies outside"),
    (dict(threats=("radar",)), r"`threats\[0\]` \(='radar'\) must be a Threat"),
])
def test_scenario_validation(kw, match):
    with pytest.raises((ValueError, TypeError), match=match):
        _base(**kw)


@pytest.mark.parametrize("kw,match", [
    (dict(kind="tank"), r"`kind` \(='tank'\) must be one of \('radar', 'missile', 'gun'\)"),
    (dict(radius_km=0.0), r"`radius_km` \(=0.0\) must be > 0"),
    (dict(radius_km=-3.0), r"`radius_km` \(=-3.0\) must be > 0"),
    (dict(intention=3), r"`intention` \(=3\) must be 1 or 2"),
    (dict(heading_deg=30.0), r"`heading_deg` \(=30.0\) must be a multiple of 45"),
    (dict(speed_kmh=-1.0), r"`speed_kmh` \(=-1.0\) must be >= 0"),
    (dict(x=float("nan")), r"`x` \(=nan\) must be finite"),
    (dict(radius_km=float("inf")), r"`radius_km` \(=inf\) must be finite"),
])
def test_threat_validation(kw, match):
    args = dict(kind="radar", x=10.0, y=10.0)
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        Threat(**args)


@pytest.mark.parametrize("cls,kw,match", [
    (UAHParams, dict(speed_kmh=0.0), r"`speed_kmh` \(=0.0\) must be > 0"),
    (UAHParams, dict(max_pitch_deg=95.0), r"`max_pitch_deg` \(=95.0\) must be in \(0, 90\)"),
    (UAHParams, dict(max_turn_deg=0.0), r"`max_turn_deg` \(=0.0\) must be in \(0, 180\]"),
    (UAHParams, dict(h_safe=-1.0), r"`h_safe` \(=-1.0\) must be >= 0"),
    (UAHParams, dict(n_max=float("nan")), r"`n_max` \(=nan\) must be finite"),
    (CostParams, dict(cv_gun=0.0), r"`cv_gun` \(=0.0\) must be > 0"),
    (CostParams, dict(w1=-1.0), r"`w1` \(=-1.0\) must be >= 0"),
    (CostParams, dict(rcs=float("inf")), r"`rcs` \(=inf\) must be finite"),
    (CostParams, dict(d_min_km=0.0), r"`d_min_km` \(=0.0\) must be > 0"),
    (MotionParams, dict(c1=1.5), r"`c1` \(=1.5\) must be in \(0, 1\)"),
    (TerrainSpec, dict(kind="lidar"), r"`terrain.kind` \(='lidar'\)"),
    (TerrainSpec, dict(style="alps"), r"`terrain.style` \(='alps'\) must be one of"),
    (TerrainSpec, dict(kind="file"), r"`terrain.path` \(=None\) must be a file path"),
])
def test_parameter_validation(cls, kw, match):
    args = dict(c1=0.7, c2=0.5, tau1=0.8, tau2=0.45, zeta=0.8, max_slope_deg=30.0,
                mean_speed_kmh=25.0) if cls is MotionParams else {}
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        cls(**args)


def test_terrain_shape_inconsistent_with_bounds(tmp_path):
    path = tmp_path / "dem.npy"
    np.save(path, np.zeros((10, 20), np.float32))
    s = _base(terrain=TerrainSpec.from_file(path))  # building reads no file
    with pytest.raises(ValueError, match=r"has shape \(10, 20\) .* imply \(51, 101\)"):
        s.heights()  # read and checked on first use
    with pytest.raises(ValueError, match=r"has shape \(10, 20\) .* imply \(51, 101\)"):
        s.terrain_model()


def test_building_a_scenario_reads_no_dem(tmp_path):
    s = _base(terrain=TerrainSpec.from_file(tmp_path / "later.npy"))
    with pytest.raises(FileNotFoundError, match="DEM file not found"):
        s.heights()
    dem = np.random.default_rng(1).uniform(0, 100, size=s.grid_shape).astype(np.float32)
    np.save(tmp_path / "later.npy", dem)
    np.testing.assert_array_equal(s.heights(), dem)  # written after the scenario was built


# -- S and T at or above the terrain (checked when the heights are first read) ----------

def _under_ground_message(name, point, ground, h_safe=30.0):
    """The expected message, its numbers from the independent ground height."""
    return (rf"`{name}` \(={re.escape(repr(tuple(point)))}\) is {ground - point[2]:.1f} m under "
            rf"the terrain: its altitude {point[2]:.1f} m, the ground there {ground:.1f} m "
            rf"\(raise it to at least the ground \+ H_safe = {ground + h_safe:.1f} m\)")


def test_target_under_generated_terrain_is_refused():
    probe = _base()
    h = np.asarray(probe.heights(), np.float64)
    i, j = np.unravel_index(np.argmax(h), h.shape)
    x, y = float(min(j, h.shape[1] - 2)) + 0.3, float(min(i, h.shape[0] - 2)) + 0.6
    ground = bilinear_ref(h, 1.0, 0.0, 0.0, x, y)
    assert ground > 160.0  # so that 155 m under it is still inside the z box
    target = (x, y, round(ground - 155.0, 3))
    s = _base(target=target)  # building reads no terrain
    with pytest.raises(ValueError, match=_under_ground_message("target", target, ground)):
        s.heights()
    with pytest.raises(ValueError, match="`target` .* under the terrain"):
        s.terrain_model()  # what the cost and the forecast read
    # the ground the message names is the bilinear surface the cost samples
    t = probe.terrain_model()
    np.testing.assert_allclose(float(t.height(x, y)), ground, rtol=1e-6)


def test_start_under_dem_file_is_refused(tmp_path):
    dem = np.random.default_rng(3).uniform(300.0, 500.0, size=(26, 51)).astype(np.float32)
    np.save(tmp_path / "dem.npy", dem)
    start = (12.25, 7.5, 200.0)
    ground = bilinear_ref(dem.astype(np.float64), 1.0, 10.0, 5.0, 12.25, 7.5)
    s = Scenario(name="user", bounds=(10.0, 60.0, 5.0, 30.0, 0.0, 800.0), start=start,
                 target=(59.0, 29.0, 700.0), cell_km=1.0,
                 terrain=TerrainSpec.from_file(tmp_path / "dem.npy"))
    with pytest.raises(ValueError, match=_under_ground_message("start", start, ground)) as e:
        s.heights()
    said = float(re.search(r"the ground there ([0-9.]+) m", str(e.value)).group(1))
    assert abs(said - ground) <= 0.05
    # through JSON (what `uah-jax` reads) the same
    s.to_json(tmp_path / "s.json")
    with pytest.raises(ValueError, match="`start` .* under the terrain"):
        Scenario.from_json(tmp_path / "s.json").heights()


def test_points_on_the_ground_and_below_h_safe_pass(tmp_path):
    dem = np.random.default_rng(4).uniform(100.0, 400.0, size=(26, 51)).astype(np.float32)
    np.save(tmp_path / "dem.npy", dem)
    h = dem.astype(np.float64)
    x, y = 33.7, 18.2  # between nodes
    on_ground = bilinear_ref(h, 1.0, 10.0, 5.0, x, y)
    node = float(dem[4, 7])  # at the node (x, y) = (17, 9)
    s = Scenario(name="on", bounds=(10.0, 60.0, 5.0, 30.0, 0.0, 800.0),
                 start=(17.0, 9.0, node), target=(x, y, on_ground), cell_km=1.0,
                 terrain=TerrainSpec.from_file(tmp_path / "dem.npy"))
    np.testing.assert_array_equal(s.heights(), dem)
    s.replace(target=(x, y, on_ground + 10.0)).heights()  # under ground + H_safe: allowed
    with pytest.raises(ValueError, match="`target` .* is 1.0 m under the terrain"):
        s.replace(target=(x, y, on_ground - 1.0)).heights()


def test_ground_check_runs_once_per_scenario(monkeypatch):
    import uah_jax.scenario as scenario_module

    calls = []
    real = scenario_module._check_above_ground
    monkeypatch.setattr(scenario_module, "_check_above_ground",
                        lambda name, *a: (calls.append(name), real(name, *a)))
    s = _base()
    s.heights(check=False)  # placing S and T (as the presets do) skips it ...
    assert calls == []
    for _ in range(3):
        s.heights()  # ... the first checked read runs it, later reads do not
    s.terrain_model()
    assert calls == ["start", "target"]


def test_presets_stand_at_least_h_safe_above_ground():
    for s in (uah_jax.scenarios.map1(), uah_jax.scenarios.map2()):
        h = np.asarray(s.heights(), np.float64)
        for p in (s.start, s.target):
            ground = bilinear_ref(h, s.cell_km, s.bounds[0], s.bounds[2], p[0], p[1])
            assert p[2] >= ground + s.uah.h_safe - 1e-3


def test_bad_json_messages(tmp_path):
    d = uah_jax.scenarios.map1().to_dict()
    d["threats"][0]["colour"] = "red"
    p = tmp_path / "s.json"
    p.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=r"`threats\[0\]` has unknown field\(s\) \['colour'\]"):
        Scenario.from_json(p)
    p.write_text("{not json")
    with pytest.raises(ValueError, match="is not valid JSON"):
        Scenario.from_json(p)
    d = uah_jax.scenarios.map1().to_dict()
    d["threats"][1]["intention"] = 7
    p.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=r"`threats\[1\]\.intention` \(=7\) must be 1 or 2"):
        Scenario.from_json(p)


def _map1_dict_with(change):
    d = json.loads(json.dumps(uah_jax.scenarios.map1().to_dict()))
    change(d)
    return d


_GUN = {"c1": 0.6, "c2": 0.4, "tau1": 0.6, "tau2": 0.35, "zeta": 0.6, "max_slope_deg": 50.0,
        "mean_speed_kmh": 35.0}
_TRIANGLE = [[[[10, 10], [30, 10], [20, 30], [10, 10]]]]


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(bounds="0,10,0,10,0,1000"),
     "`bounds` (='0,10,0,10,0,1000') must be a sequence of 6 numbers"),
    (lambda d: d.update(bounds=[0, 10, 0, "10", 0, 1000]),
     "`bounds` (=[0, 10, 0, '10', 0, 1000]) must be a sequence of 6 numbers"),
    (lambda d: d.update(start=5), "`start` (=5) must be a sequence of 3 numbers"),
    (lambda d: d.pop("bounds"), "scenario: missing required field(s) `bounds`"),
    (lambda d: [d.pop(k) for k in ("name", "target")],
     "scenario: missing required field(s) `name`, `target`"),
    (lambda d: d.update(name=7), "`name` (=7) must be a string"),
    (lambda d: d["threats"][1].update(radius_km=-0.1),
     "`threats[1].radius_km` (=-0.1) must be > 0"),
    (lambda d: d["threats"][2].update(x="west"), "`threats[2].x` (='west') must be a number"),
    (lambda d: d["threats"][3].update(name=3), "`threats[3].name` (=3) must be a string"),
    (lambda d: d["threats"][0].pop("kind"), "`threats[0]`: missing required field(s) `kind`"),
    (lambda d: d.update(threats={"kind": "gun"}),
     "`threats` (={'kind': 'gun'}) must be a list of JSON objects"),
    (lambda d: d["threats"].__setitem__(1, "radar"),
     "`threats[1]` (='radar') must be a JSON object"),
    (lambda d: d["uah"].update(speed_kmh=0), "`uah.speed_kmh` (=0) must be > 0"),
    (lambda d: d["cost"].update(w1=-1), "`cost.w1` (=-1) must be >= 0"),
    (lambda d: d["motion"].update(gun={**_GUN, "c1": 2}),
     "`motion.gun.c1` (=2) must be in (0, 1) (eqs. 4, 9)"),
    (lambda d: d["motion"].update(gun={"c1": 0.5}),
     "`motion.gun`: missing required field(s) `c2`, `tau1`, `tau2`, `zeta`, `max_slope_deg`, "
     "`mean_speed_kmh`"),
    (lambda d: d["terrain"].update(style="alps"),
     "`terrain.style` (='alps') must be one of ['flat', 'map1', 'map2']"),
    (lambda d: d["terrain"].update(geo={"crs": "EPSG:32633", "origin_e": "x"}),
     "`terrain.geo.origin_e` (='x') must be a finite number"),
    (lambda d: d["terrain"].update(geo={"origin_e": 1.0}),
     "`terrain.geo`: missing required field(s) `crs`"),
    (lambda d: d.update(terrain="flat"), "`terrain` (='flat') must be a JSON object"),
    (lambda d: d.update(zones=[{"polygons": _TRIANGLE, "name": "A", "margin_km": -1}]),
     "`zones[0].margin_km` (=-1) must be > 0"),
    (lambda d: d.update(zones=[{"polygons": _TRIANGLE}, {"polygons": _TRIANGLE,
                                                          "kind": "wall"}]),
     "`zones[1].kind` (='wall') must be one of ('radar', 'missile', 'gun')"),
    (lambda d: d.update(zones=[{"polygons": [[[[0, 0], [10, 0], [0, 10], [10, 10], [0, 0]]]],
                                "name": "A"}]),
     "zones[0] ('A'): self-intersection: edge 1 (10, 0) -> (0, 10) meets edge 3 (10, 10) "
     "-> (0, 0)"),
])
def test_json_messages_name_the_field_by_its_path(tmp_path, change, message):
    d = _map1_dict_with(change)
    with pytest.raises(ValueError) as e:  # a wrong type in a JSON file is a bad value too
        Scenario.from_dict(d)
    assert str(e.value) == message
    for leak in ("\n", "Traceback", "__init__", "could not convert", "positional argument"):
        assert leak not in str(e.value)
    p = tmp_path / "s.json"  # the same through a file
    p.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=re.escape(message)):
        Scenario.from_json(p)


def test_python_construction_keeps_bare_field_names():
    # Outside from_dict a value has no path: the rule names the bare field.
    with pytest.raises(ValueError, match=r"^`radius_km` \(=-0.1\) must be > 0$"):
        Threat("radar", 1.0, 1.0, radius_km=-0.1)
    with pytest.raises(ValueError, match=r"^`speed_kmh` \(=0.0\) must be > 0$"):
        UAHParams(speed_kmh=0.0)
    with pytest.raises(TypeError, match=r"^`bounds` \(='0,1,0,1,0,1'\) must be a sequence"):
        _base(bounds="0,1,0,1,0,1")
    from uah_jax.scenario import NoFlyZone

    with pytest.raises(ValueError, match=r"^`zone 'A'.kind` \(='wall'\)"):
        NoFlyZone(polygons=_TRIANGLE, name="A", kind="wall")


_OLD_THREAT_KEYS = ["kind", "x", "y", "heading_deg", "speed_kmh", "intention", "radius_km"]


def test_threat_name_is_left_out_of_the_json_when_empty(tmp_path):
    t = Threat("gun", 10.0, 10.0)
    assert t.name == ""
    with pytest.raises(ValueError, match=r"`name` \(=5\) must be a string"):
        Threat("gun", 10.0, 10.0, name=5)
    # The presets write what they wrote before names existed: the same keys, in order.
    for s in (uah_jax.scenarios.map1(), uah_jax.scenarios.map2()):
        d = s.to_dict()
        assert [list(td) for td in d["threats"]] == [_OLD_THREAT_KEYS] * len(s.threats)
        assert Scenario.from_dict(d) == s
    # A named threat keeps its name (the last key) through JSON.
    s = _base(threats=(Threat("gun", 10.0, 10.0, name="SA-6"), Threat("radar", 20.0, 20.0)))
    d = s.to_dict()
    assert list(d["threats"][0]) == _OLD_THREAT_KEYS + ["name"]
    assert d["threats"][0]["name"] == "SA-6" and "name" not in d["threats"][1]
    s.to_json(tmp_path / "s.json")
    back = Scenario.from_json(tmp_path / "s.json")
    assert back == s and back.threats[0].name == "SA-6"
    # from_dict accepts an explicit empty name as well.
    d["threats"][1]["name"] = ""
    assert Scenario.from_dict(d) == s


# -- JSON round trips ---------------------------------------------------------------------

@pytest.mark.parametrize("name", ["map1", "map2"])
def test_preset_json_round_trip(tmp_path, name):
    s = uah_jax.scenarios.get(name)
    p = tmp_path / f"{name}.json"
    s.to_json(p)
    back = Scenario.from_json(p)
    assert back == s
    back.to_json(tmp_path / "again.json")
    assert (tmp_path / "again.json").read_text() == p.read_text()
    np.testing.assert_array_equal(back.heights(), s.heights())


def test_user_scenario_with_dem_file_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    dem = (rng.uniform(0, 200, size=(26, 51))).astype(np.float32)
    np.save(tmp_path / "dem.npy", dem)
    s = Scenario(name="user", bounds=(10.0, 60.0, 5.0, 30.0, 0.0, 800.0),
                 start=(11.0, 6.0, 300.0), target=(59.0, 29.0, 300.0), cell_km=1.0,
                 terrain=TerrainSpec.from_file(tmp_path / "dem.npy"),
                 threats=(Threat("gun", 30.0, 20.0, heading_deg=135.0, intention=2,
                                 radius_km=5.0, speed_kmh=12.5),),
                 uah=UAHParams(max_turn_deg=None), cost=CostParams(kappa2=2.0))
    s.to_json(tmp_path / "user.json")
    back = Scenario.from_json(tmp_path / "user.json")
    assert back == s
    np.testing.assert_array_equal(back.heights(), dem)
    t = back.terrain_model()
    assert float(t.x_min) == 10.0 and float(t.y_min) == 5.0
    # A hand-written file with a relative DEM path resolves against the JSON's folder.
    d = json.loads((tmp_path / "user.json").read_text())
    d["terrain"]["path"] = "dem.npy"
    sub = tmp_path / "rel.json"
    sub.write_text(json.dumps(d))
    assert Scenario.from_json(sub).terrain.path == str(tmp_path / "dem.npy")


# -- presets --------------------------------------------------------------------------------

def test_presets_follow_table_2_with_spec_corrections():
    m1, m2 = uah_jax.scenarios.map1(), uah_jax.scenarios.map2()
    assert m1.bounds == (0.0, 200.0, 0.0, 200.0, 0.0, 1000.0)
    assert m1.target[:2] == (200.0, 200.0)  # printed (200, 203) is outside the map
    assert [t.radius_km for t in m1.threats] == [40.0, 35.0, 35.0, 30.0]
    assert [(t.x, t.y) for t in m2.threats][5] == (255.0, 262.0)  # printed (255, 622)
    assert [t.radius_km for t in m2.threats] == [35.0, 35.0, 30.0, 40.0, 35.0, 40.0]
    assert {t.intention for t in m2.threats} == {1, 2}
    for s in (m1, m2):
        t = s.terrain_model()
        for p in (s.start, s.target):  # raised to terrain + H_safe where needed
            assert p[2] >= float(t.height(p[0], p[1])) + s.uah.h_safe - 1e-3
        assert s.grid_shape == (201, 201)
        assert s.heights().max() < s.bounds[5]


def test_map2_more_rugged_than_map1():
    def rugged(s):
        g = np.gradient(np.asarray(s.heights(), np.float64), s.cell_km * 1000)
        return float(np.mean(np.degrees(np.arctan(np.hypot(*g)))))

    m1, m2 = uah_jax.scenarios.map1(), uah_jax.scenarios.map2()
    # Mean terrain slope (degrees) is clearly larger on Map 2, and its relief higher.
    assert rugged(m2) > 1.2 * rugged(m1)
    assert m2.heights().max() > 1.5 * m1.heights().max()


# -- terrain --------------------------------------------------------------------------------

def test_generator_deterministic_and_styles():
    a = generate("map1", 3, (51, 61), (60.0, 50.0))
    b = generate("map1", 3, (51, 61), (60.0, 50.0))
    c = generate("map1", 4, (51, 61), (60.0, 50.0))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert a.dtype == np.float32 and a.shape == (51, 61)
    assert np.all(generate("flat", 0, (5, 5), (4.0, 4.0)) == 0)
    with pytest.raises(ValueError, match=r"terrain `style` \(='x'\)"):
        generate("x", 0, (5, 5), (4.0, 4.0))


def test_bilinear_sampling_against_reference():
    rng = np.random.default_rng(2)
    h = rng.uniform(0, 500, size=(13, 17)).astype(np.float32)
    t = Terrain.from_array(h, cell_km=0.5, x_min=3.0, y_min=-2.0)
    xs = rng.uniform(1.0, 3.0 + 16 * 0.5 + 2.0, size=200)  # includes points off the grid
    ys = rng.uniform(-4.0, -2.0 + 12 * 0.5 + 2.0, size=200)
    got = np.asarray(jax.jit(t.height)(jnp.asarray(xs, jnp.float32), jnp.asarray(ys, jnp.float32)))
    ref = [bilinear_ref(h.astype(np.float64), 0.5, 3.0, -2.0, x, y) for x, y in zip(xs, ys)]
    np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-3)
    # exact at nodes
    assert float(t.height(3.0 + 2 * 0.5, -2.0 + 5 * 0.5)) == pytest.approx(float(h[5, 2]))


def test_terrain_slope_and_gradient_on_a_plane():
    # h = 20 m per km in x: slope atan(0.02) along +x, 0 along y.
    x = np.arange(11) * 1.0
    h = np.tile(20.0 * x, (11, 1)).astype(np.float32)
    t = Terrain.from_array(h, 1.0)
    assert float(t.slope_between(2.0, 3.0, 3.0, 3.0)) == pytest.approx(math.atan(0.02), rel=1e-5)
    assert float(t.slope_between(3.0, 3.0, 2.0, 3.0)) == pytest.approx(-math.atan(0.02), rel=1e-5)
    assert float(t.slope_between(3.0, 2.0, 3.0, 3.0)) == pytest.approx(0.0, abs=1e-7)
    assert float(t.slope_between(3.0, 2.0, 3.0, 2.0)) == 0.0
    gx, gy = t.gradient(4.3, 5.1)
    assert float(gx) == pytest.approx(20.0, rel=1e-5) and float(gy) == pytest.approx(0.0, abs=1e-4)


def test_terrain_from_array_errors():
    with pytest.raises(ValueError, match=r"`heights` must be 2-D"):
        Terrain.from_array(np.zeros(5), 1.0)
    with pytest.raises(ValueError, match=r"`heights` holds 1 NaN or inf"):
        Terrain.from_array(np.array([[0.0, 1.0], [np.nan, 2.0]]), 1.0)
    with pytest.raises(ValueError, match=r"`cell_km` \(=-1.0\)"):
        Terrain.from_array(np.zeros((3, 3)), -1.0)


def test_png_and_npy_loading(tmp_path):
    from PIL import Image

    levels = (np.arange(12 * 9).reshape(9, 12) * 2).astype(np.uint8)
    Image.fromarray(levels).save(tmp_path / "dem.png")
    h = load_heights(tmp_path / "dem.png", z_scale=2.0, z_offset=10.0)
    np.testing.assert_array_equal(h, levels.astype(np.float32) * 2 + 10)
    np.testing.assert_array_equal(load_heights(tmp_path / "dem.png", flip_y=True),
                                  levels[::-1].astype(np.float32))
    with pytest.raises(ValueError, match=r"must end in one of"):
        load_heights(tmp_path / "dem.jpg")
    with pytest.raises(FileNotFoundError, match="DEM file not found"):
        load_heights(tmp_path / "missing.npy")
    np.save(tmp_path / "bad.npy", np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match=r"must be a 2-D height map, got shape \(2, 2, 2\)"):
        load_heights(tmp_path / "bad.npy")


@needs_dem
def test_real_dem_geotiff_loads_and_matches_npy():
    h = load_heights(DEM_TIF)
    assert h.shape == (879, 1045) and h.dtype == np.float32
    assert h.min() == pytest.approx(48.9, abs=0.1) and h.max() == pytest.approx(296.0, abs=0.1)
    np.testing.assert_array_equal(h, np.load(DEM_NPY).astype(np.float32))


@needs_dem
def test_real_dem_scenario_plans(tmp_path):
    cell = 0.005  # 5 m pixels
    s = Scenario(name="spso", bounds=(0.0, 1044 * cell, 0.0, 878 * cell, 0.0, 600.0),
                 start=(0.1, 0.1, 350.0), target=(5.1, 4.3, 350.0), cell_km=cell,
                 terrain=TerrainSpec.from_file(DEM_TIF),
                 threats=(Threat("radar", 2.5, 2.0, radius_km=1.0),),
                 uah=UAHParams(speed_kmh=60.0, h_safe=20.0), cost=CostParams(d_min_km=0.01))
    s.to_json(tmp_path / "spso.json")
    assert Scenario.from_json(tmp_path / "spso.json") == s
    p = uah_jax.make_problem(s, n_waypoints=10)
    E = jnp.concatenate([jnp.linspace(0.5, 4.0, 10), jnp.full(10, 400.0)])
    t = uah_jax.cost_terms(p, E)
    assert float(t.g3) == 0.0  # 400 m clears a terrain topping at 296 m + 20 m
    assert np.isfinite(float(uah_jax.path_cost(p, E)))


def test_terrain_replace_places_the_same_heights_on_the_globe():
    from uah_jax.georef import Geo

    s = uah_jax.scenarios.map1()
    placed = s.replace(terrain=s.terrain.replace(geo=Geo.local(-10.49, 105.61)))
    assert placed.terrain.seed == s.terrain.seed and placed.geo is not None
    np.testing.assert_array_equal(placed.heights(), s.heights())
    with pytest.raises(ValueError, match="terrain.style"):
        s.terrain.replace(style="nope")
