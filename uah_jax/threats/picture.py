"""The helicopter's picture of the threats: what a plan is made against, and what the
collision-warning check reads (the paper's Fig. 2; ``docs/model.md`` §7).

One object serves every replanning strategy, so the mission driver holds no
field-building code:

* a :class:`ThreatPicture` is the static part, fixed for a whole mission: how the
  threats are seen (``"forecast"``: the Monte Carlo forecast's no-fly zones, sec. 3.2;
  ``"static"``: the threats as static discs at their newest observed positions), the
  forecast's options and horizon, the threat slots, and the scenario's no-fly polygons
  (``Scenario.zones``, stacked after the threats in every field, ``docs/model.md`` §10.5);
* a :class:`PictureView` is one observation's picture, an immutable value:
  :meth:`ThreatPicture.observe` makes it from observed threat states,
  :meth:`ThreatPicture.for_planning` completes it into the field a plan is made against
  (the forecast over the whole horizon with its distance table, eqs. 19–20), and
  :meth:`ThreatPicture.margins` gives ``d_b - R_max`` of every threat and zone at timed
  points of a path, the quantity the warning check compares with 0.

Laziness, for speed and without changing any result: a check-only observation computes
the forecast's zones only up to just past the plan's arrival (``live_h``) and no
distance table; a plan made from that view first recomputes it over the whole horizon
with the same key (the zones on the shared slices are the same) and adds the table.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from uah_jax.scenario import THREAT_KINDS, Scenario
from uah_jax.threats.field import static_field
from uah_jax.threats.forecast.api import add_table, default_horizon, refresh_zones
from uah_jax.threats.forecast.config import ForecastOptions, split_options
from uah_jax.threats.forecast.inputs import (
    PreparedForecast,
    prepare_forecast,
    resolve_options,
)
from uah_jax.threats.motion import ThreatState
from uah_jax.threats.polygons import polygon_field, stack_fields
from uah_jax.threats.slots import ThreatSlots, threat_slots

__all__ = ["PICTURE_KINDS", "ThreatPicture", "PictureView", "threat_picture"]

#: How a :class:`ThreatPicture` sees the threats.
PICTURE_KINDS = ("forecast", "static")


class PictureView(NamedTuple):
    """One observation's picture of the threats (immutable; see the module docstring).

    Attributes:
        t: observation time, h.
        forecast: the forecast (``"forecast"`` pictures; zones, with a distance table
            once :meth:`ThreatPicture.for_planning` has run), else ``None``.
        field: the field a plan is made against (threats then no-fly polygons); ``None``
            for a forecast view not yet completed for planning.
        static_xy: ``[K, 2]`` float32 observed positions (``"static"`` pictures).
        pending: ``(key, states, noise)`` of a forecast computed only up to ``live_h``
            (:meth:`ThreatPicture.for_planning` recomputes it whole), else ``None``.
        near: ``(points, times, valid)`` the view was made for (``observe``'s
            ``near``), else ``None``.
    """

    t: float
    forecast: Any = None
    field: Any = None
    static_xy: Any = None
    pending: Any = None
    near: Any = None


@jax.jit
def _field_margins(field, x, y, t):
    """``[K + Z, P]`` km: ``d_b - R_max`` of every slot of a threat field at the points
    (+inf for inactive slots)."""
    d2, _ = field.sample(x, y, t)
    margin = jnp.sqrt(d2) - field.radius[:, None]
    return jnp.where(field.active[:, None], margin, jnp.inf)


@jax.jit
def _forecast_margins(fc, zone_f, x, y, t):
    """``[K + Z, P]`` km: ``d_b - R_max`` against a forecast's zones (exact point-to-zone
    distances, :meth:`~uah_jax.threats.Forecast.distance_at`; no distance table) and the
    scenario's polygon zones (``zone_f``, or ``None``)."""
    m = fc.distance_at(x, y, t) - fc.radius[:, None]
    if zone_f is not None:
        m = jnp.concatenate([m, _field_margins(zone_f, x, y, t)], axis=0)
    return m


@jax.jit
def _near_margins(near_distance, radius, zone_f, x, y, t):
    m = near_distance - radius[:, None]
    if zone_f is not None:
        m = jnp.concatenate([m, _field_margins(zone_f, x, y, t)], axis=0)
    return m


