"""The subcommands of ``fitl`` (SPEC.md "Command line"): each loads its inputs, calls one
library function per stage and maps outcomes to exit codes. Imported only once a command runs,
so ``fitl --help`` does not pay for the stages; and each command imports the stages it uses
inside its own body, so ``fitl check`` does not pay for the planner (numba), the report
(plotly) or the simulator (JSBSim)."""

from __future__ import annotations

import argparse
import glob
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from .api import check_aircraft
from .condition_flags import with_turbulence
from .errors import UsageError
from .exits import EXIT_FINDING, EXIT_OK
from .outputs import output_file, refuse_inputs, run_dir, run_file, write_json
from .terminal import Progress, note, say, status, warn
from .wind import Wind

if TYPE_CHECKING:
    import numpy as np

    from flightsim.live import LiveAddress
    from flightsim.loop import FlightOutcome
    from logs import FlightLog
    from planner.registry import PlanResult
    from scenarios import Scenario

# -- loading -------------------------------------------------------------------------------------


def _load(
    arg: str | None, args: argparse.Namespace | None = None, *, plans: bool = False
) -> tuple[Scenario, Path]:
    """The scenario ``arg`` (a file or a bundled name); the files it names must lie in its
    folder unless ``--allow-outside-paths``. ``plans``: the command plans a route, so the
    scenario must meet the planner's bounds too (:mod:`scenarios.planning`)."""
    from scenarios import load_scenario, resolve_scenario

    path = resolve_scenario(arg)
    allow = getattr(args, "allow_outside_paths", False)
    scenario = load_scenario(path, allow_outside_paths=allow)
    if plans:
        from scenarios.planning import check_plannable

        check_plannable(scenario, str(path))
    return scenario, path


def _inputs(path: Path, **more: Path) -> dict[str, Path]:
    """What a command reads and must never write over: the scenario's files and ``more``."""
    from scenarios.loader import scenario_inputs

    return {**scenario_inputs(path), **{k.replace("_", " "): v for k, v in more.items()}}


def _aircraft_dir(scenario: Scenario, path: Path) -> Path | None:
    from scenarios.aircraft_dirs import resolve_aircraft_dir

    return resolve_aircraft_dir(scenario, path.parent)


# -- subcommands ---------------------------------------------------------------------------------


def cmd_scenarios(args: argparse.Namespace) -> int:
    from scenarios.catalog import DEFAULT_SCENARIO, bundled_scenarios, describe

    bundled = bundled_scenarios()
    width = max((len(n) for n in bundled), default=0)
    for name, path in bundled.items():
        marker = " (default)" if name == DEFAULT_SCENARIO else ""
        say(f"{name:<{width}}  {describe(path)}{marker}")
    return EXIT_OK


def cmd_validate(args: argparse.Namespace) -> int:
    scenario, path = _load(args.scenario, args)
    for line in scenario_summary_lines(scenario, path):
        say(line)
    return EXIT_OK


