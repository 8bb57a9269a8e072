"""Campaigns: one route flown and checked under every condition of a ``[validation]`` table.

(The simulator and the planner are imported where a case flies or a route is planned, so the
command's bad-input refusals stay quick.)

:func:`sweep` plans once (or takes a route), expands the table into cases
(:func:`fitl.conditions.conditions`, the pytest plugin's cases too), names the cases that cannot
succeed before they fly (``not_flyable``), flies the rest on an engine and writes the results
folder: ``results.csv`` / ``results.parquet`` (one row per case, :data:`COLUMNS`),
``summary.json``, ``report.html`` (:mod:`fitl.campaign_report`) and ``cases/ID/`` (the log,
check report and flight report of each failing case; every case with ``keep_all``).

Engines (:class:`Engine`): ``local`` runs each case in a process of its own (forked where the
platform forks, so a case starts with everything imported), ``workers`` at a time; ``ray``
runs each case as a Ray task. Either way a case is a pure function of (scenario, route,
condition) evaluated in a private temporary folder, and its files travel back as bytes, so the
engines give the same rows, and a cluster needs no shared file system. A worker that dies or
hangs fails its own case (verdict ``error``, with the reason), never the campaign.

Each finished case is appended to ``journal.jsonl`` at once; a rerun into the same folder
reuses every row there (except ``error`` rows, which are flown again), so an interrupted
campaign resumes where it stopped. The journal is bound to the scenario and route by a
fingerprint: a folder holding another campaign's cases is refused.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import multiprocessing
import os
import shutil
import signal
import sys
import tempfile
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from enum import Enum
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from flightsim.processes import held_signals, release_signals
from logs.violations import METRIC_KEYS, CheckReport, ViolationKind
from scenarios.model import Scenario, Turbulence, Validation

from .arguments import as_bool, as_callable, as_enum, as_int, as_path, as_str
from .conditions import Condition, case_ids, conditions
from .errors import UsageError
from .outputs import atomic_output, locked_dir, write_json

JOURNAL = "journal.jsonl"
CASES_DIR = "cases"
# a case's wall-clock limit: its flight's own time limit (TIME_LIMIT_FACTOR times the expected
# duration, simulated) flown at no less than this many times real time, and never below
# MIN_CASE_TIMEOUT_S; JSBSim flies these routes hundreds of times faster than real time
MIN_REALTIME_FACTOR = 2.0
MIN_CASE_TIMEOUT_S = 120.0
KILL_WAIT_S = 5.0


class Verdict(Enum):
    PASS = "pass"  # flown, checked, no violation
    FAIL = "fail"  # flown, checked, at least one violation
    NOT_FLYABLE = "not_flyable"  # not flown: the conditions cannot succeed (``reason`` says why)
    ERROR = "error"  # the case's worker crashed, hung or raised (``reason`` says how)


class Engine(Enum):
    LOCAL = "local"  # a process per case on this machine, ``workers`` at a time
    RAY = "ray"  # a Ray task per case (``address``: a cluster; None: a local Ray)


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
    route in local metres, where the scenario's own aircraft are, whether to keep every case."""

    scenario: Scenario
    waypoints_m: NDArray[np.float64]
    aircraft_dir: Path | None = None
    keep_all: bool = False


@dataclass(frozen=True)
class CaseOutcome:
    """A finished case: its row (:data:`COLUMNS`) and the files kept for it, by name."""

    row: Row
    files: dict[str, bytes] = dataclasses.field(default_factory=dict)


Runner = Callable[[CaseJob, Case], CaseOutcome]


@dataclass(frozen=True)
class CampaignProgress:
    """Where a campaign is: cases ``done`` of ``total`` (resumed ones included), how many of
    those did not pass, and the estimated seconds left (None until a case has been flown)."""

    done: int
    total: int
    failed: int
    eta_s: float | None


