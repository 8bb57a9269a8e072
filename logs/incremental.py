"""The checks of :mod:`logs.flight_checks` as a flight is logged: batch by batch, each
violation told when it starts (the live view's ``/violations``), not once the log is closed.

Each batch is checked by the very functions ``fitl check`` runs, on a window of the batch and
the :data:`OVERLAP` samples before it: a run in violation is one that reaches into the batch,
and it started there unless it was already running at the end of the batch before (same kind,
and same zone for a no-fly zone). The checks of a whole log (``incomplete``, ``evidence``) are
not judged here: the log is not whole yet. The live check only ever speaks early: the verdict
is still ``fitl check``'s, on the log.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from scenarios import Scenario

from .chainage import chainage_m, km_text
from .columns import Columns
from .flight_checks import (
    check_altitude,
    check_dof,
    check_loss_of_control,
    check_no_fly,
    check_row,
    check_storage_overflow,
)
from .link_recompute import LinkRecomputed
from .plannedroute import PlannedRoute
from .schemas import EventLevel
from .track import Track, plausible_m
from .violations import Violation, ViolationKind
from .writer import Samples

Floats = NDArray[np.float64]
Event = tuple[float, EventLevel, str]  # (t_s, level, message), as the flight loop logs one

OVERLAP = 2  # samples of the batch before that each batch is checked with (two: a storage
# run needs the sample before it, a no-fly crossing the segment from the last one)
_COLUMNS = ("t_s", "x_m", "y_m", "alt_m", "airspeed_mps", "roll_deg", "pitch_deg",
            "dropped_mb")  # fmt: skip


@dataclass(frozen=True)
class StartedViolation:
    """A violation as it starts: its run as far as the batch it started in goes (``worst``
    so far), ``chainage_m`` of its first sample, and ``message``, one line for a watcher
    ("DOF exceeded at km 3.9: ...")."""

    violation: Violation
    chainage_m: float | None
    message: str


def _key(v: Violation) -> tuple[ViolationKind, str]:
    # a zone's runs are its own; other kinds' details change along one run (the causes of a
    # loss of control, the altitude's numbers)
    return v.kind, v.detail if v.kind is ViolationKind.NO_FLY else ""


class RunningCheck:
    """The checks over a flight's samples as they come (:meth:`update`), for ``scenario``
    flown along ``waypoints_m`` (n x 3: x_m, y_m, alt_m MSL)."""

    def __init__(self, scenario: Scenario, waypoints_m: NDArray[np.float64]) -> None:
        self._scenario = scenario
        wp = np.asarray(waypoints_m, dtype=float)
        self._route = PlannedRoute(wp[:, :2], wp[:, 2])
        self._tail: dict[str, Floats] = {name: np.empty(0) for name in _COLUMNS}
        self._dropped_before_mb = 0.0  # lost video before the tail's first sample
        self._active: set[tuple[ViolationKind, str]] = set()  # running at the tail's end

    def update(self, samples: Samples, events: Sequence[Event] = ()) -> list[StartedViolation]:
        """The violations that start in ``samples``, the flight's next batch (``events``: the
        loop's events during it), in the order they start."""
        if not len(samples):
            return []
        old = len(self._tail["t_s"])
        cols = {n: np.concatenate([self._tail[n], getattr(samples, n)]) for n in _COLUMNS}
        t = cols["t_s"]
        scenario = self._scenario
        track = Track(
            t_s=t,
            x_m=plausible_m(cols["x_m"]),
            y_m=plausible_m(cols["y_m"]),
            alt_m=plausible_m(cols["alt_m"]),
            state=Columns(t, {n: cols[n] for n in ("airspeed_mps", "roll_deg", "pitch_deg")}),
        )
        n = len(t)
        # the logged buffer (the checker recomputes it; the flight's own model is the same)
        link = LinkRecomputed(
            snr_db=np.full(n, np.nan),
            rate_mbps=np.zeros(n),
            buffer_mb=np.zeros(n),
            dropped_mb=cols["dropped_mb"] - self._dropped_before_mb,
            known=np.ones(n, dtype=bool),
        )
        said = Columns(
            np.array([e[0] for e in events], dtype=float),
            {
                "t_s": np.array([e[0] for e in events], dtype=float),
                "level": np.array([int(e[1]) for e in events], dtype=int),
                "message": np.array([e[2] for e in events], dtype=object),
            },
        )
        route_alt = self._route.altitude_at_m(track.points, scenario.mission.altitude_m)
        found = sample_violations(track, link, said, route_alt, scenario)
        first_new_s = float(t[old])
        last_old_s = float(t[old - 1]) if old else -math.inf
        started = [
            v
            for v in found
            if v.t_end_s >= first_new_s
            and not (_key(v) in self._active and v.t_start_s <= last_old_s)
        ]
        self._active = {_key(v) for v in found if v.t_end_s >= t[-1]}
        keep = max(0, n - OVERLAP)
        if keep:
            self._dropped_before_mb = float(cols["dropped_mb"][keep - 1])
        self._tail = {name: values[keep:] for name, values in cols.items()}
        started.sort(key=lambda v: (v.t_start_s, v.kind.value))
        return [self._told(v, track) for v in started]

    def _told(self, v: Violation, track: Track) -> StartedViolation:
        i = int(np.searchsorted(track.t_s, v.t_start_s))
        at = chainage_m(self._scenario.infrastructure.line, track.x_m[i], track.y_m[i])
        km = float(at) if math.isfinite(float(at)) else None
        return StartedViolation(v, km, violation_message(v, km))


def sample_violations(
    track: Track, link: LinkRecomputed, events: Columns, route_alt_m: Floats, scenario: Scenario
) -> list[Violation]:
    """What :func:`logs.checks.check_log` finds sample by sample (all but ``incomplete`` and
    ``evidence``), in the order it runs them."""
    return [
        *check_row(track, scenario),
        *check_dof(track, scenario),
        *check_no_fly(track, scenario),
        *check_storage_overflow(link, track, scenario),
        *check_loss_of_control(track, events, scenario),
        *check_altitude(track, route_alt_m, scenario),
    ]


def violation_message(v: Violation, chainage_m: float | None) -> str:
    """One line for a watcher: what, where along the line, how bad so far."""
    where = km_text(chainage_m)
    worst = "?" if v.worst is None else f"{v.worst:.0f}"
    limit = "?" if v.limit is None else f"{v.limit:g}"
    match v.kind:
        case ViolationKind.ROW:
            return f"ROW breached at {where}: {worst} m from the line (right of way {limit} m)"
        case ViolationKind.DOF:
            return f"DOF exceeded at {where}: {worst} m from the line (depth of field {limit} m)"
        case ViolationKind.NO_FLY:
            return f"no-fly zone entered at {where}: {v.detail}"
        case ViolationKind.STORAGE_OVERFLOW:
            return f"storage overflow at {where}: the {limit} MB buffer is full, video is lost"
        case ViolationKind.LOSS_OF_CONTROL:
            return f"loss of control at {where}: {v.detail}"
        case _:
            return f"{v.kind.value} at {where}: {v.detail}"
