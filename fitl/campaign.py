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

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from scenarios.model import Scenario

from .arguments import as_bool, as_callable, as_enum, as_int, as_path, as_str
from .campaign_cases import (
    CASES_DIR,
    Case,
    CaseJob,
    CaseOutcome,
    Row,
    Runner,
    Verdict,
    aircraft_reason,
    campaign_cases,
    case_timeout_s,
    fly_case,
    unflown_outcome,
    wind_reason,
)
from .campaign_engines import Engine, ray_available, run_local, run_ray
from .campaign_results import (
    JOURNAL,
    Journal,
    _write_case_files,
    fingerprint,
    refuse_other_campaign,
    rows_frame,
    write_results,
)
from .errors import UsageError
from .outputs import locked_dir, write_json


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


def sweep_outputs(out_dir: Path, *, plans: bool) -> list[Path]:
    """What a sweep writes in ``out_dir`` (the route only when it plans one; ``cases/ID/`` only
    for the cases kept): none of it may be one of the sweep's inputs."""
    names = ["results.csv", "results.parquet", "summary.json", "report.html", JOURNAL, CASES_DIR]
    return [out_dir / n for n in (["route.geojson"] if plans else []) + names]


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
    from .api import as_scenario, refuse_input_outputs, route_waypoints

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
    outputs = sweep_outputs(out, plans=given is None)
    refuse_input_outputs(outputs, "out_dir", scenario, route=waypoints_m)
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
