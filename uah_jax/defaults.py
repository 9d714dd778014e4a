"""The options whose right value depends on the world, derived from the scenario in one
place (``docs/model.md`` §11).

A constant tuned on the paper's 200 km map with 1 km cells breaks on a 5 m DEM of an
island or a 600 km theatre: a 2 km diffusion width is 400 cells of the first, a 2-minute
step is longer than the island's whole flight. :func:`defaults_for` computes every such
option from what the scenario says about the world — its cell size and extent, the
threats' speeds and action radii R_max, the helicopter's speed — and returns the values
it chose, each with the rule that gave it (:attr:`WorldDefaults.rules`). The forecast
(:func:`uah_jax.forecast`), the threat picture and the mission driver (:func:`uah_jax.fly`)
fill every option the caller leaves unset from it; an explicit value always wins, and
the options derived later from it follow it (a given ``dt_h`` sets the slices the crops
are sized for). A mission's record stores what was used (``Mission.options``).

The rules reproduce the paper's values on its own maps (Map 1 and Map 2: 2-minute slices,
``sigma`` 2 km, 0.5 km observation noise, 4 samples per segment at n = 16, the terrain's
cells for the forecast); only the crops and distance rows grow (83 / 63 cells on Map 1
against 64 / 48), around clouds that fitted already, which changes no zone or distance.
"""

from __future__ import annotations

import dataclasses
import math

from uah_jax.scenario import Scenario

__all__ = ["WorldDefaults", "defaults_for", "PAPER_DT_H", "FORECAST_NODES",
           "CROP_MEMORY_BYTES"]

#: The paper's slice and control step, h (2 simulated minutes): the longest one used.
PAPER_DT_H = 2.0 / 60.0
#: Most forecast-grid nodes along the map's longer side (the forecast's work and its
#: distance table grow with the number of nodes, not with the map's size in km).
FORECAST_NODES = 256
#: Cap of the forecast's crop buffers (occupancy, probability, zones: 9 bytes per node
#: per crop), bytes.
CROP_MEMORY_BYTES = 1 << 30

_STEPS_PER_FLIGHT = 30  # control steps at least, along the straight S→T flight
_SIGMA_PER_SPEED = 1.0 / 15.0  # sigma (km, 1 h ahead) per km/h of mean threat speed
_CLOUD_PER_DISTANCE = 1.0  # cloud width <= fastest speed x horizon (measured: <= 0.93)
_SAMPLE_PER_RADIUS = 0.2  # cost samples at most R_min / 5 apart along a segment
_MIN_SEGMENT_SAMPLES, _MAX_SEGMENT_SAMPLES = 4, 16
_MIN_CROP = 64


@dataclasses.dataclass(frozen=True)
class WorldDefaults:
    """The options :func:`defaults_for` chose (km, h, cells), with their rules.

    Attributes:
        horizon_h: the forecast's horizon: 1.5 × the straight S→T flight time.
        dt_h: forecast slice = threat motion step = control step.
        grid_cell_km: node spacing of the forecast's grid (a multiple of the terrain's).
        sigma: the diffusion's width one hour after the observation, km (eq. 17; it
            grows as the square root of the elapsed time, ``sigma_growth="sqrt"``).
        max_sigma: the largest width of any slice, km (sets the kernel's size).
        crop_cells: side of a particle cloud's window, forecast cells.
        distance_rows: rows of the exact distance pass, forecast cells.
        particles: forecast particles per threat.
        obs_sigma_km: the mission's observation noise, km.
        warn_tol_km: how much deeper a conflict must be to count as new, km.
        segment_samples: cost samples inside each segment (for ``n_waypoints``).
        n_waypoints: the n ``segment_samples`` was derived for.
        track_step_km: the largest spacing of a mission's recorded track, km.
        rules: ``{option: how it was derived}`` (or ``"given"``).
    """

    horizon_h: float
    dt_h: float
    grid_cell_km: float
    sigma: float
    max_sigma: float
    crop_cells: int
    distance_rows: int
    particles: int
    obs_sigma_km: float
    warn_tol_km: float
    segment_samples: int
    n_waypoints: int
    track_step_km: float
    rules: dict

    #: The names :meth:`forecast_options` returns.
    FORECAST = ("dt_h", "grid_cell_km", "sigma", "max_sigma", "crop_cells", "distance_rows",
                "particles")

    def forecast_options(self) -> dict:
        """The :func:`uah_jax.forecast` options among these (horizon excluded)."""
        return {k: getattr(self, k) for k in self.FORECAST}

    def to_dict(self) -> dict:
        """Every value and rule (JSON-able)."""
        return dataclasses.asdict(self)

    def table(self) -> str:
        """A plain-text table: option, value, rule."""
        rows = [(k, getattr(self, k)) for k in
                (f.name for f in dataclasses.fields(self) if f.name != "rules")]
        w = max(len(k) for k, _ in rows)
        return "\n".join(f"{k:<{w}}  {_fmt(v):>10}  {self.rules.get(k, '')}" for k, v in rows)


def _fmt(v) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def _speed(scenario: Scenario, t) -> float:
    return float(scenario.motion[t.kind].mean_speed_kmh if t.speed_kmh is None
                 else t.speed_kmh)