@dataclasses.dataclass(frozen=True, eq=False)
class ThreatPicture:
    """How the helicopter sees the threats during one mission (module docstring).

    Build it with :func:`threat_picture`. Attributes:
        kind: one of :data:`PICTURE_KINDS`.
        scenario: the :class:`~uah_jax.Scenario`.
        horizon_h: the forecast's horizon, h (every observation forecasts this far, so
            the compiled programs keep their shapes).
        options: the :func:`uah_jax.forecast` options (flat dict, validated), with the
            world-dependent ones the caller left unset derived from the scenario
            (:func:`uah_jax.defaults_for`).
        split: the same options sorted by where they act
            (:class:`~uah_jax.threats.forecast.config.ForecastOptions`).
        prepared: the forecast's observation-independent inputs, built once
            (:class:`~uah_jax.threats.forecast.inputs.PreparedForecast`; ``None`` for a
            static picture).
        slots: the scenario's :class:`~uah_jax.threats.ThreatSlots`.
        zones: the scenario's no-fly polygons as one
            :class:`~uah_jax.threats.PolygonField`, or ``None`` without zones.
        radius: ``[K + Z]`` float64 R_max of every threat, then every zone's margin, km.
        kinds: ``K + Z`` names (``"radar"``, ``"missile"``, ``"gun"``, ``"zone"``).
    """

    kind: str
    scenario: Scenario
    horizon_h: float
    options: dict
    split: ForecastOptions
    prepared: PreparedForecast | None
    slots: ThreatSlots
    zones: Any
    radius: np.ndarray
    kinds: tuple

    @property
    def predictive(self) -> bool:
        """True for a forecast picture."""
        return self.kind == "forecast"

    @property
    def dt_h(self) -> float:
        """The forecast's slice interval, h (also the true world's motion step)."""
        return float(self.split.host.dt_h)

    @property
    def speed_model(self) -> str:
        """The motion model's speed model (``docs/model.md``), shared with the world."""
        return self.split.host.speed_model

    def _with_zones(self, field):
        return field if self.zones is None else stack_fields(field, self.zones)

    def observe(self, key, t: float, states: ThreatState, noise: float = 0.0, *,
                live_h: float | None = None, near=None) -> PictureView:
        """The picture from observed threat ``states`` at time ``t`` h.

        Args:
            key: typed PRNG key of this forecast (unused by static pictures).
            t: the observation time, h.
            states: the observed :class:`~uah_jax.threats.ThreatState` ``[K]``.
            noise: position noise of the observation, km (the forecast's particles
                start with it).
            live_h: forecast only the slices up to ``t + live_h`` (a check-only
                observation); ``None``: the whole horizon.
            near: ``(points [P, >=2], times [P], valid [P])``: with ``live_h``, the
                timed points the view's :meth:`margins` will be asked about: only the
                threats' zones those points could be within R_max of are computed
                (:func:`~uah_jax.threats.forecast.api.refresh_zones`); their margins
                are then the full forecast's where they are <= 0 (a conflict), and
                farther ones may read +inf. A forecast picture only.
        """
        if self.predictive:
            # obs_sigma_km is a traced forecast parameter: the observation's noise
            fc = refresh_zones(key, self._prepared_with_noise(noise), t, states,
                               live_h=live_h, near=near)
            jax.block_until_ready(fc.zone_crop)
            return PictureView(t, forecast=fc,
                               pending=None if live_h is None else (key, states, noise),
                               near=near)
        xy = _xy(states).astype(np.float32)
        field = jax.block_until_ready(self._with_zones(static_field(self.scenario, positions=xy)))
        return PictureView(t, field=field, static_xy=xy)

    def _prepared_with_noise(self, noise: float) -> PreparedForecast:
        """The prepared forecast with the observation's noise as its ``obs_sigma_km``
        (a traced :class:`~uah_jax.threats.ForecastParams` number: no recompilation)."""
        opts = self.prepared.options
        return self.prepared._replace(options=opts._replace(
            params=opts.params._replace(obs_sigma_km=noise)))

    def complete(self, view: PictureView) -> PictureView:
        """``view`` over the whole horizon (recomputed with the same key if it was
        computed only up to ``live_h``)."""
        if view.pending is None:
            return view
        key, states, noise = view.pending
        return self.observe(key, view.t, states, noise)

    def with_table(self, view: PictureView) -> PictureView:
        """``view`` with the field a plan is made against: the forecast's distance table
        (eqs. 19–20) and the polygons. A completed view (:meth:`complete`) only."""
        if view.field is not None:
            return view
        if view.pending is not None:
            raise ValueError("complete the view (ThreatPicture.complete) before its table")
        cfg, _, host = self.split
        fc = add_table(view.forecast, self.scenario, distance_rows=cfg.distance_rows,
                       field_dtype=cfg.field_dtype, check=host.check,
                       grid_cell_km=host.grid_cell_km)
        return view._replace(forecast=fc,
                             field=jax.block_until_ready(self._with_zones(fc.field())))

    def for_planning(self, view: PictureView) -> PictureView:
        """``with_table(complete(view))``: the view a plan is made against."""
        return self.with_table(self.complete(view))

    def health(self, view: PictureView) -> tuple[bool, bool]:
        """``(fits, exact)`` of a view's forecast: every active cloud fit its crop
        (``Forecast.fits``), every zone its distance rows (``Forecast.exact``; ``True``
        before the table); ``(True, True)`` for a static picture. One small
        device-to-host read: what the mission driver reports once per mission instead of
        a warning per forecast."""
        fc = view.forecast
        if fc is None:
            return True, True
        fits, exact = jax.device_get((jnp.all(fc.fits | ~fc.active[:, None]),
                                      True if fc.exact is None else jnp.all(fc.exact)))
        return bool(fits), bool(exact)

    def margins(self, view: PictureView, points, times) -> np.ndarray:
        """``[K + Z, P]`` float64 km: ``d_b - R_max`` of every threat and zone at
        ``points [P, >=2]`` (x, y km) timed ``times [P]`` h (+inf for inactive slots).

        A forecast view reads its zones exactly (no distance table), so a view with or
        without its table gives the same margins from one compiled program.
        """
        q = np.asarray(points)
        x, y = jnp.asarray(q[:, 0], jnp.float32), jnp.asarray(q[:, 1], jnp.float32)
        tq = jnp.asarray(times, jnp.float32)
        if view.forecast is not None:
            m = _forecast_margins(view.forecast._replace(table=None, exact=None), self.zones,
                                  x, y, tq)
        else:
            m = _field_margins(view.field, x, y, tq)
        return np.asarray(jax.device_get(m), np.float64)

    def near_margins(self, view: PictureView) -> np.ndarray | None:
        """``[K + Z, P]`` float64 km: the :meth:`margins` of the points a view was made
        for (``observe(..., near=...)``), computed with the forecast, or ``None`` for
        another view. Equal to ``margins(view, points, times)`` wherever that is <= 0;
        +inf where a threat's zones are farther than R_max (``docs/model.md`` §7)."""
        fc = view.forecast
        if view.near is None or fc is None or fc.near_distance is None:
            return None
        q = np.asarray(view.near[0])
        x, y = jnp.asarray(q[:, 0], jnp.float32), jnp.asarray(q[:, 1], jnp.float32)
        return np.asarray(jax.device_get(_near_margins(fc.near_distance, fc.radius,
                                                       self.zones, x, y,
                                                       jnp.asarray(view.near[1],
                                                                   jnp.float32))), np.float64)

    def zone_record(self, view: PictureView) -> tuple[np.ndarray, np.ndarray]:
        """``(times [S], discs [K, S, 3])`` of a view's zones for a plan's record: the
        forecast's slice times and its zones as equal-area discs (centre x, y km,
        radius km), or the static threats' positions at the view's time (radius 0)."""
        if view.forecast is not None:
            return np.asarray(view.forecast.times, np.float64), view.forecast.zone_discs()
        xy = np.asarray(view.static_xy, np.float64)
        return (np.asarray([view.t]),
                np.concatenate([xy, np.zeros((xy.shape[0], 1))], axis=-1)[:, None, :])


