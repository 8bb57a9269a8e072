"""The scenario's heights above mean sea level: the mission's (``altitude_ref`` "msl" or
"agl") and the base stations' antennas (``height_m`` above the ground at the station)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .model import BaseStation, Scenario
from .options import AltitudeRef
from .terrain import ground_m


def above_msl_m(scenario: Scenario, alt_m: ArrayLike, x_m: ArrayLike, y_m: ArrayLike) -> NDArray:
    """Altitudes ``alt_m`` of the scenario's reference (``mission.altitude_ref``) at local
    points, as metres above MSL: as given with "msl", plus the ground there with "agl"."""
    alt = np.asarray(alt_m, dtype=float)
    if scenario.mission.altitude_ref is AltitudeRef.AGL:
        return alt + ground_m(scenario.terrain, x_m, y_m)
    return np.broadcast_to(alt, np.broadcast_shapes(alt.shape, np.shape(x_m), np.shape(y_m)))


def mission_altitude_msl_m(scenario: Scenario, x_m: ArrayLike, y_m: ArrayLike) -> NDArray:
    """``mission.altitude_m`` above MSL at local points (the planner's coverage holes)."""
    return above_msl_m(scenario, scenario.mission.altitude_m, x_m, y_m)


def antenna_altitude_m(scenario: Scenario, station: BaseStation) -> float:
    """A station's antenna above MSL: ``height_m`` over the ground at the station (the flat
    sea level without ``[terrain]``)."""
    if scenario.terrain is None:
        return station.height_m
    # (the scalar lookup: the link budget asks once per station and batch of samples)
    return scenario.terrain.height_at_m(*station.position) + station.height_m
