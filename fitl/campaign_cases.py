"""One case of a campaign: the columns of its row, the cases of a ``[validation]`` table, why
a case cannot succeed before it flies, and a case flown and checked into its row (a pure
function of the scenario, the route and the condition, evaluated in a private folder)."""

from __future__ import annotations

import dataclasses
import json
import math
import tempfile
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from logs.violations import METRIC_KEYS, CheckReport, ViolationKind
from scenarios.model import Scenario

from .conditions import Condition, case_ids, conditions

if TYPE_CHECKING:
    from flightsim.live_hub import HubLink

CASES_DIR = "cases"  # the folder of the files kept for each case, DIR/cases/ID/

# a case's wall-clock limit: its flight's own time limit (TIME_LIMIT_FACTOR times the expected
# duration, simulated) flown at no less than this many times real time, and never below
# MIN_CASE_TIMEOUT_S; JSBSim flies these routes hundreds of times faster than real time
MIN_REALTIME_FACTOR = 2.0
MIN_CASE_TIMEOUT_S = 120.0


class Verdict(Enum):
    PASS = "pass"  # flown, checked, no violation
    FAIL = "fail"  # flown, checked, at least one violation
    NOT_FLYABLE = "not_flyable"  # not flown: the conditions cannot succeed (``reason`` says why)
    ERROR = "error"  # the case's worker crashed, hung or raised (``reason`` says how)


# the metrics of a row, from the check report (SPEC.md "Check report"), and which way is worse
METRICS = (*METRIC_KEYS, "samples")
MARGINS = ("row_margin_m", "dof_margin_m")  # min_separation - row_m; dof_m - max_separation
WORST_IS_LOWEST = {"min_separation_m", "row_margin_m", "dof_margin_m"}
WORST_METRICS = (
    "max_crosstrack_m",
    "min_separation_m",
    "max_separation_m",
    "row_margin_m",
    "dof_margin_m",
    "max_buffer_mb",
    "dropped_mb",
    "duration_s",
)
KINDS = tuple(k.value for k in ViolationKind)
CONDITION_COLUMNS = ("case", "aircraft", "wind_mps", "wind_from_deg", "turbulence", "seed")
COLUMNS = (
    *CONDITION_COLUMNS,
    "verdict",
    "reason",
    "flight_end",
    *METRICS,
    *MARGINS,
    "violations",
    *(f"violations_{k}" for k in KINDS),
    "first_violation",
    "first_t_s",
    "first_lon",
    "first_lat",
    "report",
    "wall_time_s",
)
INT_COLUMNS = {"seed", "samples", "violations", *(f"violations_{k}" for k in KINDS)}
TEXT_COLUMNS = {"case", "aircraft", "turbulence", "verdict", "reason", "flight_end"}
TEXT_COLUMNS |= {"first_violation", "report"}


Row = dict[str, Any]


@dataclass(frozen=True)
class Case:
    """One condition of the campaign: ``index`` is its place in the table's fixed order."""

    index: int
    condition: Condition
    id: str  # fitl.conditions.case_ids: the plugin names the same case the same way


@dataclass(frozen=True)
class CaseJob:
    """What every case shares: the scenario (before a case's conditions are applied), the
    route in local metres, where the scenario's own aircraft are, whether to keep every case;
    ``live``: the sweep's live view each flight feeds (:mod:`flightsim.live_hub`);
    ``realtime_factor``: the flights' pace (None: 1 with ``live``, as fast as they fly
    without, as ``fitl fly``)."""

    scenario: Scenario
    waypoints_m: NDArray[np.float64]
    aircraft_dir: Path | None = None
    keep_all: bool = False
    live: HubLink | None = None
    realtime_factor: float | None = None

    @property
    def pace(self) -> float:
        """Simulated seconds per wall second the cases fly at (``math.inf``: unpaced)."""
        if self.realtime_factor is not None:
            return self.realtime_factor
        return 1.0 if self.live is not None else math.inf


@dataclass(frozen=True)
class CaseOutcome:
    """A finished case: its row (:data:`COLUMNS`) and the files kept for it, by name."""

    row: Row
    files: dict[str, bytes] = dataclasses.field(default_factory=dict)


Runner = Callable[[CaseJob, Case], CaseOutcome]


def campaign_cases(scenario: Scenario) -> list[Case]:
    """The cases of ``scenario.validation`` in the table's fixed order."""
    table = conditions(scenario)
    return [
        Case(i, c, name) for i, (c, name) in enumerate(zip(table, case_ids(table), strict=True))
    ]


def wind_reason(scenario: Scenario, condition: Condition) -> str:
    """Why ``condition``'s wind cannot be flown ("" when it may): a wind at or above the
    mission airspeed leaves a leg into it with no ground speed (the rule :func:`flightsim.fly`
    refuses by)."""
    from flightsim.loop import headway_problem

    no_headway = headway_problem(scenario.mission.airspeed_mps, condition.wind_mps)
    return f"wind {no_headway}" if no_headway else ""


def aircraft_reason(job: CaseJob, model: str) -> str:
    """Why ``model`` cannot fly the mission ("" when it can): :func:`flightsim.check_envelope`
    at the mission airspeed and the route's starting altitude, as :func:`flightsim.fly` asks."""
    from flightsim import check_envelope

    route = np.asarray(job.waypoints_m, dtype=float)
    altitude_m = float(route[0, 2]) if route.shape[1] > 2 else None
    envelope = check_envelope(job.scenario, model, job.aircraft_dir, altitude_m=altitude_m)
    return "" if envelope.flyable else f"aircraft {model}: {envelope.reason}"


