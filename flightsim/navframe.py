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
        # the point linearized about (degrees; none yet) and the map from there: its local
        # position (m), d(x, y) / d(lon, lat) (metres per degree) and the degrees of lon and
        # lat per metre east and north
        self._ref_lon = self._ref_lat = math.inf
        self._x0_m = self._y0_m = 0.0
        self._j = (1.0, 0.0, 0.0, 1.0)
        self._deg_per_m = (0.0, 0.0)

    def refresh(self, lon_deg: float, lat_deg: float) -> None:
        """Linearize about (lon_deg, lat_deg)."""
        h = 1e-3
        x, y = lonlat_to_local(
            [lon_deg, lon_deg + h, lon_deg], [lat_deg, lat_deg, lat_deg + h], self.origin
        )
        x, y = x.tolist(), y.tolist()
        self._ref_lon, self._ref_lat = lon_deg, lat_deg
        self._x0_m, self._y0_m = x[0], y[0]
        # radii of curvature at the reference: over refresh_deg they change by ~1e-6
        lat = math.radians(lat_deg)
        m, n = meridian_radii_m(lat, 0.0)
        self._deg_per_m = (math.degrees(1.0 / (n * math.cos(lat))), math.degrees(1.0 / m))
        self._j = ((x[1] - x[0]) / h, (x[2] - x[0]) / h, (y[1] - y[0]) / h, (y[2] - y[0]) / h)

    def nav(self, s: AircraftState) -> tuple[float, float, float, float]:
        """(x_m, y_m, vx_mps, vy_mps) in the local frame from a JSBSim state."""
        x, y, vx, vy = self.nav_state(s)[:4]
        return x, y, vx, vy

    def nav_state(self, s: AircraftState) -> NavState:
        """What the autopilot sees of JSBSim state ``s``: local position and velocity, climb
        rate up, and the air data and attitude as they are, the reference moved first where
        the aircraft is too far from it."""
        lon = math.degrees(s[2])
        lat = math.degrees(s[1])
        refresh_deg = self.refresh_deg
        if abs(lon - self._ref_lon) > refresh_deg or abs(lat - self._ref_lat) > refresh_deg:
            self.refresh(math.degrees(s.lon_rad), math.degrees(s.lat_rad))
        j00, j01, j10, j11 = self._j
        dlon, dlat = lon - self._ref_lon, lat - self._ref_lat
        lon_rate = s[7] * self._deg_per_m[0]  # v_east
        lat_rate = s[6] * self._deg_per_m[1]  # v_north
        return _new_tuple(NavState, (
            self._x0_m + j00 * dlon + j01 * dlat,
            self._y0_m + j10 * dlon + j11 * dlat,
            j00 * lon_rate + j01 * lat_rate,
            j10 * lon_rate + j11 * lat_rate,
            s[3], -s[8], s[5], s[9], s[10], s[12], s[13], s[14], s[16],
        ))  # fmt: skip