def scenario_summary_lines(scenario: Scenario, path: Path) -> list[str]:
    import numpy as np

    from scenarios.coverage import corridor_coverage
    from scenarios.frame import scale_error_at
    from scenarios.loader import farthest_easting_m
    from scenarios.planning import planning_problem

    infra, mission, storage = scenario.infrastructure, scenario.mission, scenario.storage
    reach_m = farthest_easting_m(scenario)
    about = f" — {scenario.description}" if scenario.description else ""
    start_goal_km = float(np.hypot(*np.subtract(mission.goal, mission.start))) / 1000
    no_fly_km2 = sum(z.polygon.area for z in scenario.no_fly) / 1e6
    return [
        f"{path}: valid",
        f"scenario        {scenario.name}{about}",
        f"infrastructure  {infra.line.length / 1000:.2f} km line,"
        f" corridor {infra.row_m:g}-{infra.dof_m:g} m ({infra.corridor.area / 1e6:.2f} km²)",
        f"mission         {start_goal_km:.2f} km start to goal, {mission.altitude_m:g} m"
        f" {'above the ground' if mission.altitude_ref.value == 'agl' else 'MSL'},"
        f" {mission.airspeed_mps:g} m/s, aircraft {scenario.aircraft.model}",
        f"no-fly zones    {len(scenario.no_fly)} ({no_fly_km2:.3f} km²)",
        f"base stations   {len(scenario.base_stations)}, radio {scenario.radio.model.value}",
        f"storage         {storage.capacity_mb:g} MB at {storage.video_mbps:g} Mbit/s:"
        f" d_zero {scenario.d_zero_m / 1000:.2f} km",
        f"local frame     centred at [{scenario.origin[0]:g}, {scenario.origin[1]:g}]; the"
        f" scenario reaches {reach_m / 1000:.1f} km east or west of its meridian, where"
        f" distances are stretched by {float(scale_error_at(reach_m)):.4%}",
        *([f"terrain         {scenario.terrain.summary()}"] if scenario.terrain else []),
        *corridor_coverage(scenario).summary_lines(),
        *(
            [f"planning        not at these cells ({problem[0]}: {problem[1]}): fitl plan and"
             " run refuse it; a given route flies"]
            if (problem := planning_problem(scenario))
            else []
        ),
    ]  # fmt: skip


def cmd_plan(args: argparse.Namespace) -> int:
    scenario, path = _load(args.scenario, args, plans=True)
    if args.output is not None:
        refuse_inputs([args.output], _inputs(path))
    with run_file(args.output, scenario.name, "route.geojson") as out:
        ok, waypoints = plan_to_file(scenario, args.algorithm, out)
    if waypoints is not None and scenario.terrain is not None:  # before anyone flies it
        from flightsim.terrain_following import terrain_warnings

        for warning in terrain_warnings(scenario, waypoints, _aircraft_dir(scenario, path)):
            warn(warning.text)
    return EXIT_OK if ok else EXIT_FINDING


def plan_to_file(
    scenario: Scenario, algorithm_name: str | None, out: Path
) -> tuple[bool, np.ndarray | None]:
    """Plan, verify, write the route GeoJSON. Returns (ok, waypoints_m or None)."""
    result = plan_verified(scenario, algorithm_name)
    if result is None:
        return False, None
    write_route(scenario, result, out)
    return True, result.waypoints_m


def plan_verified(scenario: Scenario, algorithm_name: str | None) -> PlanResult | None:
    """A found route that meets every constraint, or None (and why, on stderr)."""
    from planner import PlanStatus, plan
    from routes import verify_route
    from scenarios import Algorithm

    algorithm = Algorithm(algorithm_name) if algorithm_name else None
    chosen = (algorithm or scenario.planner.algorithm).value
    status(f"planning {scenario.name} with {chosen} (the first run compiles the planner)...")
    result = plan(scenario, algorithm)
    name = result.algorithm.value
    if result.status is not PlanStatus.FOUND:
        print(f"{scenario.name}: {result.headline}: {result.reason}", file=sys.stderr)
        return None
    problems = verify_route(scenario, result.waypoints_m)
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        print(
            f"{scenario.name}: {name} returned a route that breaks the constraints, not written:"
            f" {problems[0].message}{more}",
            file=sys.stderr,
        )
        return None
    return result


def write_route(scenario: Scenario, result: PlanResult, out: Path) -> None:
    from planner import route_to_geojson

    write_json(out, route_to_geojson(scenario, result))
    say(
        f"route: {out} ({len(result.waypoints_m)} waypoints, {result.length_m / 1000:.2f} km,"
        f" {result.algorithm.value}, {result.expansions} expansions,"
        f" {result.plan_time_s:.2f} s)"
    )