@dataclass(frozen=True)
class SweepResult:
    """A campaign's outcome: one row per finished case in table order (:data:`COLUMNS`), the
    summary (as in ``summary.json``) and where everything was written. ``no_route`` is the
    planner's reason when there was no route to fly (then nothing was flown)."""

    rows: pd.DataFrame
    summary: dict[str, Any]
    out_dir: Path
    interrupted: bool = False
    no_route: str = ""

    @property
    def ok(self) -> bool:
        """True when every case was flown and passed."""
        return bool(self.summary.get("ok", False))

    @property
    def results_csv(self) -> Path:
        return self.out_dir / "results.csv"

    @property
    def results_parquet(self) -> Path:
        return self.out_dir / "results.parquet"

    @property
    def summary_json(self) -> Path:
        return self.out_dir / "summary.json"

    @property
    def report_html(self) -> Path:
        return self.out_dir / "report.html"


# -- the cases -----------------------------------------------------------------------------------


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
    return max(MIN_CASE_TIMEOUT_S, limit_s / MIN_REALTIME_FACTOR)


# -- one case ------------------------------------------------------------------------------------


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
            outcome = fly(
                flown, job.waypoints_m, mcap, aircraft_dir=job.aircraft_dir, log_in_child=False
            )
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


def _guarded(runner: Runner, job: CaseJob, case: Case) -> CaseOutcome:
    """``runner``'s outcome, or an ``error`` row if it raised: a case's failure is its own."""
    wall0_s = time.perf_counter()
    try:
        return runner(job, case)
    except Exception as e:
        reason = f"the case raised {type(e).__name__}: {e}".replace("\n", " ")
        outcome = unflown_outcome(case, Verdict.ERROR, reason, traceback.format_exc())
        outcome.row["wall_time_s"] = time.perf_counter() - wall0_s
        return outcome


# -- the local engine ----------------------------------------------------------------------------


