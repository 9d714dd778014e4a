"""Built-in scenarios: Map 1 and Map 2 of the paper's Table 2, corrected (docs/model.md §8.1).

Every constant the paper leaves open is chosen here, once, and listed in
``docs/model.md``: threat types, intentions and headings (the paper gives none), the
terrain generator's style and seed, and the cell size. Cost and helicopter constants are
the defaults of :class:`~uah_jax.scenario.CostParams` and
:class:`~uah_jax.scenario.UAHParams` (the defaults listed in docs/model.md §8.3).
"""

from __future__ import annotations

import math

from uah_jax.scenario import Scenario, TerrainSpec, Threat, UAHParams

__all__ = ["map1", "map2", "PRESETS", "get"]


def _lift(scenario: Scenario) -> Scenario:
    """Raises S and T to terrain + H_safe where the terrain is higher (docs/model.md §8.1)."""
    terrain = scenario.terrain_model(check=False)  # S and T may be under it until lifted
    h_safe = scenario.uah.h_safe
    out = {}
    for nm in ("start", "target"):
        x, y, z = getattr(scenario, nm)
        floor = float(terrain.height(x, y)) + h_safe
        # Round up to the next mm so the point is at or above terrain + H_safe.
        out[nm] = (x, y, z if z >= floor else math.ceil(floor * 1000.0) / 1000.0)
    return scenario.replace(**out)


def map1() -> Scenario:
    """Map 1: 200 × 200 km, z in [0, 1000] m, four threats (Table 2).

    The printed target (200, 203, 26) lies outside the map: it is moved to (200, 200).
    Threat choices (the paper gives none): a radar drifting south-east towards the S→T
    line, a missile battery heading north into it (evading), a gun heading west along it,
    and a missile battery heading north-east. Initial speeds are the type means.
    """
    threats = (
        Threat("radar", 21.0, 117.0, heading_deg=315.0, intention=1, radius_km=40.0),
        Threat("missile", 80.0, 40.0, heading_deg=90.0, intention=2, radius_km=35.0),
        Threat("gun", 157.0, 135.0, heading_deg=180.0, intention=1, radius_km=35.0),
        Threat("missile", 180.0, 30.0, heading_deg=45.0, intention=2, radius_km=30.0),
    )
    s = Scenario(
        name="map1",
        bounds=(0.0, 200.0, 0.0, 200.0, 0.0, 1000.0),
        start=(16.0, 17.0, 34.0),
        target=(200.0, 200.0, 26.0),
        cell_km=1.0,
        terrain=TerrainSpec(kind="generated", style="map1", seed=1),
        threats=threats,
        uah=UAHParams(),
    )
    return _lift(s)


def map2() -> Scenario:
    """Map 2: 400 × 400 km, z in [0, 1000] m, six threats (Table 2), more rugged terrain.

    The printed sixth threat (255, 622) lies outside the map: the preset uses (255, 262)
    (assumed transposed digits). Types alternate radar / missile / gun, intentions mix 1
    and 2, and four of the six head towards the S→T diagonal.
    """
    threats = (
        Threat("radar", 58.0, 220.0, heading_deg=315.0, intention=1, radius_km=35.0),
        Threat("missile", 80.0, 40.0, heading_deg=45.0, intention=2, radius_km=35.0),
        Threat("gun", 157.0, 190.0, heading_deg=0.0, intention=1, radius_km=30.0),
        Threat("radar", 164.0, 288.0, heading_deg=270.0, intention=2, radius_km=40.0),
        Threat("missile", 229.0, 227.0, heading_deg=135.0, intention=1, radius_km=35.0),
        Threat("gun", 255.0, 262.0, heading_deg=225.0, intention=2, radius_km=40.0),
    )
    s = Scenario(
        name="map2",
        bounds=(0.0, 400.0, 0.0, 400.0, 0.0, 1000.0),
        start=(18.0, 72.0, 127.0),
        target=(381.0, 363.0, 46.0),
        cell_km=2.0,
        terrain=TerrainSpec(kind="generated", style="map2", seed=2),
        threats=threats,
        uah=UAHParams(),
    )
    return _lift(s)


PRESETS = {"map1": map1, "map2": map2}


def get(name: str) -> Scenario:
    """A preset by name (``"map1"``, ``"map2"``).

    Raises:
        ValueError: for an unknown name.
    """
    if name not in PRESETS:
        raise ValueError(f"unknown scenario `name` (={name!r}); presets: {sorted(PRESETS)}")
    return PRESETS[name]()
