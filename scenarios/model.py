"""The scenario: the world a route is planned, flown and checked in.

Every value is a frozen dataclass validated on construction; every default of the scenario
format lives here, as a dataclass field default, and nowhere else (README "Scenario file"
documents them from this module). Geometry is held in the local frame (metres, x east,
y north; see :mod:`scenarios.frame`) as shapely objects.

A field check that fails raises :class:`FieldError` naming the field; the loader prefixes the
file and section, so the user reads ``FILE: section.field: what is wrong``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import shapely
from shapely.geometry import LineString, Point, Polygon
from shapely.validation import explain_validity

from .errors import ScenarioError
from .options import (
    MAX_ALTITUDE_M,
    MAX_LOG_RATE_HZ,
    MAX_RATE_HZ,
    MAX_SEED,
    MAX_VALIDATION_CASES,
    MAX_WIND_MPS,
    Algorithm,
    AltitudeRef,
    Crs,
    RadioModel,
    Turbulence,
)
from .terrain import Terrain

XY = tuple[float, float]


class FieldError(ScenarioError):
    """A value failed its check; ``field`` is the key inside its section."""

    def __init__(self, field_name: str, message: str) -> None:
        super().__init__(f"{field_name}: {message}")
        self.field = field_name
        self.reason = message


def _require(ok: bool, field_name: str, message: str) -> None:
    if not ok:
        raise FieldError(field_name, message)


def _positive(value: float, field_name: str) -> None:
    _require(math.isfinite(value) and value > 0, field_name, f"must be > 0, got {value}")


def _non_negative(value: float, field_name: str) -> None:
    _require(math.isfinite(value) and value >= 0, field_name, f"must be >= 0, got {value}")


def _finite(value: float, field_name: str) -> None:
    _require(math.isfinite(value), field_name, f"must be a finite number, got {value}")


def _compass(value: float, field_name: str) -> None:
    _require(
        math.isfinite(value) and 0 <= value <= 360,
        field_name,
        f"must be a compass direction in [0, 360] degrees, got {value}",
    )


@dataclass(frozen=True)
class Infrastructure:
    """The linear asset under surveillance and the corridor a route must stay in.

    ``row_m``: minimum horizontal separation from the line (right of way), metres.
    ``dof_m``: maximum horizontal separation (the camera's depth of field), metres.
    """

    line: LineString
    row_m: float
    dof_m: float

    def __post_init__(self) -> None:
        _require(isinstance(self.line, LineString) and not self.line.is_empty, "line", "is empty")
        _require(len(self.line.coords) >= 2, "line", "needs at least 2 points")
        _require(self.line.length > 0, "line", "has zero length")
        _non_negative(self.row_m, "row_m")
        _positive(self.dof_m, "dof_m")
        _require(
            self.row_m < self.dof_m,
            "row_m",
            f"must be less than dof_m ({self.row_m} >= {self.dof_m}): the corridor is empty",
        )

    @cached_property
    def corridor(self) -> Polygon | shapely.MultiPolygon:
        """The ROW/DOF band: points between ``row_m`` and ``dof_m`` from the line (both sides).

        Built from shapely buffers (polygonal approximations of the true offset curves); the
        route verifier uses exact distances, this is for display and grid building.
        """
        outer = self.line.buffer(self.dof_m, quad_segs=16)
        inner = self.line.buffer(self.row_m, quad_segs=16) if self.row_m > 0 else None
        return outer if inner is None else outer.difference(inner)

    def separation_m(self, x_m: float, y_m: float) -> float:
        """Horizontal distance from (x_m, y_m) to the nearest point of the line, metres."""
        return float(self.line.distance(Point(x_m, y_m)))


@dataclass(frozen=True)
class NoFlyZone:
    name: str
    polygon: Polygon | shapely.MultiPolygon

    def __post_init__(self) -> None:
        _require(bool(self.name), "name", "must not be empty")
        _require(not self.polygon.is_empty, "polygon", "is empty")
        _require(
            self.polygon.is_valid,
            "polygon",
            f"is not a valid polygon ({explain_validity(self.polygon)})",
        )
        _require(self.polygon.area > 0, "polygon", "has zero area")


@dataclass(frozen=True)
class BaseStation:
    """A ground receiver of the video uplink.

    ``position``: local (x_m, y_m). ``height_m``: antenna height above the ground at the
    station (the scenario's ``[terrain]``; mean sea level without it).
    ``azimuth_deg``/``beamwidth_deg``: optional sector antenna, boresight as a compass
    bearing (0 = north, clockwise) and full beamwidth; both or neither.
    ``max_range_m``: optional hard horizontal range (the seed's d_minSNR).
    """

    name: str
    position: XY
    height_m: float = 30.0
    gain_dbi: float = 0.0
    azimuth_deg: float | None = None
    beamwidth_deg: float | None = None
    max_range_m: float | None = None

    def __post_init__(self) -> None:
        _require(bool(self.name), "name", "must not be empty")
        _finite(self.height_m, "height_m")
        _finite(self.gain_dbi, "gain_dbi")
        _require(
            (self.azimuth_deg is None) == (self.beamwidth_deg is None),
            "beamwidth_deg" if self.beamwidth_deg is None else "azimuth_deg",  # the missing one
            "a sector antenna needs both azimuth_deg and beamwidth_deg (omit both for omni)",
        )
        if self.azimuth_deg is not None:
            _compass(self.azimuth_deg, "azimuth_deg")
        if self.beamwidth_deg is not None:
            _require(
                0 < self.beamwidth_deg <= 360,
                "beamwidth_deg",
                f"must be in (0, 360], got {self.beamwidth_deg}",
            )
        if self.max_range_m is not None:
            _positive(self.max_range_m, "max_range_m")

    @property
    def is_sector(self) -> bool:
        return self.azimuth_deg is not None


@dataclass(frozen=True)
class Mission:
    """``start``/``goal`` in local (x_m, y_m); true airspeed. ``altitude_ref``: whether
    ``altitude_m`` (and the route's and the sweep's altitudes) are above mean sea level or
    above the ground under the aircraft."""

    start: XY
    goal: XY
    altitude_m: float = 150.0
    altitude_tol_m: float = 30.0  # the check's band about the route's altitude, +-metres
    airspeed_mps: float = 30.0
    altitude_ref: AltitudeRef = AltitudeRef.MSL

    def __post_init__(self) -> None:
        # above mean sea level (the flat ground's height) or above the terrain: above the ground
        _positive(self.altitude_m, "altitude_m")
        _require(
            self.altitude_m <= MAX_ALTITUDE_M,
            "altitude_m",
            f"must be at most {MAX_ALTITUDE_M:g} m (no surveillance UAV flies higher), got"
            f" {self.altitude_m:g}",
        )
        _positive(self.altitude_tol_m, "altitude_tol_m")
        _positive(self.airspeed_mps, "airspeed_mps")
        _require(math.dist(self.start, self.goal) > 0, "goal", "is the same point as the start")


@dataclass(frozen=True)
class Aircraft:
    """``model``: a JSBSim aircraft (shipped with jsbsim, or under ``aircraft_dir``).

    ``max_turn_deg``: the planner's largest heading change at one waypoint (theta_Bmax).
    ``min_leg_m``: shortest leg that ends in a turn (L_min). ``max_bank_deg``: autopilot limit.
    ``aircraft_dir``: optional folder of JSBSim aircraft, relative to the scenario file.
    """

    model: str
    max_turn_deg: float = 30.0
    min_leg_m: float = 200.0
    max_bank_deg: float = 30.0
    aircraft_dir: str | None = None
    min_agl_m: float = 50.0  # the check's least height above the terrain (with [terrain])

    def __post_init__(self) -> None:
        _require(bool(self.model), "model", "must not be empty")
        _require(
            0 < self.max_turn_deg < 180,
            "max_turn_deg",
            f"must be in (0, 180), got {self.max_turn_deg}",
        )
        _non_negative(self.min_leg_m, "min_leg_m")
        _require(
            0 < self.max_bank_deg <= 60,
            "max_bank_deg",
            f"must be in (0, 60], got {self.max_bank_deg}",
        )
        _non_negative(self.min_agl_m, "min_agl_m")


@dataclass(frozen=True)
class Radio:
    """The UAV's transmitter and the link model (SPEC.md "Link budget")."""

    model: RadioModel = RadioModel.LOG_DISTANCE
    frequency_mhz: float = 2400.0
    bandwidth_mhz: float = 10.0
    tx_power_dbm: float = 23.0
    tx_gain_dbi: float = 2.0
    noise_figure_db: float = 5.0
    pathloss_exponent: float = 2.2  # log-distance only
    min_snr_db: float = -5.0  # below this there is no link (rate 0)
    shannon_alpha: float = 0.6  # attenuated Shannon: alpha * log2(1 + snr) ...
    max_spectral_eff: float = 4.4  # ... capped at this many bit/s/Hz

    def __post_init__(self) -> None:
        _positive(self.frequency_mhz, "frequency_mhz")
        _positive(self.bandwidth_mhz, "bandwidth_mhz")
        for name in ("tx_power_dbm", "tx_gain_dbi", "noise_figure_db", "min_snr_db"):
            _finite(getattr(self, name), name)
        _positive(self.pathloss_exponent, "pathloss_exponent")
        _require(
            0 < self.shannon_alpha <= 1,
            "shannon_alpha",
            f"must be in (0, 1], got {self.shannon_alpha}",
        )
        _positive(self.max_spectral_eff, "max_spectral_eff")


@dataclass(frozen=True)
class Storage:
    """On-board video buffer (megabytes) and the camera's bitrate (megabits per second)."""

    capacity_mb: float = 2000.0
    video_mbps: float = 8.0

    def __post_init__(self) -> None:
        _positive(self.capacity_mb, "capacity_mb")
        _positive(self.video_mbps, "video_mbps")


@dataclass(frozen=True)
class PlannerSettings:
    """``clearance_m``: the planner first keeps routes this far from every no-fly zone (the
    autopilot's largest deviation at a fly-by turn, bench/results/flight.txt: 18 m in a
    10 m/s wind), then, if no such route exists, plans with no clearance."""

    algorithm: Algorithm = Algorithm.CONSTRAINED_THETA
    cell_m: float = 10.0
    clearance_m: float = 20.0

    def __post_init__(self) -> None:
        _positive(self.cell_m, "cell_m")
        _non_negative(self.clearance_m, "clearance_m")


@dataclass(frozen=True)
class SimSettings:
    """JSBSim step rate, log rate, wind (speed and the compass direction it blows FROM)."""

    rate_hz: float = 120.0
    log_rate_hz: float = 10.0
    wind_mps: float = 0.0
    wind_from_deg: float = 270.0
    turbulence: Turbulence = Turbulence.NONE
    seed: int = 0

    def __post_init__(self) -> None:
        _positive(self.rate_hz, "rate_hz")
        _positive(self.log_rate_hz, "log_rate_hz")
        _require(
            self.rate_hz <= MAX_RATE_HZ,
            "rate_hz",
            f"must be at most {MAX_RATE_HZ:g} Hz, got {self.rate_hz:g}",
        )
        _require(
            self.log_rate_hz <= MAX_LOG_RATE_HZ,
            "log_rate_hz",
            f"must be at most {MAX_LOG_RATE_HZ:g} Hz, got {self.log_rate_hz:g}",
        )
        _require(
            self.log_rate_hz <= self.rate_hz,
            "log_rate_hz",
            f"must not exceed rate_hz ({self.log_rate_hz} > {self.rate_hz})",
        )
        _non_negative(self.wind_mps, "wind_mps")
        _require(
            self.wind_mps <= MAX_WIND_MPS,
            "wind_mps",
            f"must be at most {MAX_WIND_MPS:g} m/s, got {self.wind_mps:g}",
        )
        _compass(self.wind_from_deg, "wind_from_deg")
        _require(0 <= self.seed <= MAX_SEED, "seed", f"must be in [0, {MAX_SEED}], got {self.seed}")


@dataclass(frozen=True)
class Validation:
    """The conditions `fitl sweep` and the pytest plugin fly a route in (SPEC.md [validation]).

    ``samples == 0``: the full grid, wind speeds x directions x turbulence x seeds x aircraft.
    ``samples > 0``: that many Monte Carlo draws, wind speed and direction uniform over the
    [min, max] of their lists, seeded by ``seeds[0]``. ``aircraft``: models flown besides
    ``[aircraft] model``.
    """

    wind_mps: tuple[float, ...] = (0.0,)
    wind_from_deg: tuple[float, ...] = (270.0,)
    turbulence: tuple[Turbulence, ...] = (Turbulence.NONE,)
    seeds: tuple[int, ...] = (0,)
    aircraft: tuple[str, ...] = ()
    samples: int = 0

    def __post_init__(self) -> None:
        for name in ("wind_mps", "wind_from_deg", "turbulence", "seeds"):
            _require(len(getattr(self, name)) > 0, name, "must list at least one value")
        for v in self.wind_mps:
            _require(
                math.isfinite(v) and 0 <= v <= MAX_WIND_MPS,
                "wind_mps",
                f"every speed must be in [0, {MAX_WIND_MPS:g}] m/s, got {v:g}",
            )
        for v in self.wind_from_deg:
            _compass(v, "wind_from_deg")
        for v in self.seeds:
            _require(v >= 0, "seeds", f"every seed must be >= 0, got {v}")
        for v in self.aircraft:
            _require(bool(v), "aircraft", "names must not be empty")
        _require(
            0 <= self.samples <= MAX_VALIDATION_CASES,
            "samples",
            f"must be in [0, {MAX_VALIDATION_CASES}], got {self.samples}",
        )
        _require(
            self.case_count <= MAX_VALIDATION_CASES,
            "wind_mps",
            f"the grid has {self.case_count} cases (at most {MAX_VALIDATION_CASES})",
        )

    @property
    def case_count(self) -> int:
        """How many cases the table asks for (each aircraft counts, the scenario's own too)."""
        models = 1 + len(self.aircraft)
        if self.samples:
            return self.samples * len(self.turbulence) * models
        return (
            len(self.wind_mps)
            * len(self.wind_from_deg)
            * len(self.turbulence)
            * len(self.seeds)
            * models
        )


@dataclass(frozen=True)
class Scenario:
    """A fully resolved scenario; geometry in the local frame centred at ``origin``.

    ``origin``: (lon_deg, lat_deg) of the local frame. ``crs``: how the file wrote
    coordinates (kept so that :meth:`to_dict` writes them back the same way).
    """

    name: str
    crs: Crs
    origin: tuple[float, float]
    infrastructure: Infrastructure
    mission: Mission
    aircraft: Aircraft
    no_fly: tuple[NoFlyZone, ...] = ()
    base_stations: tuple[BaseStation, ...] = ()
    radio: Radio = field(default_factory=Radio)
    storage: Storage = field(default_factory=Storage)
    planner: PlannerSettings = field(default_factory=PlannerSettings)
    sim: SimSettings = field(default_factory=SimSettings)
    validation: Validation = field(default_factory=Validation)
    description: str = ""
    terrain: Terrain | None = None  # None: flat ground at mean sea level

    @property
    def d_zero_m(self) -> float:
        """Longest stretch the route may fly inside one coverage hole, metres.

        SPEC.md (the seed's storage constraint): ``capacity_mb * 8 / video_mbps * airspeed``,
        the distance flown while an empty buffer fills at the full video bitrate.
        """
        return self.storage.capacity_mb * 8.0 / self.storage.video_mbps * self.mission.airspeed_mps

    def to_dict(self) -> dict[str, Any]:
        """The resolved scenario as plain data (TOML layout, all defaults, geometry inline).

        Coordinates are written in ``crs`` as the file had them; this is what each flight log
        carries on ``/scenario`` and what :func:`scenarios.loader.parse_scenario` reads back.
        """
        from .dump import scenario_to_dict  # (it reads the model; the model does not import it)

        return scenario_to_dict(self)
