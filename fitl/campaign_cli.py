"""``fitl sweep``: the command line of :mod:`fitl.campaign`."""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from scenarios.model import Scenario

from .api import check_aircraft
from .campaign import CampaignProgress, SweepResult, run_campaign, sweep_outputs
from .campaign_cases import CASES_DIR, CaseJob
from .campaign_engines import Engine, ray_available
from .campaign_results import refuse_other_campaign
from .commands import _aircraft_dir, _announce_live, _inputs, _load, plan_verified, write_route
from .condition_flags import override_validation
from .errors import UsageError
from .exits import EXIT_FINDING, EXIT_OK
from .outputs import refuse_inputs, run_dir
from .terminal import Progress, say

if TYPE_CHECKING:
    from flightsim.live_hub import HubLink


def _eta(seconds: float | None) -> str:
    if seconds is None:
        return "ETA --:--"
    minutes, secs = divmod(round(seconds), 60)
    hours, minutes = divmod(minutes, 60)
    return f"ETA {hours}:{minutes:02d}:{secs:02d}" if hours else f"ETA {minutes}:{secs:02d}"


class _Bar:
    """cases done / failed / ETA on stderr when it is a terminal."""

    def __init__(self) -> None:
        self.bar = Progress("sweep")

    def __call__(self, p: CampaignProgress) -> None:
        detail = f"{p.done}/{p.total} cases, {p.failed} not passed, {_eta(p.eta_s)}"
        self.bar(p.done / p.total if p.total else 1.0, detail)

    def close(self) -> None:
        self.bar.close()


def summary_lines(result: SweepResult) -> list[str]:
    s = result.summary
    lines = [
        f"{'OK' if result.ok else 'FAIL'}: {s['passed']} of {s['cases']} cases passed,"
        f" {s['failed']} failed, {s['not_flyable']} not flyable, {s['errors']} errors"
    ]
    if s["failed_by_kind"]:
        kinds = ", ".join(f"{k} {n}" for k, n in s["failed_by_kind"].items())
        lines.append(f"cases failed by kind: {kinds}")
    for metric in ("max_crosstrack_m", "row_margin_m", "dof_margin_m"):
        worst = s["worst"].get(metric)
        if worst:
            lines.append(f"worst {metric}: {worst['value']:.1f} ({worst['case']})")
    cases = ", cases/" if (result.out_dir / CASES_DIR).is_dir() else ""  # none kept: no folder
    lines.append(
        f"outputs: {result.out_dir}/ (results.csv, results.parquet, summary.json, report.html"
        f"{cases})"
    )
    return lines


def engine_of(args: argparse.Namespace) -> Engine:
    """``--engine`` (and ``--address``, Ray's only), refused where they cannot run."""
    engine = Engine(args.engine)
    if engine is Engine.RAY and not ray_available():
        raise UsageError("--engine ray: Ray is not installed; pip install 'fitl[ray]'")
    if args.address is not None and engine is not Engine.RAY:
        raise UsageError("--address: only with --engine ray")
    return engine


@contextlib.contextmanager
def live_view(args: argparse.Namespace, title: str) -> Iterator[HubLink | None]:
    """The sweep's live view while the ``with`` body runs (``--live``; docs/live.md), said on
    stderr; None without ``--live``."""
    if args.live is None:
        yield None
        return
    from flightsim.live_hub import LiveHub

    with LiveHub(args.live, title) as hub:
        _announce_live(hub.url)
        yield hub.link


def cmd_sweep(args: argparse.Namespace) -> int:
    engine = engine_of(args)
    if args.live is not None and engine is Engine.RAY:
        raise UsageError("--live: only with --engine local (the cases' own processes feed it)")
    scenario, path = _load(args.scenario, args, plans=args.route is None)
    scenario = override_validation(
        scenario,
        wind=args.wind,
        turbulence=args.turbulence,
        seeds=args.seeds,
        aircraft=args.aircraft,
        samples=args.samples,
    )
    aircraft_dir = _aircraft_dir(scenario, path)
    for model in args.aircraft or ():  # the scenario's own models are checked by the loader
        check_aircraft(model, aircraft_dir, "--aircraft")
    if args.output is not None:  # a given route is flown, not written: -o may hold it
        route = {} if args.route is None else {"route": Path(args.route)}
        outputs = sweep_outputs(args.output, plans=args.route is None)
        refuse_inputs(outputs, _inputs(path, **route))
    # -o is locked while the sweep writes there (two sweeps would interleave one journal);
    # without it the sweep has a new folder of its own
    with run_dir(args.output, f"{scenario.name}-sweep") as out_dir:
        return _sweep_into(out_dir, scenario, args, engine, aircraft_dir)


def _sweep_into(
    out_dir: Path,
    scenario: Scenario,
    args: argparse.Namespace,
    engine: Engine,
    aircraft_dir: Path | None,
) -> int:
    planned = None
    if args.route is not None:
        from .route_input import route_for_flight

        scenario, waypoints = route_for_flight(
            scenario, args.route, skip_unsupported=args.skip_unsupported
        )
    else:
        planned = plan_verified(scenario, None)
        if planned is None:
            return EXIT_FINDING
        waypoints = planned.waypoints_m
    refuse_other_campaign(out_dir, scenario, waypoints)  # before anything is written there
    # the live view first: an address it cannot serve at is refused with nothing written
    with live_view(args, scenario.name) as live:
        if planned is not None:
            write_route(scenario, planned, out_dir / "route.geojson")
        job = CaseJob(
            scenario,
            np.asarray(waypoints, dtype=float),
            aircraft_dir,
            args.keep_all,
            live=live,
            realtime_factor=args.realtime,
        )
        bar = _Bar()
        try:
            result = run_campaign(
                job, out_dir, engine=engine, workers=args.workers, address=args.address,
                progress=bar,
            )  # fmt: skip
        except KeyboardInterrupt:
            bar.close()
            # fitl.cli says it, once, after what stopped the sweep (Ctrl-C, SIGTERM...)
            raise KeyboardInterrupt(
                f"the finished cases are in {out_dir}/ (rerun the same command to fly the rest)"
            ) from None
        bar.close()
    for line in summary_lines(result):
        say(line)
    return EXIT_OK if result.ok else EXIT_FINDING