def cmd_fly(args: argparse.Namespace) -> int:
    scenario, path = _load(args.scenario, args)  # refused before the stages load
    from .route_input import route_for_flight

    if args.output is not None:
        refuse_inputs([args.output], _inputs(path, route=Path(args.route)))
    flown, waypoints = route_for_flight(
        scenario, args.route, skip_unsupported=args.skip_unsupported
    )
    flown = with_turbulence(flown, args.turbulence)
    with run_file(args.output, scenario.name, "flight.mcap") as out:
        fly_to_file(flown, path, waypoints, out, args.aircraft, args.wind, args.seed,
                    live=args.live, realtime_factor=args.realtime)  # fmt: skip
    return EXIT_OK


def fly_to_file(
    scenario: Scenario,
    path: Path,
    waypoints: np.ndarray,
    out: Path,
    aircraft: str | None = None,
    wind: Wind | None = None,
    seed: int | None = None,
    *,
    live: LiveAddress | None = None,
    realtime_factor: float | None = None,
) -> FlightOutcome:
    from flightsim.errors import EnvelopeError
    from flightsim.loop import fly

    if aircraft is not None:
        check_aircraft(aircraft, _aircraft_dir(scenario, path), "--aircraft")
    progress = Progress("flying")
    try:
        outcome = fly(
            scenario,
            waypoints,
            out,
            aircraft_model=aircraft,
            wind=(wind.speed_mps, wind.from_deg) if wind else None,
            seed=seed,
            progress=progress,
            aircraft_dir=_aircraft_dir(scenario, path),
            live=live,
            on_live=_announce_live,
            realtime_factor=realtime_factor,
        )
    except EnvelopeError as e:  # say which input chose the aircraft that cannot fly the mission
        raise EnvelopeError(
            f"{path}: {'--aircraft' if aircraft else 'aircraft.model'}: {e}"
        ) from None
    finally:
        progress.close()
    for warning in outcome.warnings:
        warn(warning)
    say(
        f"flight: {out} ({outcome.end.value}: {outcome.reason};"
        f" {outcome.duration_s:.0f} s simulated,"
        f" {outcome.distance_m / 1000:.2f} km, max buffer {outcome.max_buffer_mb:.0f} MB,"
        f" {outcome.wall_time_s:.1f} s wall)"
    )
    return outcome


def _announce_live(url: str) -> None:
    """Where the live view is, on stderr whatever it is (a script reads the port from it)."""
    from logs import foxglove_layout_path

    print(f"live view: {url} (Foxglove: Open connection > Foxglove WebSocket; layout:"
          f" {foxglove_layout_path()})", file=sys.stderr, flush=True)  # fmt: skip


def load_flight_arg(args: argparse.Namespace) -> FlightLog:
    """The log of ``args.flight``, with ``--scenario`` and ``--fix-topic`` applied; what was
    applied is said on stderr (a different verdict must not come as a surprise)."""
    flight = Path(args.flight)
    if not flight.exists():
        left = sorted(flight.parent.glob(f"{glob.escape(flight.name)}.*.tmp"))
        if left:  # a killed flight's log: it reads back up to its last finished chunk
            empty = left[-1].stat().st_size == 0  # killed before its first chunk
            raise UsageError(
                f"{flight}: not found; a flight that did not finish left {left[-1]}"
                + (
                    ", which is empty: it logged nothing"
                    if empty
                    else " (its finished chunks read back: check that file)"
                )
            )
    from logs.logformat import LogFormat, sniff_format

    found = sniff_format(flight)
    if found not in (None, LogFormat.MCAP):  # a ULog, tlog or DataFlash log
        return _real_flight_arg(args, found.value)
    from logs.logfile import open_mcap

    open_mcap(args.flight).close()  # a missing or non-MCAP file before the reader loads
    if args.scenario is None and args.fix_topic is None:
        from logs import LogError, read_log
        from logs.errors import LogLimitError

        try:
            return read_log(flight)
        except LogLimitError:
            raise  # too big to read: no second reading for a hint
        except LogError as e:
            from logs.foreign import foreign_hint

            raise LogError(f"{e}{foreign_hint(args.flight)}") from None
    from logs import load_flight

    scenario, label = None, ""
    if args.scenario is not None:
        scenario, path = _load(args.scenario, args)
        label = str(path) if Path(args.scenario).exists() else args.scenario
    display = args.command == "report"  # attitude and airspeed: only the report plots them
    loaded = load_flight(flight, scenario, label, args.fix_topic, display=display)
    for line in loaded.notes:
        note(line)
    return loaded.log


