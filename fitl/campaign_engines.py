"""Where a campaign's cases run. ``local``: each case in a process of its own (forked where the
platform forks, so a case starts with everything imported), ``workers`` at a time; ``ray``:
each case a Ray task. A worker that dies or hangs fails its own case (verdict ``error``, with
the reason), never the campaign."""

from __future__ import annotations

import contextlib
import multiprocessing
import signal
import sys
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from enum import Enum
from multiprocessing.connection import Connection, wait
from typing import Any

from flightsim.processes import held_signals, release_signals

from .campaign_cases import (
    Case,
    CaseJob,
    CaseOutcome,
    Runner,
    Verdict,
    case_timeout_s,
    fly_case,
    guarded_case,
    unflown_outcome,
)
from .errors import UsageError


class Engine(Enum):
    LOCAL = "local"  # a process per case on this machine, ``workers`` at a time
    RAY = "ray"  # a Ray task per case (``address``: a cluster; None: a local Ray)


KILL_WAIT_S = 5.0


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
    conn.send(guarded_case(runner, job, case))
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


def ray_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("ray") is not None


def _ray_case(runner: Runner, job: CaseJob, case: Case) -> CaseOutcome:
    return guarded_case(runner, job, case)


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