def _die_with_parent() -> None:
    """Linux: this process gets SIGKILL when its parent dies (a worker never outlives the
    campaign that started it). Elsewhere the parent kills its workers on the way out."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    pr_set_pdeathsig = 1
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGKILL)


def _worker_main(conn: Connection, runner: Runner, job: CaseJob, case: Case) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the campaign's to handle
    for signum in (signal.SIGTERM, signal.SIGHUP):  # not the command's "stop as Ctrl-C"
        signal.signal(signum, signal.SIG_DFL)  # handlers, inherited by the fork: just end
    release_signals()  # forked with them held (run_local): none of the parent's handlers ran
    _die_with_parent()
    conn.send(_guarded(runner, job, case))
    conn.close()


@dataclass
class _Running:
    case: Case
    process: Any  # multiprocessing.Process (context-specific class)
    conn: Connection
    started_s: float
    timeout_s: float


def _died_reason(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        return f"the worker process died ({name}) before finishing the case"
    return f"the worker process exited (code {exitcode}) before finishing the case"


def _stop(process: Any) -> None:
    process.kill()
    process.join(KILL_WAIT_S)


def run_local(
    job: CaseJob,
    cases: Iterable[Case],
    on_outcome: Callable[[Case, CaseOutcome], None],
    *,
    workers: int,
    runner: Runner = fly_case,
    timeout_s: Callable[[CaseJob, Case], float] = case_timeout_s,
) -> None:
    """Run ``cases`` as processes of their own, ``workers`` at a time, calling ``on_outcome``
    (in this process) as each ends. A worker that dies or outlives its timeout is an ``error``
    outcome. On any exception (KeyboardInterrupt included) the running workers are killed."""
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    pending = deque(cases)
    running: list[_Running] = []
    try:
        while pending or running:
            while pending and len(running) < workers:
                case = pending.popleft()
                recv, send = ctx.Pipe(duplex=False)
                process = ctx.Process(
                    target=_worker_main, args=(send, runner, job, case), name=f"fitl-{case.id}"
                )
                with held_signals():
                    process.start()
                send.close()
                now = time.monotonic()
                running.append(_Running(case, process, recv, now, timeout_s(job, case)))
            next_deadline_s = min(r.started_s + r.timeout_s for r in running)
            waitables = [r.conn for r in running] + [r.process.sentinel for r in running]
            wait(waitables, timeout=max(0.0, next_deadline_s - time.monotonic()))
            still: list[_Running] = []
            for r in running:
                outcome = _poll(r)
                if outcome is None:
                    still.append(r)
                else:
                    on_outcome(r.case, outcome)
            running = still
    finally:
        for r in running:
            _stop(r.process)
            r.conn.close()


def _poll(r: _Running) -> CaseOutcome | None:
    """The outcome of a running case if it has one now (finished, died or timed out)."""
    elapsed_s = time.monotonic() - r.started_s
    if r.conn.poll():
        try:
            outcome: CaseOutcome = r.conn.recv()
        except (EOFError, OSError):
            r.process.join(KILL_WAIT_S)
            outcome = unflown_outcome(r.case, Verdict.ERROR, _died_reason(r.process.exitcode))
            outcome.row["wall_time_s"] = elapsed_s
        r.process.join(KILL_WAIT_S)
        r.conn.close()
        return outcome
    if r.process.exitcode is not None:
        outcome = unflown_outcome(r.case, Verdict.ERROR, _died_reason(r.process.exitcode))
    elif elapsed_s >= r.timeout_s:
        _stop(r.process)
        outcome = unflown_outcome(
            r.case,
            Verdict.ERROR,
            f"the case did not finish within {r.timeout_s:.0f} s of wall time: worker stopped",
        )
    else:
        return None
    r.conn.close()
    outcome.row["wall_time_s"] = elapsed_s
    return outcome


# -- the Ray engine ------------------------------------------------------------------------------


def ray_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("ray") is not None


def _ray_case(runner: Runner, job: CaseJob, case: Case) -> CaseOutcome:
    return _guarded(runner, job, case)


def run_ray(
    job: CaseJob,
    cases: Iterable[Case],
    on_outcome: Callable[[Case, CaseOutcome], None],
    *,
    workers: int | None,
    address: str | None,
    runner: Runner = fly_case,
    timeout_s: Callable[[CaseJob, Case], float] = case_timeout_s,
) -> None:
    """Run ``cases`` as Ray tasks (one CPU each) on the cluster at ``address`` (``"auto"``: the
    one this machine belongs to; None: a local Ray of ``workers`` CPUs, stopped at the end).
    At most as many cases are in flight as there are CPUs, so a case's clock starts when it
    does; a crashed worker or a case past its timeout is an ``error`` outcome."""
    if not ray_available():
        raise UsageError("--engine ray: Ray is not installed; pip install 'fitl[ray]'")
    import logging

    import ray
    from ray.exceptions import RayError

    started_here = not ray.is_initialized()
    if started_here:
        ray.init(
            address=address,
            num_cpus=workers if address is None else None,
            include_dashboard=False,
            log_to_driver=False,
            logging_level=logging.ERROR,
            configure_logging=True,
        )
    try:
        slots = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        remote = ray.remote(num_cpus=1, max_retries=0)(_ray_case)
        job_ref = ray.put(job)
        pending = deque(cases)
        in_flight: dict[Any, tuple[Case, float, float]] = {}
        try:
            while pending or in_flight:
                while pending and len(in_flight) < slots:
                    case = pending.popleft()
                    ref = remote.remote(runner, job_ref, case)
                    in_flight[ref] = (case, time.monotonic(), timeout_s(job, case))
                deadline_s = min(t0 + limit for _, t0, limit in in_flight.values())
                done, _ = ray.wait(
                    list(in_flight),
                    num_returns=1,
                    timeout=max(0.01, deadline_s - time.monotonic()),
                )
                now = time.monotonic()
                for ref in list(in_flight):
                    case, t0, limit = in_flight[ref]
                    if ref in done:
                        try:
                            outcome = ray.get(ref)
                        except RayError as e:
                            why = str(e).strip().splitlines()[0] if str(e).strip() else ""
                            outcome = unflown_outcome(
                                case,
                                Verdict.ERROR,
                                f"the Ray task failed: {type(e).__name__}"
                                f"{': ' + why if why else ''}",
                            )
                            outcome.row["wall_time_s"] = now - t0
                    elif now - t0 >= limit:
                        ray.cancel(ref, force=True)
                        outcome = unflown_outcome(
                            case,
                            Verdict.ERROR,
                            f"the case did not finish within {limit:.0f} s of wall time:"
                            " task cancelled",
                        )
                        outcome.row["wall_time_s"] = now - t0
                    else:
                        continue
                    del in_flight[ref]
                    on_outcome(case, outcome)
        finally:
            for ref in in_flight:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)
    finally:
        if started_here:
            ray.shutdown()


# -- resume and results --------------------------------------------------------------------------


def fingerprint(scenario: Scenario, waypoints_m: ArrayLike) -> str:
    """What a case's row depends on besides its conditions: the scenario with its validation
    table and the conditions' fields neutralized, and the route. Hex SHA-256."""
    neutral = Condition("-", 0.0, 0.0, Turbulence.NONE, 0).apply(
        dataclasses.replace(scenario, validation=Validation())
    )
    doc = {
        "scenario": neutral.to_dict(),
        "route": np.round(np.asarray(waypoints_m, dtype=float), 6).tolist(),
    }
    text = json.dumps(doc, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


class Journal:
    """``journal.jsonl``: one line per finished case, appended and flushed as it finishes.

    A last line cut short by a crash is ignored; a line of another campaign (another
    fingerprint) makes the folder refuse this one."""

    def __init__(self, path: Path, campaign: str) -> None:
        self.path = path
        self.campaign = campaign

    def load(self) -> dict[str, Row]:
        rows: dict[str, Row] = {}
        if not self.path.exists():
            return rows
        with self.path.open(encoding="utf-8") as f:
            for line in f:
                try:
                    entry = json.loads(line)
                    row = entry["row"]
                    campaign = entry["campaign"]
                    case_id = row["case"]
                except (ValueError, KeyError, TypeError):
                    continue  # a line cut short when a run was killed
                if campaign != self.campaign:
                    raise UsageError(
                        f"-o: {self.path.parent} holds a sweep of another scenario or route;"
                        " give another folder (or delete it)"
                    )
                rows[case_id] = row
        return rows

    def append(self, row: Row) -> None:
        line = json.dumps({"campaign": self.campaign, "row": row}, allow_nan=False) + "\n"
        with self.path.open("a+b") as f:
            if f.tell() > 0:
                f.seek(-1, os.SEEK_END)
                if f.read(1) != b"\n":  # a line cut short by a kill: end it, do not extend it
                    line = "\n" + line
            f.write(line.encode("utf-8"))
            f.flush()


def refuse_other_campaign(out_dir: Path, scenario: Scenario, waypoints_m: ArrayLike) -> None:
    """:class:`UsageError` if ``out_dir``'s journal holds another scenario's or route's cases:
    asked before anything (the route) is written there."""
    Journal(out_dir / JOURNAL, fingerprint(scenario, waypoints_m)).load()


def rows_frame(rows: list[Row]) -> pd.DataFrame:
    """The results table: :data:`COLUMNS` in order, integers nullable, text never null."""
    frame = pd.DataFrame(rows, columns=list(COLUMNS))
    for name in COLUMNS:
        if name in INT_COLUMNS:
            frame[name] = frame[name].astype("Int64")
        elif name in TEXT_COLUMNS:
            frame[name] = frame[name].fillna("").astype(str)
        else:
            frame[name] = frame[name].astype(float)
    return frame


def summarize(
    scenario: Scenario, frame: pd.DataFrame, total: int, interrupted: bool
) -> dict[str, Any]:
    """``summary.json``: counts by verdict, cases failed per violation kind (a case counts once
    per kind it has), the worst case per metric."""
    verdicts = frame["verdict"].value_counts().to_dict() if len(frame) else {}
    failed_by_kind = {
        kind: int((frame[f"violations_{kind}"].fillna(0) > 0).sum()) for kind in KINDS
    }
    worst: dict[str, dict[str, Any]] = {}
    for name in WORST_METRICS:
        values = frame[name].dropna() if len(frame) else frame[name]
        if values.empty:
            continue
        index = values.idxmin() if name in WORST_IS_LOWEST else values.idxmax()
        worst[name] = {"case": frame.at[index, "case"], "value": float(values[index])}
    passed = int(verdicts.get(Verdict.PASS.value, 0))
    return {
        "scenario": scenario.name,
        "cases": total,
        "done": len(frame),
        "passed": passed,
        "failed": int(verdicts.get(Verdict.FAIL.value, 0)),
        "not_flyable": int(verdicts.get(Verdict.NOT_FLYABLE.value, 0)),
        "errors": int(verdicts.get(Verdict.ERROR.value, 0)),
        "interrupted": interrupted,
        "ok": passed == total and not interrupted,
        "failed_by_kind": {k: n for k, n in failed_by_kind.items() if n},
        "worst": worst,
    }


def _write_case_files(out_dir: Path, case: Case, files: dict[str, bytes]) -> None:
    """``cases/ID/`` appears whole: written beside it, then renamed into place."""
    final = out_dir / CASES_DIR / case.id
    tmp = final.with_name(f".{case.id}.{os.getpid()}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        for name, data in files.items():
            (tmp / name).write_bytes(data)
        shutil.rmtree(final, ignore_errors=True)
        tmp.rename(final)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_results(
    out_dir: Path, scenario: Scenario, rows: list[Row], total: int, interrupted: bool
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """results.csv, results.parquet, summary.json and report.html, each whole or not at all."""
    from .campaign_report import write_campaign_report

    frame = rows_frame(rows)
    summary = summarize(scenario, frame, total, interrupted)
    with atomic_output(out_dir / "results.csv") as tmp:
        frame.to_csv(tmp, index=False)
    with atomic_output(out_dir / "results.parquet") as tmp:
        frame.to_parquet(tmp, index=False)
    write_json(out_dir / "summary.json", summary)
    write_campaign_report(scenario, frame, summary, out_dir / "report.html")
    return frame, summary


# -- the campaign --------------------------------------------------------------------------------


def default_workers() -> int:
    """The cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def run_campaign(
    job: CaseJob,
    out_dir: Path,
    *,
    engine: Engine = Engine.LOCAL,
    workers: int | None = None,
    address: str | None = None,
    runner: Runner = fly_case,
    timeout_s: Callable[[CaseJob, Case], float] = case_timeout_s,
    progress: Callable[[CampaignProgress], Any] | None = None,
) -> SweepResult:
    """Fly every case of ``job.scenario``'s table that ``out_dir``'s journal does not already
    hold, then write the results folder (also when interrupted: then KeyboardInterrupt is
    raised again once the finished cases are written)."""
    scenario = job.scenario
    cases = campaign_cases(scenario)
    out_dir.mkdir(parents=True, exist_ok=True)
    journal = Journal(out_dir / JOURNAL, fingerprint(scenario, job.waypoints_m))
    done: dict[str, Row] = {
        case_id: row
        for case_id, row in journal.load().items()
        if row.get("verdict") != Verdict.ERROR.value
    }
    wanted = {c.id for c in cases}
    done = {k: v for k, v in done.items() if k in wanted}
    todo = [c for c in cases if c.id not in done]
    failed = sum(row["verdict"] != Verdict.PASS.value for row in done.values())
    # the ETA is the engine's pace: resumed and not-flyable cases take no time
    flown, t0_s = 0, time.monotonic()

    def record(case: Case, outcome: CaseOutcome) -> None:
        nonlocal failed, flown
        if outcome.files:
            _write_case_files(out_dir, case, outcome.files)
        journal.append(outcome.row)
        done[case.id] = outcome.row
        failed += outcome.row["verdict"] != Verdict.PASS.value
        if outcome.row["verdict"] != Verdict.NOT_FLYABLE.value:
            flown += 1
        if progress is not None:
            left = len(cases) - len(done)
            eta_s = (time.monotonic() - t0_s) / flown * left if flown else None
            progress(CampaignProgress(len(done), len(cases), failed, eta_s if left else 0.0))

    if progress is not None:
        progress(CampaignProgress(len(done), len(cases), failed, None))
    flyable: list[Case] = []
    aircraft: dict[str, str] = {}  # model: why it cannot fly ("" if it can), asked once each
    for case in todo:
        reason = wind_reason(scenario, case.condition)
        if not reason:
            model = case.condition.aircraft
            if model not in aircraft:
                aircraft[model] = aircraft_reason(job, model)
            reason = aircraft[model]
        if reason:
            outcome = unflown_outcome(case, Verdict.NOT_FLYABLE, reason)
            outcome.row["wall_time_s"] = 0.0
            record(case, outcome)
        else:
            flyable.append(case)
    t0_s = time.monotonic()  # the engine starts here
    interrupted = False
    try:
        if engine is Engine.RAY:
            run_ray(
                job, flyable, record, workers=workers, address=address, runner=runner,
                timeout_s=timeout_s,
            )  # fmt: skip
        else:
            run_local(
                job, flyable, record, workers=workers or default_workers(), runner=runner,
                timeout_s=timeout_s,
            )  # fmt: skip
    except KeyboardInterrupt:
        interrupted = True
    rows = [done[c.id] for c in cases if c.id in done]
    frame, summary = write_results(out_dir, scenario, rows, len(cases), interrupted)
    if interrupted:
        raise KeyboardInterrupt
    return SweepResult(frame, summary, out_dir)


def plan_route(scenario: Scenario) -> tuple[NDArray[np.float64] | None, str, dict[str, Any]]:
    """(waypoints or None, why not, route GeoJSON) from the scenario's own planner, verified."""
    from planner import PlanStatus, plan, route_to_geojson
    from routes import verify_route

    result = plan(scenario)
    if result.status is not PlanStatus.FOUND:
        return None, f"{result.headline}: {result.reason}", {}
    problems = verify_route(scenario, result.waypoints_m)
    if problems:
        return None, f"the planned route breaks the constraints: {problems[0].message}", {}
    return result.waypoints_m, "", route_to_geojson(scenario, result)


def sweep(
    scenario: Scenario | str | os.PathLike[str],
    waypoints_m: ArrayLike | str | os.PathLike[str] | None = None,
    *,
    out_dir: str | Path,
    engine: Engine | str = Engine.LOCAL,
    workers: int | None = None,
    address: str | None = None,
    keep_all: bool = False,
    aircraft_dir: str | os.PathLike[str] | None = None,
    progress: Callable[[CampaignProgress], Any] | None = None,
) -> SweepResult:
    """Fly a route under every condition of ``scenario.validation`` and write the results
    folder ``out_dir`` (module docstring). ``waypoints_m`` (local metres, start first; None:
    plan with the scenario's planner and write ``out_dir/route.geojson``); ``engine``
    "local" (``workers`` processes, default one per core) or "ray" (``address`` of a cluster,
    "auto" for the one this machine is in; None starts a local Ray); ``keep_all`` keeps every
    case's files, not only the failing ones'; ``progress`` is called as cases finish.

    No feasible route is an outcome: ``SweepResult.no_route`` says why and nothing is flown.
    Rerunning into the same ``out_dir`` resumes. Ctrl-C writes the finished cases, then raises
    KeyboardInterrupt. ``out_dir`` is locked while the sweep runs: a second sweep into it
    (which would interleave two journals) raises :class:`UsageError` at once.
    """
    from .api import as_scenario, route_waypoints

    sc = as_scenario(scenario)
    out = as_path(out_dir, "out_dir")
    chosen = as_enum(engine, Engine, "engine")
    if workers is not None:
        workers = as_int(workers, "workers", 1)
    if address is not None:
        address = as_str(address, "address")
    keep_all = as_bool(keep_all, "keep_all")
    if progress is not None:
        progress = as_callable(progress, "progress")
    if aircraft_dir is None:  # the scenario's own (load_scenario makes it absolute)
        aircraft_dir = sc.aircraft.aircraft_dir
    folder = None if aircraft_dir is None else as_path(aircraft_dir, "aircraft_dir")
    given = None if waypoints_m is None else route_waypoints(sc, waypoints_m, "waypoints_m")
    if chosen is Engine.RAY and not ray_available():
        raise UsageError("--engine ray: Ray is not installed; pip install 'fitl[ray]'")
    out.mkdir(parents=True, exist_ok=True)
    with locked_dir(out, "out_dir"):
        if given is None:
            route, why, geojson = plan_route(sc)
            if route is None:
                return SweepResult(
                    rows_frame([]), {"ok": False, "no_route": why}, out, no_route=why
                )
            refuse_other_campaign(out, sc, route)  # before the route is written there
            write_json(out / "route.geojson", geojson)
        else:
            route = given
        job = CaseJob(sc, route, folder, keep_all)
        return run_campaign(
            job, out, engine=chosen, workers=workers, address=address, progress=progress
        )