def case_timeout_s(job: CaseJob, case: Case) -> float:
    """How long (wall clock, seconds) a case may take before its worker counts as hung."""
    from flightsim.loop import TIME_LIMIT_FACTOR, expected_duration_s

    c = case.condition
    limit_s = TIME_LIMIT_FACTOR * expected_duration_s(
        np.asarray(job.waypoints_m, dtype=float)[:, :2],
        job.scenario.mission.airspeed_mps,
        c.wind_mps,
        c.wind_from_deg,
    )
    # a paced flight takes its simulated time over the pace in wall time
    return max(MIN_CASE_TIMEOUT_S, limit_s / min(MIN_REALTIME_FACTOR, job.pace))


def _base_row(case: Case, verdict: Verdict, reason: str) -> Row:
    c = case.condition
    row: Row = dict.fromkeys(COLUMNS)
    row.update(
        case=case.id,
        **c.fields(),
        verdict=verdict.value,
        reason=reason,
        flight_end="",
        first_violation="",
        report="",
    )
    return row


def unflown_outcome(case: Case, verdict: Verdict, reason: str, detail: str = "") -> CaseOutcome:
    """A case that was not flown to the end: ``not_flyable``, or an ``error`` (``detail``, a
    traceback say, is kept as ``cases/ID/error.txt``)."""
    row = _base_row(case, verdict, reason)
    if not detail:
        return CaseOutcome(row)
    row["report"] = f"{CASES_DIR}/{case.id}/error.txt"
    return CaseOutcome(row, {"error.txt": detail.encode()})


def _fail_reason(report: CheckReport) -> str:
    counts: dict[str, int] = {}
    for v in report.violations:
        counts[v.kind.value] = counts.get(v.kind.value, 0) + 1
    first = report.violations[0]
    worst = "" if first.worst is None else f", worst {first.worst:.1f}"
    limit = "" if first.limit is None else f" (limit {first.limit:g})"
    kinds = ", ".join(f"{k} x{n}" for k, n in counts.items())
    return f"{kinds}; first: {first.kind.value} at {first.t_start_s:.1f} s{worst}{limit}"


def report_row(case: Case, flown: Scenario, report: CheckReport, flight_end: str) -> Row:
    """The row of a flown and checked case."""
    verdict = Verdict.PASS if report.ok else Verdict.FAIL
    row = _base_row(case, verdict, "" if report.ok else _fail_reason(report))
    row["flight_end"] = flight_end
    for name in METRICS:
        value = report.metrics.get(name)
        row[name] = None if value is None or not math.isfinite(value) else value
    infra = flown.infrastructure
    if row["min_separation_m"] is not None:
        row["row_margin_m"] = row["min_separation_m"] - infra.row_m
    if row["max_separation_m"] is not None:
        row["dof_margin_m"] = infra.dof_m - row["max_separation_m"]
    row["violations"] = len(report.violations)
    for kind in KINDS:
        row[f"violations_{kind}"] = sum(v.kind.value == kind for v in report.violations)
    if report.violations:
        first = report.violations[0]
        row.update(
            first_violation=first.kind.value,
            first_t_s=first.t_start_s,
            first_lon=first.lon if math.isfinite(first.lon) else None,
            first_lat=first.lat if math.isfinite(first.lat) else None,
        )
    return row


def fly_case(job: CaseJob, case: Case) -> CaseOutcome:
    """Fly and check one case in a private temporary folder (where the worker runs); keep the
    log and reports of a failing case (of every case with ``job.keep_all``)."""
    from flightsim.errors import EnvelopeError
    from flightsim.loop import fly
    from logs import check_log, read_log, write_report_html

    wall0_s = time.perf_counter()
    flown = case.condition.apply(job.scenario)
    with tempfile.TemporaryDirectory(prefix="fitl-case-") as tmp:
        folder = Path(tmp)
        mcap = folder / "flight.mcap"
        try:
            live = None if job.live is None else job.live.for_case(case.id)
            outcome = fly(
                flown, job.waypoints_m, mcap, aircraft_dir=job.aircraft_dir,
                log_in_child=False, live=live, realtime_factor=job.pace,
            )  # fmt: skip
        except EnvelopeError as e:  # refused for this case's own conditions: its fuel in its wind
            return unflown_outcome(case, Verdict.NOT_FLYABLE, str(e))
        log = read_log(mcap)
        report = check_log(log)
        row = report_row(case, flown, report, outcome.end.value)
        files: dict[str, bytes] = {}
        if job.keep_all or not report.ok:
            write_report_html(log, report, folder / "report.html")
            (folder / "check.json").write_text(json.dumps(report.to_dict(), indent=2) + "\n")
            files = {n: (folder / n).read_bytes() for n in ("flight.mcap", "check.json")}
            files["report.html"] = (folder / "report.html").read_bytes()
            row["report"] = f"{CASES_DIR}/{case.id}/report.html"
    row["wall_time_s"] = time.perf_counter() - wall0_s
    return CaseOutcome(row, files)


def guarded_case(runner: Runner, job: CaseJob, case: Case) -> CaseOutcome:
    """``runner``'s outcome, or an ``error`` row if it raised: a case's failure is its own."""
    wall0_s = time.perf_counter()
    try:
        return runner(job, case)
    except Exception as e:
        reason = f"the case raised {type(e).__name__}: {e}".replace("\n", " ")
        outcome = unflown_outcome(case, Verdict.ERROR, reason, traceback.format_exc())
        outcome.row["wall_time_s"] = time.perf_counter() - wall0_s
        return outcome
