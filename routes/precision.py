"""How precisely a route file places its waypoints: the decimal digits of its coordinates.

A file rounds each latitude and longitude to some decimal digits of a degree: ``QGC WPL 110``
as fitl writes it, 10 (as Mission Planner writes it, 6 to 8); GeoJSON as RFC 7946 section 11.2
suggests, 6; a JSON double as fitl writes one, about 15. A route planned exactly at a limit
(a leg of exactly ``min_leg_m``) comes back from such a file a hair either side of it, and the
route rules must not call that a violation (:func:`routes.rules.verify_route`'s ``rounding_m``).
"""

from __future__ import annotations

from collections.abc import Iterable
from decimal import Decimal

# metres in a degree of latitude (WGS 84's mean, 111,132 m; 111,694 m at the poles) and of
# longitude at the equator (111,320 m): the most a degree can be, so the bound is never short
M_PER_DEG_MAX = 111_700.0


def decimal_digits(value: float) -> int:
    """The digits after the point of the shortest text that reads back as ``value``
    (``12.800559`` -> 6, ``10.0`` -> 1, ``1e-05`` -> 5): as many as the file gave, at most."""
    exponent = Decimal(repr(float(value))).as_tuple().exponent
    return max(0, -int(exponent))


def waypoint_rounding_m(degrees: Iterable[float]) -> float:
    """How far (metres) a waypoint of a file may lie from the one meant, from its coordinates
    (latitudes and longitudes, degrees).

    The file's precision is the most decimal digits any coordinate has (a rounded file drops
    trailing zeros: 10.5 in a 6-digit file has 1); each coordinate is then within half a unit
    of that digit, and a waypoint within sqrt(2) of that in the plane."""
    digits = max((decimal_digits(v) for v in degrees), default=0)
    return 2**0.5 * 0.5 * 10.0**-digits * M_PER_DEG_MAX