def defaults_for(scenario: Scenario, *, horizon_h: float | None = None,
                 n_waypoints: int = 16, **given) -> WorldDefaults:
    """The world-dependent options of a scenario (see the module docstring).

    Each option is derived from the scenario and the options before it; any of them
    given by keyword is kept as given and feeds the later rules.

    Args:
        scenario: the :class:`~uah_jax.Scenario` (with at least one threat for the
            forecast's rules; without threats they fall back to the terrain's cell).
        horizon_h: the forecast's horizon, h; default 1.5 × the straight flight time.
        n_waypoints: n of the plans (``segment_samples`` depends on the segment length).
        **given: explicit values of any :class:`WorldDefaults` field (``None``: derive
            it), and the forecast options the rules read (``truncate``,
            ``sigma_growth``); other names are ignored, so a forecast's whole options
            dict can be passed.

    Returns:
        :class:`WorldDefaults`.

    Raises:
        TypeError: a scenario that is not a :class:`~uah_jax.Scenario`.

    Examples:
        >>> d = uah_jax.defaults_for(uah_jax.scenarios.map1())
        >>> d.dt_h * 60, d.sigma, d.crop_cells
        (2.0, 2.0, 83)
        >>> print(d.table())
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"`scenario` (={scenario!r}) must be a Scenario")
    rules: dict = {}
    val: dict = {}

    def pick(name, rule, fn):
        if given.get(name) is not None:
            val[name], rules[name] = given[name], "given"
        else:
            val[name], rules[name] = fn(), rule
        return val[name]

    (sx, sy, _), (tx, ty, _) = scenario.start, scenario.target
    straight_h = math.hypot(tx - sx, ty - sy) / scenario.uah.speed_kmh
    cell = float(scenario.cell_km)
    threats = scenario.threats
    speeds = [_speed(scenario, t) for t in threats]
    fastest = max([max(v, float(scenario.motion[t.kind].mean_speed_kmh))
                   for v, t in zip(speeds, threats)], default=0.0)
    r_min = min([t.radius_km for t in threats], default=cell)
    h_nodes, w_nodes = scenario.grid_shape

    horizon = float(1.5 * straight_h if horizon_h is None else horizon_h)
    rules["horizon_h"] = "1.5 x straight S-T flight time" if horizon_h is None else "given"
    dt = pick("dt_h", f"min(2 min, straight flight time / {_STEPS_PER_FLIGHT})",
              lambda: min(PAPER_DT_H, straight_h / _STEPS_PER_FLIGHT))

    def grid_cell():
        by_nodes = math.ceil((max(h_nodes, w_nodes) - 1) / FORECAST_NODES)
        by_radius = max(1, math.floor(r_min / (4.0 * cell) + 1e-9))
        return cell * max(1, min(by_nodes, by_radius))

    gc = pick("grid_cell_km", f"terrain cell x the smallest factor giving <= "
              f"{FORECAST_NODES} nodes a side, and <= R_min / 4", grid_cell)
    sigma = pick("sigma", "mean threat speed x 1 h / 15",
                 lambda: _SIGMA_PER_SPEED * (sum(speeds) / len(speeds) if speeds else 0.0))
    growth = given.get("sigma_growth", "sqrt")
    n_slices = int(math.ceil(horizon / dt - 1e-9)) + 1
    max_sigma = pick("max_sigma", "the widest slice's sigma",
                     lambda: float(sigma) * (min(math.sqrt((n_slices - 1) * dt), 1.0)
                                             if growth == "sqrt" else 1.0))
    truncate = float(given.get("truncate", 3.0))
    reach = int(math.floor(truncate * max_sigma / gc + 1e-9)) if max_sigma > 0 else 0
    obs = pick("obs_sigma_km", "R_min / 60", lambda: r_min / 60.0)
    hf = int(math.ceil((h_nodes - 1) * cell / gc - 1e-9)) + 1
    wf = int(math.ceil((w_nodes - 1) * cell / gc - 1e-9)) + 1
    k = max(1, len(threats))

    def crop():
        need = (_CLOUD_PER_DISTANCE * fastest * horizon + 4.0 * obs) / gc + 2 * reach
        c = min(max(_MIN_CROP, int(math.ceil(need - 1e-9))), max(hf, wf))
        cap = int(math.sqrt(CROP_MEMORY_BYTES / (9.0 * k * n_slices)))
        return max(1, min(c, cap))

    c = pick("crop_cells", f"fastest threat x horizon + 4 obs_sigma + 2 kernel radii, "
             f">= {_MIN_CROP}, <= the grid and {CROP_MEMORY_BYTES >> 20} MiB", crop)
    pick("distance_rows", "3/4 of crop_cells", lambda: min(c, int(math.ceil(0.75 * c))))
    pick("particles", "512 (the forecast's default)", lambda: 512)
    pick("warn_tol_km", "the forecast grid's cell", lambda: float(gc))
    seg = math.hypot(tx - sx, ty - sy) / (n_waypoints + 1)
    pick("segment_samples", f"points <= R_min / 5 apart, in [{_MIN_SEGMENT_SAMPLES}, "
         f"{_MAX_SEGMENT_SAMPLES}]",
         lambda: min(_MAX_SEGMENT_SAMPLES, max(_MIN_SEGMENT_SAMPLES, int(math.ceil(
             seg / (_SAMPLE_PER_RADIUS * r_min) - 1e-9)) - 1)))
    pick("track_step_km", "min(terrain cell, R_min / 8)", lambda: min(cell, r_min / 8.0))
    rules["n_waypoints"] = "given"
    f = lambda name, typ: typ(val[name])  # noqa: E731
    return WorldDefaults(
        horizon_h=horizon, dt_h=f("dt_h", float), grid_cell_km=f("grid_cell_km", float),
        sigma=f("sigma", float), max_sigma=f("max_sigma", float),
        crop_cells=f("crop_cells", int), distance_rows=f("distance_rows", int),
        particles=f("particles", int), obs_sigma_km=f("obs_sigma_km", float),
        warn_tol_km=f("warn_tol_km", float), segment_samples=f("segment_samples", int),
        n_waypoints=int(n_waypoints), track_step_km=f("track_step_km", float), rules=rules)
