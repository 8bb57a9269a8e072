"""The local frame as guidance sees it: linearized about the aircraft, refreshed as it flies."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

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


# LocalLinearization.reference: the point it is linearized about and the map from there
_REF_LON, _REF_LAT, _REFRESH = 0, 1, 2  # degrees
_X0, _Y0 = 3, 4  # the point's local position, m
_J = 5  # 4 slots: d(x, y) / d(lon, lat), metres per degree, row-major
_DEG_PER_M = 9  # 2 slots: (east, north) degrees of lon/lat per metre
_REF_SIZE = 11


@njit(cache=True)
def nav_from_state(reference: np.ndarray, s: tuple[float, ...]) -> tuple[tuple[float, ...], bool]:
    """(NavState's values, whether the aircraft is beyond the reference's ``refresh_deg``, where
    the values are not to be used) for AircraftState's values ``s`` (a plain tuple), in the
    linearization ``reference`` (:attr:`LocalLinearization.reference`)."""
    lon = math.degrees(s[2])
    lat = math.degrees(s[1])
    ref_lon, ref_lat, refresh_deg = reference[_REF_LON], reference[_REF_LAT], reference[_REFRESH]
    stale = abs(lon - ref_lon) > refresh_deg or abs(lat - ref_lat) > refresh_deg
    j00, j01, j10, j11 = reference[_J], reference[_J + 1], reference[_J + 2], reference[_J + 3]
    dlon, dlat = lon - ref_lon, lat - ref_lat
    lon_rate = s[7] * reference[_DEG_PER_M]  # v_east
    lat_rate = s[6] * reference[_DEG_PER_M + 1]  # v_north
    nav = (reference[_X0] + j00 * dlon + j01 * dlat,
           reference[_Y0] + j10 * dlon + j11 * dlat,
           j00 * lon_rate + j01 * lat_rate,
           j10 * lon_rate + j11 * lat_rate,
           s[3], -s[8], s[5], s[9], s[10], s[12], s[13], s[14], s[16])  # fmt: skip
    return nav, stale


class LocalLinearization:
    """The local frame (:mod:`scenarios.frame`) linearized about a reference point that
    follows the aircraft: guidance needs the position every update, and PROJ's exact transform
    per update would be the loop's largest cost. The reference moves when the aircraft is
    ``refresh_deg`` away; the affine error grows with the square of that distance (centimetres
    at 2 km). Logged positions use the exact transform."""

    def __init__(self, origin: tuple[float, float], refresh_deg: float = 0.02) -> None:
        self.origin = origin
        self.refresh_deg = refresh_deg
        # the reference (the _REF_ slots above), changed in place as the aircraft flies: a
        # compiled step of the flight loop reads it (nav_from_state)
        self.reference = np.zeros(_REF_SIZE)
        self.reference[[_REF_LON, _REF_LAT, _REFRESH]] = (math.inf, math.inf, refresh_deg)
        self.reference[_J : _J + 4] = (1.0, 0.0, 0.0, 1.0)

    def refresh(self, lon_deg: float, lat_deg: float) -> None:
        """Linearize about (lon_deg, lat_deg)."""
        h = 1e-3
        x, y = lonlat_to_local(
            [lon_deg, lon_deg + h, lon_deg], [lat_deg, lat_deg, lat_deg + h], self.origin
        )
        ref = self.reference
        ref[_REF_LON], ref[_REF_LAT] = lon_deg, lat_deg
        ref[_X0], ref[_Y0] = x[0], y[0]
        # radii of curvature at the reference: over refresh_deg they change by ~1e-6
        lat = math.radians(lat_deg)
        m, n = meridian_radii_m(lat, 0.0)
        ref[_DEG_PER_M : _DEG_PER_M + 2] = (math.degrees(1.0 / (n * math.cos(lat))),
                                            math.degrees(1.0 / m))  # fmt: skip
        ref[_J : _J + 4] = ((x[1] - x[0]) / h, (x[2] - x[0]) / h, (y[1] - y[0]) / h,
                            (y[2] - y[0]) / h)  # fmt: skip

    def nav(self, s: AircraftState) -> tuple[float, float, float, float]:
        """(x_m, y_m, vx_mps, vy_mps) in the local frame from a JSBSim state."""
        x, y, vx, vy = self.nav_state(s)[:4]
        return x, y, vx, vy

    def nav_state(self, s: AircraftState) -> NavState:
        """What the autopilot sees of JSBSim state ``s``: local position and velocity, climb
        rate up, and the air data and attitude as they are (:func:`nav_from_state`), the
        reference moved first where the aircraft is too far from it."""
        values = tuple(s)  # a plain tuple: numba types a NamedTuple slowly
        nav, stale = nav_from_state(self.reference, values)
        if stale:
            self.refresh(math.degrees(s.lon_rad), math.degrees(s.lat_rad))
            nav, _ = nav_from_state(self.reference, values)
        return _new_tuple(NavState, nav)
