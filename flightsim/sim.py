"""The JSBSim wrapper: the only module that imports jsbsim.

One :class:`Simulator` owns one ``jsbsim.FGFDMExec``: quiet, no output files, started in the air
(trimmed, engine running) with wind and turbulence from the scenario. The flight loop talks to it
through a handful of typed properties; the hot path (:meth:`Simulator.run`, :meth:`state`,
:meth:`command`) reads and writes prefetched property nodes, never property paths, because a
Python round-trip per JSBSim step would cost as much as the step itself.

Units: JSBSim speaks feet, knots and degrees or radians; everything leaving this module is SI
(metres, m/s, radians unless the name says ``_deg``).
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any, NamedTuple

import jsbsim

from scenarios.model import Turbulence

from .errors import FlightError

_log = logging.getLogger(__name__)

FT_M = 0.3048  # international foot, metres
LBF_N = 4.4482216152605  # pound-force, newtons
LB_KG = 0.45359237  # avoirdupois pound, kilograms
SLUGFT2_KGM2 = 1.3558179483314  # slug square foot, kilogram square metres
SLUGFT3_KGM3 = 515.378818  # slug per cubic foot, kilograms per cubic metre

# MIL-F-8785C reference intensities, as tabulated in JSBSim's FGWinds.h:
# (windspeed at 20 ft AGL in ft/s, probability-of-exceedance curve index)
_MILSPEC: dict[Turbulence, tuple[float, int]] = {
    Turbulence.NONE: (0.0, 0),
    Turbulence.LIGHT: (25.0, 3),
    Turbulence.MODERATE: (50.0, 4),
    Turbulence.SEVERE: (75.0, 6),
}
_TURB_MILSPEC = 3  # FGWinds::tType ttMilspec (Dryden spectrum, MIL-F-8785C)


class Prop(StrEnum):
    """JSBSim property paths used by fitl (units in the path, JSBSim's own)."""

    # initial conditions
    IC_LAT_DEG = "ic/lat-geod-deg"
    IC_LON_DEG = "ic/long-gc-deg"
    IC_ALT_SL_FT = "ic/h-sl-ft"
    IC_TERRAIN_FT = "ic/terrain-elevation-ft"
    IC_VT_FPS = "ic/vt-fps"
    IC_PSI_DEG = "ic/psi-true-deg"
    IC_THETA_DEG = "ic/theta-deg"
    IC_VN_FPS = "ic/vn-fps"
    IC_VE_FPS = "ic/ve-fps"
    IC_VD_FPS = "ic/vd-fps"
    IC_WIND_MAG_FPS = "ic/vw-mag-fps"
    IC_WIND_DIR_DEG = "ic/vw-dir-deg"
    # environment; wind vector is where the air moves TO, north-east-down
    WIND_N_FPS = "atmosphere/wind-north-fps"
    WIND_E_FPS = "atmosphere/wind-east-fps"
    WIND_D_FPS = "atmosphere/wind-down-fps"
    TURB_TYPE = "atmosphere/turb-type"
    TURB_W20_FPS = "atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"
    TURB_SEVERITY = "atmosphere/turbulence/milspec/severity"
    RANDOM_SEED = "simulation/randomseed"
    DO_TRIM = "simulation/do_simple_trim"
    SET_RUNNING = "propulsion/set-running"
    STARTER = "propulsion/starter_cmd"
    GEAR_CMD = "gear/gear-cmd-norm"  # 0: up (retractable gear; fixed gear ignores it)
    GEAR_POS = "gear/gear-pos-norm"
    # state
    SIM_TIME_S = "simulation/sim-time-sec"
    LAT_RAD = "position/lat-geod-rad"
    LON_RAD = "position/long-gc-rad"
    ALT_SL_FT = "position/h-sl-ft"
    ALT_AGL_FT = "position/h-agl-ft"
    VT_FPS = "velocities/vt-fps"
    V_NORTH_FPS = "velocities/v-north-fps"
    V_EAST_FPS = "velocities/v-east-fps"
    V_DOWN_FPS = "velocities/v-down-fps"
    PHI_RAD = "attitude/phi-rad"
    THETA_RAD = "attitude/theta-rad"
    PSI_RAD = "attitude/psi-rad"
    P_RADPS = "velocities/p-rad_sec"
    Q_RADPS = "velocities/q-rad_sec"
    R_RADPS = "velocities/r-rad_sec"
    ALPHA_RAD = "aero/alpha-rad"
    BETA_RAD = "aero/beta-rad"
    WOW = "gear/wow"
    # the airframe (JSBSim's metrics and mass balance) and the engines' output
    WEIGHT_LBS = "inertia/weight-lbs"
    WING_AREA_SQFT = "metrics/Sw-sqft"
    SPAN_FT = "metrics/bw-ft"
    CHORD_FT = "metrics/cbarw-ft"
    IXX_SLUGFT2 = "inertia/ixx-slugs_ft2"
    IYY_SLUGFT2 = "inertia/iyy-slugs_ft2"
    IZZ_SLUGFT2 = "inertia/izz-slugs_ft2"
    RHO_SLUGFT3 = "atmosphere/rho-slugs_ft3"
    # controls (normalised, JSBSim signs: +aileron rolls right, +elevator pitches nose down)
    AILERON = "fcs/aileron-cmd-norm"
    ELEVATOR = "fcs/elevator-cmd-norm"
    RUDDER = "fcs/rudder-cmd-norm"
    THROTTLE = "fcs/throttle-cmd-norm"
    MIXTURE = "fcs/mixture-cmd-norm"
    PITCH_TRIM = "fcs/pitch-trim-cmd-norm"
    ROLL_TRIM = "fcs/roll-trim-cmd-norm"
    YAW_TRIM = "fcs/yaw-trim-cmd-norm"


@dataclass(frozen=True)
class InitialState:
    """Where and how the flight starts: WGS84 position, altitude above MSL, true airspeed,
    true heading (compass, 0 = north, clockwise), pitch attitude (nose up positive: where
    JSBSim's trim fails, the start keeps it; a trim finds its own)."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    airspeed_mps: float
    heading_deg: float
    pitch_deg: float = 0.0

    def __post_init__(self) -> None:
        for name in ("lat_deg", "lon_deg", "alt_m", "airspeed_mps", "heading_deg", "pitch_deg"):
            if not math.isfinite(getattr(self, name)):
                raise FlightError(f"initial state: {name} must be finite")
        if self.airspeed_mps <= 0:
            raise FlightError(f"initial state: airspeed_mps must be > 0, got {self.airspeed_mps}")


@dataclass(frozen=True)
class Environment:
    """Steady wind (speed, compass direction it blows FROM) and Milspec turbulence."""

    wind_mps: float = 0.0
    wind_from_deg: float = 270.0
    turbulence: Turbulence = Turbulence.NONE
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.wind_mps) and self.wind_mps >= 0):
            raise FlightError(f"wind speed must be >= 0 m/s, got {self.wind_mps}")
        if not math.isfinite(self.wind_from_deg):
            raise FlightError(f"wind direction must be finite, got {self.wind_from_deg}")
        if self.seed < 0:
            raise FlightError(f"seed must be >= 0, got {self.seed}")


def wind_ned_mps(wind_mps: float, wind_from_deg: float) -> tuple[float, float]:
    """(north, east) components, m/s, of the air's velocity for a wind of ``wind_mps`` blowing
    FROM compass bearing ``wind_from_deg`` (meteorological convention: the air moves the other
    way, so a wind from 270 deg pushes east)."""
    b = math.radians(wind_from_deg)
    return -wind_mps * math.cos(b), -wind_mps * math.sin(b)


def crab_air_velocity_mps(
    airspeed_mps: float, track_deg: float, wind_n_mps: float, wind_e_mps: float
) -> tuple[float, float]:
    """(north, east) air-relative velocity, m/s, of magnitude ``airspeed_mps`` whose sum with
    the wind lies along compass ``track_deg`` (the wind triangle; the crosswind component is
    cancelled, the along-track one adds to the ground speed). With a crosswind stronger than
    the airspeed no such velocity exists, and the nose points straight across the track."""
    t_n, t_e = math.cos(math.radians(track_deg)), math.sin(math.radians(track_deg))
    cross = -wind_n_mps * t_e + wind_e_mps * t_n  # wind component to the right of track
    a_cross = max(-airspeed_mps, min(airspeed_mps, -cross))
    a_along = math.sqrt(airspeed_mps**2 - a_cross**2)
    return a_along * t_n - a_cross * t_e, a_along * t_e + a_cross * t_n


@dataclass(frozen=True)
class Airframe:
    """What the autopilot's gains and the envelope check read from a JSBSim model (SI): weight
    (N), wing area (m^2), span and mean chord (m), moments of inertia (kg m^2), the number of
    engines, and the air density at the current altitude (kg/m^3)."""

    weight_n: float
    wing_area_m2: float
    span_m: float
    chord_m: float
    ixx_kgm2: float
    iyy_kgm2: float
    izz_kgm2: float
    engines: int
    rho_kgm3: float


class AircraftState(NamedTuple):
    """One snapshot: sim time; WGS84 radians; altitude MSL/AGL in metres; speeds m/s (ground
    velocity north-east-down); attitude and body rates in radians (roll right, pitch up and
    yaw clockwise are positive)."""

    t_s: float
    lat_rad: float
    lon_rad: float
    alt_m: float
    agl_m: float
    airspeed_mps: float
    v_north_mps: float
    v_east_mps: float
    v_down_mps: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    p_radps: float
    q_radps: float
    r_radps: float
    alpha_rad: float
    beta_rad: float
    on_ground: bool


_new_tuple = tuple.__new__

_STATE_PROPS = (
    Prop.SIM_TIME_S,
    Prop.LAT_RAD,
    Prop.LON_RAD,
    Prop.ALT_SL_FT,
    Prop.ALT_AGL_FT,
    Prop.VT_FPS,
    Prop.V_NORTH_FPS,
    Prop.V_EAST_FPS,
    Prop.V_DOWN_FPS,
    Prop.PHI_RAD,
    Prop.THETA_RAD,
    Prop.PSI_RAD,
    Prop.P_RADPS,
    Prop.Q_RADPS,
    Prop.R_RADPS,
    Prop.ALPHA_RAD,
    Prop.BETA_RAD,
    Prop.WOW,
)


class _LoggingBridge(jsbsim.FGLogger):
    """Routes JSBSim's console messages (trim reports, XML warnings) to Python logging, so a
    library call prints nothing and an application can still see them."""

    def __init__(self) -> None:
        super().__init__()
        self._parts: list[str] = []
        self._level = logging.DEBUG

    def set_level(self, level: Any) -> None:
        self._parts = []
        # INFO at most: Python's last-resort handler would print WARNING to stderr, and a
        # library stays quiet unless the application configures logging
        self._level = logging.INFO if int(level) >= int(jsbsim.LogLevel.WARN) else logging.DEBUG

    def file_location(self, filename: str, line: int) -> None:
        self._parts.append(f"{filename}:{line}: ")

    def message(self, message: str) -> None:
        self._parts.append(message)

    def format(self, format: Any) -> None:
        pass

    def flush(self) -> None:
        text = "".join(self._parts).strip()
        self._parts = []
        if text:
            _log.log(self._level, "JSBSim: %s", text)


def _silence_jsbsim() -> None:
    # JSBSim prints its banner from the constructor when the (static) debug level is above 0,
    # before an instance's set_debug_level can act; everything else goes through its logger
    jsbsim.FGJSBBase().debug_lvl = 0
    jsbsim.set_logger(_LoggingBridge())


class Simulator:
    """One JSBSim aircraft flying at ``rate_hz``.

    ``aircraft_dir``: a folder holding ``MODEL/MODEL.xml``; the jsbsim package's own aircraft
    are used when it is None or does not hold ``model``.
    """

    def __init__(self, model: str, rate_hz: float, aircraft_dir: Path | None = None) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise FlightError(f"rate_hz must be > 0, got {rate_hz}")
        _silence_jsbsim()
        self._fdm = jsbsim.FGFDMExec(None)
        self._fdm.set_debug_level(0)
        self.model = model
        self.rate_hz = float(rate_hz)
        self.dt_s = 1.0 / self.rate_hz
        root = Path(jsbsim.get_default_root_dir())
        own = aircraft_dir is not None and (aircraft_dir / model / f"{model}.xml").is_file()
        aircraft_path = aircraft_dir if own and aircraft_dir is not None else root / "aircraft"
        try:
            loaded = self._fdm.load_model_with_paths(
                model, str(aircraft_path), str(root / "engine"), str(root / "systems"), True
            )
        except Exception as e:  # jsbsim.BaseError, and its XML/property errors (not subclasses)
            raise FlightError(f"aircraft {model!r}: JSBSim cannot load it: {e}") from None
        if not loaded:
            raise FlightError(f"aircraft {model!r}: JSBSim cannot load it from {aircraft_path}")
        # an aircraft's own <output> sections (c172x has one) would open their files on every
        # run_ic, even disabled: point them all at the null device
        n = 0
        while self._fdm.set_output_filename(n, os.devnull):
            n += 1
        self._fdm.disable_output()
        self._fdm.set_dt(self.dt_s)
        pm = self._fdm.get_property_manager()
        self._state_nodes = [pm.get_node(str(p), True) for p in _STATE_PROPS]
        self._getters = [n.get_double_value for n in self._state_nodes]
        self._cmd_nodes = [
            pm.get_node(str(p), True)
            for p in (Prop.AILERON, Prop.ELEVATOR, Prop.RUDDER, Prop.THROTTLE)
        ]
        self._setters = tuple(n.set_double_value for n in self._cmd_nodes)
        self.engines = self._fdm.get_propulsion().get_num_engines()
        self._engines = max(1, self.engines)
        # the other engines' throttles (the FCS ties one per engine as it loads the model)
        self._more_throttles = tuple(
            pm.get_node(f"{Prop.THROTTLE}[{i}]", True).set_double_value
            for i in range(1, self._engines)
        )
        self._thrust_nodes = [
            pm.get_node(f"propulsion/engine[{i}]/thrust-lbs", True) for i in range(self.engines)
        ]
        tank = "propulsion/tank[{}]/contents-lbs"
        self._tank_nodes = []
        while pm.hasNode(tank.format(len(self._tank_nodes))):
            self._tank_nodes.append(pm.get_node(tank.format(len(self._tank_nodes)), False))
        self.trimmed = False

    def __getitem__(self, prop: Prop | str) -> float:
        return float(self._fdm[str(prop)])

    def __setitem__(self, prop: Prop | str, value: float) -> None:
        self._fdm[str(prop)] = value

    def start(self, initial: InitialState, env: Environment) -> None:
        """Put the aircraft in the air at ``initial``, engine running, and trim it.

        The ground track is ``initial.heading_deg``: in a crosswind the nose is crabbed into the
        wind so that the air-relative speed is ``airspeed_mps`` and the ground velocity lies
        along the first leg. A failed trim is not fatal: the aircraft keeps the plain initial
        state (wings level, that velocity, engine running) and the autopilot takes it from
        there; what happens next shows in the flight, possibly as loss of control.
        """
        self[Prop.RANDOM_SEED] = env.seed
        self[Prop.IC_TERRAIN_FT] = 0.0  # JSBSim's ground at sea level: fitl's own terrain is
        # the flight loop's (flightsim.loop: a flight under it ends), not JSBSim's
        self[Prop.IC_LAT_DEG] = initial.lat_deg
        self[Prop.IC_LON_DEG] = initial.lon_deg
        self[Prop.IC_ALT_SL_FT] = initial.alt_m / FT_M
        wn, we = wind_ned_mps(env.wind_mps, env.wind_from_deg)
        air_n, air_e = crab_air_velocity_mps(initial.airspeed_mps, initial.heading_deg, wn, we)
        self[Prop.IC_PSI_DEG] = math.degrees(math.atan2(air_e, air_n))
        self[Prop.IC_THETA_DEG] = initial.pitch_deg
        # JSBSim keeps the IC ground velocity when the IC wind is set, so set the wind first
        # (IC wind direction is where the air moves TO) and then the ground velocity
        self[Prop.IC_WIND_MAG_FPS] = env.wind_mps / FT_M
        self[Prop.IC_WIND_DIR_DEG] = (env.wind_from_deg + 180.0) % 360.0
        self[Prop.IC_VN_FPS] = (air_n + wn) / FT_M
        self[Prop.IC_VE_FPS] = (air_e + we) / FT_M
        self[Prop.IC_VD_FPS] = 0.0
        w20_fps, severity = _MILSPEC[env.turbulence]
        self[Prop.TURB_TYPE] = _TURB_MILSPEC if severity else 0
        self[Prop.TURB_W20_FPS] = w20_fps
        self[Prop.TURB_SEVERITY] = severity
        try:
            self._run_ic()
            try:
                self[Prop.DO_TRIM] = 1  # FGTrim::tFull: longitudinal and lateral steady state
                self.trimmed = True
            except jsbsim.TrimFailureError:
                self.trimmed = False
                self._run_ic()  # the failed trim leaves its last iterate behind
        except FlightError:
            raise
        except Exception as e:  # e.g. an aircraft whose systems need FlightGear's properties
            raise FlightError(f"aircraft {self.model!r}: JSBSim cannot start it: {e}") from None

    def _run_ic(self) -> None:
        if not self._fdm.run_ic():
            raise FlightError(f"aircraft {self.model!r}: JSBSim rejected the initial conditions")
        for i in range(self._engines):
            self[f"{Prop.MIXTURE}[{i}]"] = 1.0
            self[f"{Prop.THROTTLE}[{i}]"] = 0.6
        # piston models whose systems hold the magnetos off (c182, p51d) stop at once, set
        # running or not, unless the starter is engaged
        self[Prop.STARTER] = 1
        # in the air with the gear up, where it retracts: a cruise, not an approach
        self[Prop.GEAR_CMD] = 0.0
        self[Prop.GEAR_POS] = 0.0
        self[Prop.SET_RUNNING] = -1  # all engines: magnetos, starter, mixture as each needs

    def run(self, steps: int) -> None:
        """Advance ``steps`` JSBSim steps with the controls held."""
        run = self._fdm.run
        for _ in range(steps):
            run()

    def state(self) -> AircraftState:
        """The current state (reads the prefetched property nodes only)."""
        # tuple.__new__ directly: a NamedTuple's own __new__ is a Python function (10 Hz)
        return _new_tuple(AircraftState, self.state_values())

    def state_values(self) -> tuple[float, ...]:
        """:meth:`state` as a plain tuple (read without building the named tuple)."""
        # the 18 getters called one by one, not in a comprehension: this runs at 10 Hz, and
        # a comprehension's own frame costs as much as half of the calls
        (t, lat, lon, alt, agl, vt, vn, ve, vd, phi, theta, psi, p, q, r, alpha, beta,
         wow) = self._getters  # fmt: skip
        ft = FT_M
        return (
            t(),
            lat(),
            lon(),
            alt() * ft,
            agl() * ft,
            vt() * ft,
            vn() * ft,
            ve() * ft,
            vd() * ft,
            phi(),
            theta(),
            psi(),
            p(),
            q(),
            r(),
            alpha(),
            beta(),
            wow() > 0.5,
        )

    def airframe(self) -> Airframe:
        """The model's weight, geometry and inertia, and the density where it is (SI)."""
        return Airframe(
            weight_n=self[Prop.WEIGHT_LBS] * LBF_N,
            wing_area_m2=self[Prop.WING_AREA_SQFT] * FT_M**2,
            span_m=self[Prop.SPAN_FT] * FT_M,
            chord_m=self[Prop.CHORD_FT] * FT_M,
            ixx_kgm2=self[Prop.IXX_SLUGFT2] * SLUGFT2_KGM2,
            iyy_kgm2=self[Prop.IYY_SLUGFT2] * SLUGFT2_KGM2,
            izz_kgm2=self[Prop.IZZ_SLUGFT2] * SLUGFT2_KGM2,
            engines=self.engines,
            rho_kgm3=self[Prop.RHO_SLUGFT3] * SLUGFT3_KGM3,
        )

    def thrust_n(self) -> float:
        """The engines' thrust together, newtons."""
        return sum(n.get_double_value() for n in self._thrust_nodes) * LBF_N

    def fuel_kg(self) -> tuple[float, ...]:
        """What each of the model's tanks holds, kilograms (tank 0 first)."""
        return tuple(n.get_double_value() * LB_KG for n in self._tank_nodes)

    def command(self, aileron: float, elevator: float, rudder: float, throttle: float) -> None:
        """Set the normalised surface commands ([-1, 1]) and throttle ([0, 1]), engine 0 and
        (through the per-engine array) every engine."""
        a, e, r, t = self._setters
        a(aileron)
        e(elevator)
        r(rudder)
        t(throttle)
        for more in self._more_throttles:
            more(throttle)

    def controls(self) -> tuple[float, float, float, float]:
        """The current (aileron, elevator, rudder, throttle) commands, e.g. the trim result."""
        a, e, r, t = self._cmd_nodes
        return (
            a.get_double_value(),
            e.get_double_value(),
            r.get_double_value(),
            t.get_double_value(),
        )
