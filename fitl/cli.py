"""The `fitl` command line (SPEC.md "Command line").

Thin by design: each subcommand loads its inputs, calls one library function per stage and maps
outcomes to exit codes. Exit codes: 0 success / clean, 1 a finding (no feasible route,
violations), 2 bad input. Bad input is one line on stderr naming the file, the field and what is
wrong, never a traceback, and no partial output file is left behind.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import re
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, NoReturn

import numpy as np

from flightsim.errors import FlightError
from flightsim.loop import FlightOutcome, fly
from logs import LogError, check_log, read_log, write_report_html
from planner import PlannerError, PlanStatus, plan, read_route, route_to_geojson, verify_route
from scenarios import Algorithm, Scenario, ScenarioError, load_scenario, resolve_scenario
from scenarios.catalog import DEFAULT_SCENARIO, bundled_scenarios, describe
from scenarios.coverage import corridor_coverage
from scenarios.loader import available_aircraft, resolve_aircraft_dir
from scenarios.model import MAX_WIND_MPS

EXIT_OK = 0
EXIT_FINDING = 1
EXIT_BAD_INPUT = 2
# the root exception of every stage: each means bad input
BAD_INPUT = (ScenarioError, PlannerError, LogError, FlightError)


class UsageError(FlightError):
    """Bad command-line input (not a scenario or log problem)."""


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr and exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: {message} (see {self.prog} --help)\n")


# -- small helpers -------------------------------------------------------------------------------


@contextmanager
def atomic_output(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success.

    The temporary name is unique per process; it is created by the caller's ordinary open(),
    so the file gets the user's umask, unlike tempfile's private 0600 files.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)


def write_json(path: Path, data: Any) -> None:
    with atomic_output(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")


def default_run_dir(scenario_name: str, now: time.struct_time | None = None) -> Path:
    """runs/NAME-YYYYmmdd-HHMMSS/ under the current directory (SPEC.md).

    NAME is the scenario's name made safe for one folder name: a name such as "../x" must not
    put outputs outside runs/.
    """
    stamp = time.strftime("%Y%m%d-%H%M%S", now or time.localtime())
    safe = re.sub(r"[^A-Za-z0-9._-]+", "-", scenario_name).strip(".-") or "scenario"
    return Path("runs") / f"{safe}-{stamp}"


@dataclass(frozen=True)
class Wind:
    speed_mps: float
    from_deg: float


def parse_wind(text: str) -> Wind:
    """``SPEED@FROM_DEG`` (m/s, compass degrees the wind blows from), e.g. ``10@270``."""
    speed, sep, direction = text.partition("@")
    try:
        if not sep:
            raise ValueError
        wind = Wind(float(speed), float(direction))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected SPEED@FROM_DEG in m/s and degrees, e.g. 10@270, got {text!r}"
        ) from None
    if not (np.isfinite(wind.speed_mps) and 0 <= wind.speed_mps <= MAX_WIND_MPS):
        raise argparse.ArgumentTypeError(
            f"speed must be between 0 and {MAX_WIND_MPS:g} m/s, got {text!r}"
        )
    if not 0 <= wind.from_deg <= 360:
        raise argparse.ArgumentTypeError(
            f"direction must be a compass bearing in [0, 360] degrees, got {text!r}"
        )
    return wind


def parse_seed(text: str) -> int:
    try:
        seed = int(text)
    except ValueError:
        seed = -1
    if seed < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return seed


class Progress:
    """A one-line progress bar on stderr, drawn only when stderr is a terminal."""

    def __init__(self, label: str, stream: IO[str] | None = None) -> None:
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty()
        self._last_drawn = -1

    def __call__(self, fraction: float) -> None:
        if not self.enabled:
            return
        percent = int(max(0.0, min(1.0, fraction)) * 100)
        if percent == self._last_drawn:
            return
        self._last_drawn = percent
        filled = percent * 30 // 100
        self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (30 - filled)}] {percent:3d}%")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self._last_drawn >= 0:
            self.stream.write("\n")
            self.stream.flush()


def _say(line: str = "") -> None:
    print(line, flush=True)


def _status(line: str) -> None:
    """What a long step is doing, on stderr, only for a person at a terminal."""
    if sys.stderr.isatty():
        print(line, file=sys.stderr, flush=True)


# -- loading -------------------------------------------------------------------------------------


def _load(arg: str | None) -> tuple[Scenario, Path]:

    path = resolve_scenario(arg)
    return load_scenario(path), path


def _aircraft_dir(scenario: Scenario, path: Path) -> Path | None:
    return resolve_aircraft_dir(scenario, path.parent)


# -- subcommands ---------------------------------------------------------------------------------


def cmd_scenarios(args: argparse.Namespace) -> int:
    bundled = bundled_scenarios()
    width = max((len(n) for n in bundled), default=0)
    for name, path in bundled.items():
        marker = " (default)" if name == DEFAULT_SCENARIO else ""
        _say(f"{name:<{width}}  {describe(path)}{marker}")
    return EXIT_OK


def cmd_validate(args: argparse.Namespace) -> int:
    scenario, path = _load(args.scenario)
    for line in scenario_summary_lines(scenario, path):
        _say(line)
    return EXIT_OK


def scenario_summary_lines(scenario: Scenario, path: Path) -> list[str]:
    infra, mission, storage = scenario.infrastructure, scenario.mission, scenario.storage
    about = f" — {scenario.description}" if scenario.description else ""
    start_goal_km = float(np.hypot(*np.subtract(mission.goal, mission.start))) / 1000
    no_fly_km2 = sum(z.polygon.area for z in scenario.no_fly) / 1e6
    return [
        f"{path}: valid",
        f"scenario        {scenario.name}{about}",
        f"infrastructure  {infra.line.length / 1000:.2f} km line,"
        f" corridor {infra.row_m:g}-{infra.dof_m:g} m ({infra.corridor.area / 1e6:.2f} km²)",
        f"mission         {start_goal_km:.2f} km start to goal, {mission.altitude_m:g} m MSL,"
        f" {mission.airspeed_mps:g} m/s, aircraft {scenario.aircraft.model}",
        f"no-fly zones    {len(scenario.no_fly)} ({no_fly_km2:.3f} km²)",
        f"base stations   {len(scenario.base_stations)}, radio {scenario.radio.model.value}",
        f"storage         {storage.capacity_mb:g} MB at {storage.video_mbps:g} Mbit/s:"
        f" d_zero {scenario.d_zero_m / 1000:.2f} km",
        *corridor_coverage(scenario).summary_lines(),
    ]


def output_file(arg: Path | None, default: Path, flag: str = "-o") -> Path:
    """Where a command writes its one file; refused up front, before any work, if unusable."""
    path = arg or default
    if path.is_dir():
        raise UsageError(f"{flag}: {path} is a directory; give a file name")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise UsageError(f"{flag}: {parent} is a file, not a folder")
            if not os.access(parent, os.W_OK):
                raise UsageError(f"{flag}: cannot write in {parent}")
            break
    return path


def output_dir(arg: Path | None, default: Path, flag: str = "-o") -> Path:
    path = arg or default
    if path.exists() and not path.is_dir():
        raise UsageError(f"{flag}: {path} exists and is not a folder")
    output_file(path / "probe", path / "probe", flag)  # the same checks on its parents
    return path


def cmd_plan(args: argparse.Namespace) -> int:
    scenario, _ = _load(args.scenario)
    out = output_file(args.output, default_run_dir(scenario.name) / "route.geojson")
    ok, _ = plan_to_file(scenario, args.algorithm, out)
    return EXIT_OK if ok else EXIT_FINDING


def plan_to_file(
    scenario: Scenario, algorithm_name: str | None, out: Path
) -> tuple[bool, np.ndarray | None]:
    """Plan, verify, write the route GeoJSON. Returns (ok, waypoints_m or None)."""
    algorithm = Algorithm(algorithm_name) if algorithm_name else None
    chosen = (algorithm or scenario.planner.algorithm).value
    _status(f"planning {scenario.name} with {chosen} (the first run compiles the planner)...")
    result = plan(scenario, algorithm)
    name = result.algorithm.value
    if result.status is not PlanStatus.FOUND:
        print(f"{scenario.name}: no feasible route ({name}): {result.reason}", file=sys.stderr)
        return False, None
    problems = verify_route(scenario, result.waypoints_m)
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        print(
            f"{scenario.name}: {name} returned a route that breaks the constraints, not written:"
            f" {problems[0].message}{more}",
            file=sys.stderr,
        )
        return False, None
    write_json(out, route_to_geojson(scenario, result))
    _say(
        f"route: {out} ({len(result.waypoints_m)} waypoints, {result.length_m / 1000:.2f} km,"
        f" {name}, {result.expansions} expansions, {result.plan_time_s:.2f} s)"
    )
    return True, result.waypoints_m


def cmd_fly(args: argparse.Namespace) -> int:
    scenario, path = _load(args.scenario)
    waypoints = read_route(Path(args.route), scenario)
    check_route_endpoints(scenario, waypoints, args.route)
    out = output_file(args.output, default_run_dir(scenario.name) / "flight.mcap")
    fly_to_file(scenario, path, waypoints, out, args.aircraft, args.wind, args.seed)
    return EXIT_OK


def check_route_endpoints(scenario: Scenario, waypoints: np.ndarray, route_arg: str) -> None:
    """A route flown for a scenario starts at its start and ends at its goal (SPEC.md)."""
    tolerance_m = max(scenario.planner.cell_m, 10.0)
    for which, index in (("start", 0), ("goal", -1)):
        gap_m = float(np.hypot(*np.subtract(waypoints[index], getattr(scenario.mission, which))))
        if gap_m > tolerance_m:
            end = "starts" if index == 0 else "ends"
            raise UsageError(
                f"{route_arg}: the route {end} {gap_m:,.0f} m from the scenario's {which}"
                f" (tolerance {tolerance_m:g} m): is it a route for {scenario.name!r}?"
            )


def fly_to_file(
    scenario: Scenario,
    path: Path,
    waypoints: np.ndarray,
    out: Path,
    aircraft: str | None = None,
    wind: Wind | None = None,
    seed: int | None = None,
) -> FlightOutcome:
    if aircraft is not None:
        names = available_aircraft(_aircraft_dir(scenario, path))
        if aircraft not in names:
            raise UsageError(
                f"--aircraft: unknown JSBSim aircraft {aircraft!r}; available: {', '.join(names)}"
            )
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
        )
    finally:
        progress.close()
    for warning in outcome.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    _say(
        f"flight: {out} ({outcome.end.value}: {outcome.reason};"
        f" {outcome.duration_s:.0f} s simulated,"
        f" {outcome.distance_m / 1000:.2f} km, max buffer {outcome.max_buffer_mb:.0f} MB,"
        f" {outcome.wall_time_s:.1f} s wall)"
    )
    return outcome


def cmd_check(args: argparse.Namespace) -> int:
    log = read_log(Path(args.flight))
    report = check_log(log)
    if args.json:
        _say(json.dumps(report.to_dict(), indent=2))
    else:
        for line in report.summary_lines():
            _say(line)
    return EXIT_OK if report.ok else EXIT_FINDING


def cmd_report(args: argparse.Namespace) -> int:
    flight = Path(args.flight)
    out = output_file(args.output, flight.with_suffix(".html"))
    log = read_log(flight)
    write_report_html(log, check_log(log), out)
    _say(f"report: {out}")
    return EXIT_OK


def cmd_run(args: argparse.Namespace) -> int:
    scenario, path = _load(args.scenario)
    out_dir = output_dir(args.output, default_run_dir(scenario.name))
    ok, waypoints = plan_to_file(scenario, None, out_dir / "route.geojson")
    if not ok:
        return EXIT_FINDING
    flight = out_dir / "flight.mcap"
    fly_to_file(scenario, path, waypoints, flight)
    _status("checking the flight log and writing the report...")
    log = read_log(flight)
    report = check_log(log)
    write_json(out_dir / "check.json", report.to_dict())
    write_report_html(log, report, out_dir / "report.html")
    for line in report.summary_lines():
        _say(line)
    _say(f"outputs: {out_dir}/ (route.geojson, flight.mcap, check.json, report.html)")
    return EXIT_OK if report.ok else EXIT_FINDING


# -- the parser ----------------------------------------------------------------------------------


def _version() -> str:
    try:
        return importlib.metadata.version("fitl")
    except importlib.metadata.PackageNotFoundError:  # run from a source tree, not installed
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="fitl",
        description="Flight-in-the-loop validation of UAV surveillance routes along linear "
        "infrastructure: plan a route, fly it in JSBSim, log to MCAP, check the log.",
    )
    parser.add_argument("--version", action="version", version=f"fitl {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=_Parser)  # fmt: skip
    scen_help = "a scenario file, or the name of a bundled scenario (see `fitl scenarios`)"

    p = sub.add_parser("run", help="plan, fly, check and report (default: the bundled default)")
    p.add_argument("scenario", nargs="?", help=scen_help + "; default: the bundled default")
    p.add_argument("-o", "--output", type=Path, help="output folder (default runs/NAME-TIME/)")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("plan", help="plan a route and write it as GeoJSON")
    p.add_argument("scenario", help=scen_help)
    p.add_argument(
        "-o", "--output", type=Path, help="route file (default runs/NAME-TIME/route.geojson)"
    )
    p.add_argument("--algorithm", choices=[a.value for a in Algorithm],
                   help="planner (default: the scenario's [planner] algorithm)")  # fmt: skip
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser("fly", help="fly a route in JSBSim and log the flight to MCAP")
    p.add_argument("scenario", help=scen_help)
    p.add_argument("--route", required=True, help="route GeoJSON (from `fitl plan`)")
    p.add_argument(
        "-o", "--output", type=Path, help="flight log (default runs/NAME-TIME/flight.mcap)"
    )
    p.add_argument("--aircraft", help="JSBSim aircraft model (default: the scenario's)")
    p.add_argument("--wind", type=parse_wind, help="SPEED@FROM_DEG, e.g. 10@270 (m/s, degrees)")
    p.add_argument("--seed", type=parse_seed, help="turbulence seed (default: the scenario's)")
    p.set_defaults(func=cmd_fly)

    p = sub.add_parser("check", help="check a flight log for violations")
    p.add_argument("flight", help="flight log (MCAP)")
    p.add_argument("--json", action="store_true", help="print the check report as JSON")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("report", help="write a self-contained HTML report of a flight log")
    p.add_argument("flight", help="flight log (MCAP)")
    p.add_argument("-o", "--output", type=Path, help="HTML file (default: beside the log)")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("validate", help="load and check a scenario, print a summary")
    p.add_argument("scenario", help=scen_help)
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("scenarios", help="list the bundled scenarios")
    p.set_defaults(func=cmd_scenarios)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    command = "fitl"
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        command = f"fitl {args.command}"
        func: Callable[[argparse.Namespace], int] = args.func
        try:
            return func(args)
        except BAD_INPUT as e:
            print(f"{command}: {e}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except OSError as e:
            if e.filename is None:
                raise
            # an output that cannot be written (disk full, permissions) is the user's to fix
            print(f"{command}: cannot write {e.filename}: {e.strerror}", file=sys.stderr)
            return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `fitl check x.mcap | head`
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