def threat_picture(scenario: Scenario, kind: str = "forecast", *,
                   forecast_options: dict | None = None,
                   horizon_h: float | None = None) -> ThreatPicture:
    """The :class:`ThreatPicture` of a scenario.

    Args:
        scenario: the :class:`~uah_jax.Scenario`.
        kind: one of :data:`PICTURE_KINDS`.
        forecast_options: :func:`uah_jax.forecast` options (validated here); they must
            not set ``horizon_h``, ``t0`` or ``states`` (the picture does).
        horizon_h: the forecast's horizon, h; default
            :func:`~uah_jax.threats.default_horizon`.

    Raises:
        ValueError: an unknown kind or a bad forecast option.
    """
    if kind not in PICTURE_KINDS:
        raise ValueError(f"`kind` (={kind!r}) must be one of {PICTURE_KINDS}")
    if not isinstance(scenario, Scenario):
        raise TypeError(f"`scenario` (={scenario!r}) must be a Scenario")
    opts = {} if forecast_options is None else dict(forecast_options)
    for bad in ("horizon_h", "t0", "states"):
        if bad in opts:
            raise ValueError(f"`forecast_options` must not set {bad!r} (the driver does)")
    split_options(opts)  # validates the caller's options now, naming them
    horizon = default_horizon(scenario) if horizon_h is None else float(horizon_h)
    opts = resolve_options(scenario, horizon, opts)
    split = split_options(opts)
    slots = threat_slots(scenario)
    zones = polygon_field(scenario) if scenario.zones else None
    radius = np.concatenate([np.asarray(slots.radius, np.float64),
                             [scenario.zone_margin_km(z) for z in scenario.zones]])
    kinds = tuple([THREAT_KINDS[int(c)] for c in slots.kind] + ["zone"] * len(scenario.zones))
    prepared = prepare_forecast(scenario, horizon, **opts) if kind == "forecast" else None
    return ThreatPicture(kind, scenario, horizon, opts, split, prepared, slots, zones, radius,
                         kinds)


def _xy(states: ThreatState) -> np.ndarray:
    return np.stack([np.asarray(states.x, np.float64), np.asarray(states.y, np.float64)], -1)
