"""Lateral guidance: L1 path following and fly-by waypoint switching.

Frame: the scenario's local frame, x east, y north, metres. Cross-track error and lateral
acceleration are positive to the RIGHT of the direction of travel (so a positive lateral
acceleration demand is a right bank).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

G_MPS2 = 9.80665  # standard gravity
_HALF_PI = math.pi / 2


@dataclass(frozen=True)
class L1Params:
    """``period_s`` and ``damping`` of the L1 loop (ArduPilot NAVL1_PERIOD/NAVL1_DAMPING,
    defaults 17 s and 0.75); ``min_l1_m`` keeps the L1 distance sane at very low speed."""

    period_s: float = 17.0
    damping: float = 0.75
    min_l1_m: float = 10.0

    def __post_init__(self) -> None:
        if not (self.period_s > 0 and 0 < self.damping <= 2 and self.min_l1_m > 0):
            raise ValueError(f"invalid L1 parameters: {self}")


def l1_distance_m(params: L1Params, groundspeed_mps: float) -> float:
    """The L1 look-ahead distance, metres: ``L1 = damping * period * V / pi``.

    Park, Deyst and How (2004), as parameterised by ArduPilot's AP_L1_Control.
    """
    return max(params.damping * params.period_s * groundspeed_mps / math.pi, params.min_l1_m)


class L1Guidance:
    """Follows the straight line from A to B (Park, Deyst and How, "A new nonlinear guidance
    logic for trajectory tracking", AIAA GNC 2004; ArduPilot AP_L1_Control::update_waypoint).

    ``a_lat = K * V^2 / L1 * sin(eta)``, ``K = 4 * damping^2``, ``eta = eta1 + eta2``:
    ``eta1 = asin(e / L1)`` from the cross-track error ``e`` (clipped to 45 deg, ArduPilot's
    capture limit) and ``eta2`` the angle of the ground velocity to the track.
    """

    def __init__(self, params: L1Params) -> None:
        self.params = params
        self._k = 4.0 * params.damping**2
        # l1_distance_m's factors, fixed per loop (the product first, as it forms them)
        self._damping_period_s = params.damping * params.period_s
        self._min_l1_m = params.min_l1_m
        self._lat_accel_mps2 = 0.0
        self._crosstrack_m = 0.0
        self._along_m = 0.0
        # the leg's unit direction, kept while the caller passes the same end points: the loop
        # runs at the guidance rate and a leg lasts minutes
        self._leg: tuple[tuple[float, float], tuple[float, float]] | None = None
        self._tx = self._ty = 0.0

    def update(
        self,
        x_m: float,
        y_m: float,
        vx_mps: float,
        vy_mps: float,
        a: tuple[float, float],
        b: tuple[float, float],
    ) -> float:
        """One guidance step for the leg ``a -> b`` at position (x, y) with ground velocity
        (vx, vy): the lateral acceleration demand (as :attr:`lateral_accel_mps2` gives it
        after). Stateless apart from its outputs, so ``dt`` is not needed."""
        leg = self._leg
        if leg is None or leg[0] is not a or leg[1] is not b:
            tx, ty = b[0] - a[0], b[1] - a[1]
            length = math.hypot(tx, ty)
            self._tx, self._ty = tx / length, ty / length
            self._leg = (a, b)
        return self.update_on_leg(x_m, y_m, vx_mps, vy_mps, a[0], a[1], self._tx, self._ty)

    def update_on_leg(
        self,
        x_m: float,
        y_m: float,
        vx_mps: float,
        vy_mps: float,
        ax_m: float,
        ay_m: float,
        tx: float,
        ty: float,
    ) -> float:
        """:meth:`update` for the leg from (ax, ay) along the unit vector (tx, ty), which the
        caller keeps per leg."""
        rx, ry = x_m - ax_m, y_m - ay_m
        along = rx * tx + ry * ty
        cross = rx * ty - ry * tx  # right of track is positive
        v = math.hypot(vx_mps, vy_mps)
        v_along = vx_mps * tx + vy_mps * ty
        v_cross = vx_mps * ty - vy_mps * tx
        l1 = self._damping_period_s * v / math.pi  # l1_distance_m
        if self._min_l1_m > l1:
            l1 = self._min_l1_m
        dist_a = math.hypot(rx, ry)
        if dist_a > l1 and along < -0.7071 * dist_a:
            # far behind A: head for A first (ArduPilot's capture case); eta is the angle of
            # the velocity to the line of sight to A, right-positive like the track case
            eta = math.atan2(rx * vy_mps - ry * vx_mps, -rx * vx_mps - ry * vy_mps)
        else:
            e = cross / l1
            e = e if e < 0.7071 else 0.7071
            eta = math.asin(e if e > -0.7071 else -0.7071) + math.atan2(v_cross, v_along)
        eta = eta if eta < _HALF_PI else _HALF_PI
        eta = eta if eta > -_HALF_PI else -_HALF_PI
        # steer against the error: right of track or heading right of it -> accelerate left
        self._lat_accel_mps2 = lat_accel = -self._k * v * v / l1 * math.sin(eta)
        self._crosstrack_m, self._along_m = cross, along
        return lat_accel

    @property
    def lateral_accel_mps2(self) -> float:
        """Demanded lateral acceleration, m/s^2, positive to the right."""
        return self._lat_accel_mps2

    @property
    def crosstrack_m(self) -> float:
        """Signed distance from the active leg's line, metres, positive right of track."""
        return self._crosstrack_m

    @property
    def along_track_m(self) -> float:
        """Distance along the active leg from its start, metres."""
        return self._along_m


def turn_angle_rad(a: ArrayLike, b: ArrayLike, c: ArrayLike) -> float:
    """Heading change at ``b`` between legs a->b and b->c, radians, in [0, pi]."""
    a, b, c = (np.asarray(p, dtype=float) for p in (a, b, c))
    h1 = math.atan2(b[1] - a[1], b[0] - a[0])
    h2 = math.atan2(c[1] - b[1], c[0] - b[0])
    return abs((h2 - h1 + math.pi) % (2 * math.pi) - math.pi)


def fly_by_distance_m(turn_rad: float, groundspeed_mps: float, max_bank_rad: float) -> float:
    """How far before a waypoint a fly-by turn starts, metres: the tangent length
    ``R * tan(dpsi / 2)`` of the coordinated-turn circle ``R = V^2 / (g tan(phi_max))``
    (the geometry of a fly-by waypoint, RTCA DO-236 / ARINC 424 fly-by transitions)."""
    return _fly_by_m(groundspeed_mps, _g_tan(max_bank_rad), _tan_half_turn(turn_rad))


def _g_tan(bank_rad: float) -> float:
    """``g tan(phi)``, m/s^2: a coordinated turn's centripetal acceleration at bank phi."""
    return G_MPS2 * math.tan(bank_rad)


def _tan_half_turn(turn_rad: float) -> float:
    """``tan(dpsi / 2)`` of a fly-by turn, the turn capped at 120 deg (sharper ones are not
    flown by)."""
    return math.tan(min(turn_rad, math.radians(120.0)) / 2.0)


def _fly_by_m(groundspeed_mps: float, g_tan_bank_mps2: float, tan_half_turn: float) -> float:
    """:func:`fly_by_distance_m` from its per-route factors (the sequencer precomputes them)."""
    return groundspeed_mps**2 / g_tan_bank_mps2 * tan_half_turn


def check_waypoints(waypoints_m: ArrayLike) -> NDArray[np.float64]:
    """``waypoints_m`` (local metres: n x 2, or n x 3 with the altitude last) as a float array
    if it is a route guidance can fly: at least two points, all finite, no two consecutive ones
    at the same horizontal position (a fixed-wing cannot climb on the spot); else ValueError."""
    wp = np.asarray(waypoints_m, dtype=float)
    if wp.ndim != 2 or wp.shape[1] not in (2, 3) or len(wp) < 2:
        raise ValueError(f"need at least 2 waypoints as an n x 2 or n x 3 array, got {wp.shape}")
    if not np.isfinite(wp).all():
        raise ValueError("waypoints must be finite")
    # a zero-length leg has no direction to follow
    if (np.hypot(*np.diff(wp[:, :2], axis=0).T) <= 0).any():
        raise ValueError("two consecutive waypoints are at the same horizontal position")
    return wp


class WaypointSequencer:
    """Which leg is active: fly-by switching (turn anticipation) and the end of the route.

    The leg ``i -> i + 1`` hands over to the next when the along-track distance left to its end
    drops below the fly-by distance plus a roll-in lead (``lead_s`` seconds of flight for a
    180-degree turn, in proportion to the turn), or when the aircraft has passed the end. The
    route is done when the last leg's end is passed.
    """

    def __init__(self, waypoints_m: ArrayLike, max_bank_rad: float, lead_s: float) -> None:
        wp = check_waypoints(waypoints_m)[:, :2]
        self.turn_rad = np.array(
            [0.0] + [turn_angle_rad(wp[i - 1], wp[i], wp[i + 1]) for i in range(1, len(wp) - 1)]
        )
        self.lead_s = lead_s
        points = [(float(x), float(y)) for x, y in wp]
        self.length_m = np.array([math.dist(a, b) for a, b in itertools.pairwise(points)])
        # fixed per route: the fly-by distance's factors at each waypoint
        self.g_tan_bank_mps2 = _g_tan(max_bank_rad)
        self.tan_half_turn = np.array([_tan_half_turn(turn) for turn in self.turn_rad])
        # as Python floats: read at the guidance rate
        self._length_m = self.length_m.tolist()
        self._tan_half = self.tan_half_turn.tolist()
        self._turn = self.turn_rad.tolist()
        self._last_leg = len(self._length_m) - 1
        self._leg = 0
        self._done = False

    @property
    def leg(self) -> int:
        """Index of the active leg (from waypoint ``leg`` to ``leg + 1``)."""
        return self._leg

    @property
    def target(self) -> int:
        """Index of the waypoint being flown to."""
        return self._leg + 1

    @property
    def done(self) -> bool:
        return self._done

    def update(self, along_m: float, groundspeed_mps: float) -> bool:
        """Advance with the along-track distance on the active leg; True if a waypoint was
        reached (the leg changed or the route ended) in this call."""
        leg = self._leg
        remaining = self._length_m[leg] - along_m
        if leg == self._last_leg:
            done = remaining <= 0.0
            self._done = self._done or done
            return done
        switch = (
            _fly_by_m(groundspeed_mps, self.g_tan_bank_mps2, self._tan_half[leg + 1])
            + self.lead_s * groundspeed_mps * self._turn[leg + 1] / math.pi
        )
        if remaining <= switch:
            self._leg = leg + 1
            return True
        return False
