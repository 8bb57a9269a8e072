"""The local frame as guidance sees it: linearized about the aircraft, refreshed as it flies."""

from __future__ import annotations

import math

from scenarios.frame import lonlat_to_local

from .autopilot import NavState
from .sim import AircraftState

_new_tuple = tuple.__new__
_WGS84_A_M = 6378137.0
_WGS84_E2 = 6.69437999014e-3


def meridian_radii_m(lat_rad: float, alt_m: float) -> tuple[float, float]:
    """(M + h, N + h): WGS84 meridional and prime-vertical radii of curvature at geodetic
    latitude ``lat_rad``, plus the altitude; metres (Torge, Geodesy, eqs. 4.15 and 4.16)."""
    s2 = math.sin(lat_rad) ** 2
    w = math.sqrt(1.0 - _WGS84_E2 * s2)
    return _WGS84_A_M * (1.0 - _WGS84_E2) / w**3 + alt_m, _WGS84_A_M / w + alt_m


class LocalLinearization:
    """The local frame (:mod:`scenarios.frame`) linearized about a reference point that
    follows the aircraft: guidance needs the position every update, and PROJ's exact transform
    per update would be the loop's largest cost. The reference moves when the aircraft is
    ``refresh_deg`` away; the affine error grows with the square of that distance (centimetres
    at 2 km). Logged positions use the exact transform."""

    def __init__(self, origin: tuple[float, float], refresh_deg: float = 0.02) -> None:
        self.origin = origin
        self.refresh_deg = refresh_deg
        self._ref = (math.inf, math.inf)
        self._x0 = self._y0 = 0.0
        self._j = (1.0, 0.0, 0.0, 1.0)  # d(x, y) / d(lon, lat), metres per degree
        self._deg_per_m = (0.0, 0.0)  # (east, north) degrees of lon/lat per metre

    def _refresh(self, lon_deg: float, lat_deg: float) -> None:
        h = 1e-3
        x, y = lonlat_to_local(
            [lon_deg, lon_deg + h, lon_deg], [lat_deg, lat_deg, lat_deg + h], self.origin
        )
        self._ref = (lon_deg, lat_deg)
        self._x0, self._y0 = float(x[0]), float(y[0])
        # radii of curvature at the reference: over refresh_deg they change by ~1e-6
        lat = math.radians(lat_deg)
        m, n = meridian_radii_m(lat, 0.0)
        self._deg_per_m = (math.degrees(1.0 / (n * math.cos(lat))), math.degrees(1.0 / m))
        # Python floats, not numpy scalars: every position and velocity guidance computes
        # is made with these, and numpy's scalar arithmetic costs ten times a float's
        self._j = (
            float((x[1] - x[0]) / h),
            float((x[2] - x[0]) / h),
            float((y[1] - y[0]) / h),
            float((y[2] - y[0]) / h),
        )

    def nav(self, s: AircraftState) -> tuple[float, float, float, float]:
        """(x_m, y_m, vx_mps, vy_mps) in the local frame from a JSBSim state."""
        x, y, vx, vy = self.nav_state(s)[:4]
        return x, y, vx, vy

    def nav_state(self, s: AircraftState) -> NavState:
        """What the autopilot sees of JSBSim state ``s``: local position and velocity, climb
        rate up, and the air data and attitude as they are."""
        # unpacked at once: a NamedTuple's field is a descriptor lookup each time it is read
        (_, lat_rad, lon_rad, alt_m, _, airspeed_mps, v_north_mps, v_east_mps, v_down_mps,
         roll_rad, pitch_rad, _, p_radps, q_radps, r_radps, _, beta_rad, _) = s  # fmt: skip
        lon = math.degrees(lon_rad)
        lat = math.degrees(lat_rad)
        ref_lon, ref_lat = self._ref
        if abs(lon - ref_lon) > self.refresh_deg or abs(lat - ref_lat) > self.refresh_deg:
            self._refresh(lon, lat)
            ref_lon, ref_lat = self._ref
        j00, j01, j10, j11 = self._j
        dlon, dlat = lon - ref_lon, lat - ref_lat
        east_deg_per_m, north_deg_per_m = self._deg_per_m
        lon_rate = v_east_mps * east_deg_per_m
        lat_rate = v_north_mps * north_deg_per_m
        # tuple.__new__ directly, as Simulator.state does: this runs at the guidance rate
        return _new_tuple(NavState, (self._x0 + j00 * dlon + j01 * dlat,
                                     self._y0 + j10 * dlon + j11 * dlat,
                                     j00 * lon_rate + j01 * lat_rate,
                                     j10 * lon_rate + j11 * lat_rate,
                                     alt_m, -v_down_mps, airspeed_mps, roll_rad, pitch_rad,
                                     p_radps, q_radps, r_radps, beta_rad))  # fmt: skip