def _real_flight_arg(args: argparse.Namespace, format_name: str) -> FlightLog:
    """``args.flight``, a real flight's log (docs/realflight.md), checked against
    ``--scenario``, which it needs: such a log carries no scenario."""
    if args.fix_topic is not None:
        raise UsageError(f"{args.flight}: --fix-topic is for MCAP logs; this is {format_name}")
    if args.scenario is None:
        raise UsageError(
            f"{args.flight}: a {format_name} file has no scenario: give the one to check it"
            " against with --scenario SCENARIO"
        )
    scenario, _ = _load(args.scenario, args)
    from logs.realflight import load_real_flight

    # the attitude and airspeed are for the report's plots only: `fitl check` skips them
    loaded = load_real_flight(args.flight, scenario, display=args.command == "report")
    for line in loaded.notes:
        note(line)
    return loaded.log


def cmd_check(args: argparse.Namespace) -> int:
    log = load_flight_arg(args)  # a file that is no log is refused before the checks load
    from logs import check_log

    report = check_log(log)
    if args.json:
        say(json.dumps(report.to_dict(), indent=2))
    else:
        for line in report.summary_lines():
            say(line)
    return EXIT_OK if report.ok else EXIT_FINDING


def cmd_report(args: argparse.Namespace) -> int:
    flight = Path(args.flight)
    out = output_file(args.output, flight.with_suffix(".html"))
    inputs = {"flight log": flight}
    if args.scenario is not None:
        from scenarios import resolve_scenario

        inputs = {**inputs, **_inputs(resolve_scenario(args.scenario))}
    refuse_inputs([out], inputs, given=args.output is not None)
    log = load_flight_arg(args)  # a file that is no log is refused before the report loads
    from logs import check_log, write_report_html
    from logs.realflight import with_display_values

    write_report_html(with_display_values(log), check_log(log), out)
    say(f"report: {out}")
    return EXIT_OK


def cmd_run(args: argparse.Namespace) -> int:
    scenario, path = _load(args.scenario, args, plans=True)  # refused before the stages load
    if args.output is not None:
        refuse_inputs([args.output / name for name in RUN_OUTPUTS], _inputs(path))
    with run_dir(args.output, scenario.name) as out_dir:
        return _run_in(scenario, path, out_dir, args)


RUN_OUTPUTS = ("route.geojson", "flight.mcap", "check.json", "report.html")


def _run_in(scenario: Scenario, path: Path, out_dir: Path, args: argparse.Namespace) -> int:
    from logs import check_log, read_log, write_report_html

    ok, waypoints = plan_to_file(scenario, None, out_dir / "route.geojson")
    if not ok:
        return EXIT_FINDING
    flight = out_dir / "flight.mcap"
    scenario = with_turbulence(scenario, args.turbulence)
    fly_to_file(scenario, path, waypoints, flight, args.aircraft, args.wind, args.seed,
                live=args.live, realtime_factor=args.realtime)  # fmt: skip
    status("checking the flight log and writing the report...")
    log = read_log(flight)
    report = check_log(log)
    write_json(out_dir / "check.json", report.to_dict())
    write_report_html(log, report, out_dir / "report.html")
    for line in report.summary_lines():
        say(line)
    say(f"outputs: {out_dir}/ ({', '.join(RUN_OUTPUTS)})")
    return EXIT_OK if report.ok else EXIT_FINDING
