"""The `fitl` command line (SPEC.md "Command line"): the parser and the exit-code mapping.

Thin by design: a subcommand is a ``cmd_*`` function named by ``handler`` (``module:function``)
and imported only when it runs. Bad input is one line on stderr naming the file, the field and
what is wrong, never a traceback, and no partial output file is left behind.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

from scenarios.errors import FitlError
from scenarios.options import Algorithm

from .condition_flags import (
    parse_name_list,
    parse_samples,
    parse_seed_list,
    parse_turbulence,
    parse_turbulence_list,
    parse_wind_grid,
)
from .exits import EXIT_BAD_INPUT, EXIT_OK, exit_for_signal
from .live_flags import add_live_flags
from .wind import parse_int, parse_seed, parse_wind


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr and exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: {message} (see {self.prog} --help)\n")


def _handler(spec: str) -> Callable[[argparse.Namespace], int]:
    module, _, function = spec.partition(":")
    return getattr(importlib.import_module(module), function)


# -- the parser ----------------------------------------------------------------------------------

ROUTE_HELP = "route file: GeoJSON (from `fitl plan`), QGroundControl .plan or QGC WPL 110"
SKIP_HELP = "skip (with a warning) mission items fitl cannot fly, instead of refusing the file"
# the names fitl.exchange_cmd maps onto its enums; literal here so --help loads no stage
EXPORT_FORMATS = ("plan", "wpl", "kml", "geojson")
FIRMWARES = ("ardupilot", "px4")


class _Version(argparse.Action):
    """``--version``, looked up only when asked for (importlib.metadata costs start-up time)."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: object) -> None:
        super().__init__(option_strings, dest, nargs=0, help="print the version and exit")

    def __call__(self, parser: argparse.ArgumentParser, *_: object) -> NoReturn:
        import importlib.metadata

        try:
            version = importlib.metadata.version("fitl")
        except importlib.metadata.PackageNotFoundError:  # run from a source tree, not installed
            version = "unknown"
        print(f"fitl {version}")  # on stdout, as argparse's own version action does
        parser.exit(EXIT_OK)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="fitl",
        description="Flight-in-the-loop validation of UAV surveillance routes along linear "
        "infrastructure: plan a route, fly it in JSBSim, log to MCAP, check the log.",
    )
    parser.add_argument("--version", action=_Version)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=_Parser)  # fmt: skip
    scen_help = "a scenario file, or the name of a bundled scenario (see `fitl scenarios`)"

    p = sub.add_parser("run", help="plan, fly, check and report (default: the bundled default)")
    p.add_argument("scenario", nargs="?", help=scen_help + "; default: the bundled default")
    p.add_argument("-o", "--output", type=Path, help="output folder (default runs/NAME-TIME/)")
    _condition_flags(p)
    p.add_argument(
        "--repair",
        action="store_true",
        help="fly [validation]'s cases, re-plan under what fails, until all are clean",
    )
    p.add_argument(
        "--rounds",
        type=_positive_int,
        metavar="N",
        help="with --repair: at most N rounds of plan and sweep (default 8)",
    )
    _engine_flags(p, "with --repair: ")
    add_live_flags(p)
    _allow_outside_argument(p)
    p.set_defaults(handler="fitl.repair_cli:cmd_run")  # fmt: skip

    p = sub.add_parser("plan", help="plan a route and write it as GeoJSON")
    p.add_argument("scenario", help=scen_help)
    p.add_argument(
        "-o", "--output", type=Path, help="route file (default runs/NAME-TIME/route.geojson)"
    )
    p.add_argument("--algorithm", choices=[a.value for a in Algorithm],
                   help="planner (default: the scenario's [planner] algorithm)")  # fmt: skip
    _allow_outside_argument(p)
    p.set_defaults(handler="fitl.commands:cmd_plan")

    p = sub.add_parser("fly", help="fly a route in JSBSim and log the flight to MCAP")
    p.add_argument("scenario", help=scen_help)
    p.add_argument("--route", required=True, help=ROUTE_HELP)
    p.add_argument("--skip-unsupported", action="store_true", help=SKIP_HELP)
    p.add_argument(
        "-o", "--output", type=Path, help="flight log (default runs/NAME-TIME/flight.mcap)"
    )
    _condition_flags(p)
    add_live_flags(p)
    _allow_outside_argument(p)
    p.set_defaults(handler="fitl.commands:cmd_fly")

    p = sub.add_parser("check", help="check a flight log for violations")
    p.add_argument("flight", help="flight log: MCAP, or with --scenario a PX4 ULog, MAVLink"
                   " tlog or ArduPilot DataFlash log")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the check report as JSON")
    _log_source_arguments(p, scen_help)
    p.set_defaults(handler="fitl.commands:cmd_check")

    p = sub.add_parser("report", help="write a self-contained HTML report of a flight log")
    p.add_argument("flight", help="flight log (MCAP)")
    p.add_argument("-o", "--output", type=Path, help="HTML file (default: beside the log)")
    _log_source_arguments(p, scen_help)
    p.set_defaults(handler="fitl.commands:cmd_report")

    p = sub.add_parser(
        "convert", help="write a PX4 ULog, MAVLink tlog or ArduPilot DataFlash log as MCAP"
    )
    p.add_argument("flight", help="flight log: .ulg, .tlog or .bin (told apart by content)")
    p.add_argument("-o", "--output", type=Path, help="MCAP file (default: beside the log)")
    p.set_defaults(handler="fitl.realflight_cmd:cmd_convert")

    p = sub.add_parser("validate", help="load and check a scenario, print a summary")
    p.add_argument("scenario", help=scen_help)
    _allow_outside_argument(p)
    p.set_defaults(handler="fitl.commands:cmd_validate")

    p = sub.add_parser("scenarios", help="list the bundled scenarios")
    p.set_defaults(handler="fitl.commands:cmd_scenarios")

    p = sub.add_parser(
        "sweep",
        help="fly one route under every condition of [validation] (or the flags)",
        description="Fly one route under every condition of the scenario's [validation] table "
        "and check each flight. A flag replaces the table's field. Lists are comma-separated "
        "values or START:STOP[:STEP] ranges (stop included): --wind 0,5,10,15@0:315:45 is "
        "4 speeds x 8 directions. Rerun the same command (same -o) to resume.",
    )
    p.add_argument("scenario", nargs="?", help=scen_help + "; default: the bundled default")
    p.add_argument("--route", help="fly this route (any format `fitl fly` takes); default: plan")
    p.add_argument("--skip-unsupported", action="store_true", help=SKIP_HELP)
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        help="results folder (default runs/NAME-sweep-TIME/); the same one resumes",
    )
    p.add_argument(
        "--wind",
        type=parse_wind_grid,
        metavar="SPEEDS@DIRECTIONS",
        help="wind speeds (m/s) @ directions it blows from (deg), e.g. 0:15:5@0:315:45",
    )
    p.add_argument(
        "--turbulence",
        type=parse_turbulence_list,
        metavar="LIST",
        help="severities, e.g. none,light,moderate",
    )
    p.add_argument(
        "--seeds", "--seed", type=parse_seed_list, metavar="LIST", help="turbulence seeds, e.g. 0:9"
    )
    p.add_argument(
        "--aircraft",
        type=parse_name_list,
        metavar="LIST",
        help="JSBSim models to fly, e.g. c172x,J3Cub (default: the scenario's)",
    )
    p.add_argument(
        "--samples",
        type=parse_samples,
        metavar="N",
        help="N Monte Carlo draws of wind and seed over the --wind ranges (0: the grid)",
    )
    _engine_flags(p)
    p.add_argument(
        "--keep-all",
        action="store_true",
        help="keep every case's log and report (default: the failing cases')",
    )
    add_live_flags(p)
    _allow_outside_argument(p)
    p.set_defaults(handler="fitl.campaign_cli:cmd_sweep")

    p = sub.add_parser(
        "export",
        help="write a route for a ground station: QGroundControl .plan, QGC WPL 110, KML",
    )
    p.add_argument("route", help=ROUTE_HELP)
    p.add_argument("--scenario", required=True, help=scen_help)
    p.add_argument("--format", required=True, choices=EXPORT_FORMATS,
                   help="plan: QGroundControl plan with the geofence; wpl: QGC WPL 110"
                   " mission; kml: route and scenario layers; geojson: fitl's own")  # fmt: skip
    p.add_argument("-o", "--output", type=Path,
                   help="output file (default: beside ROUTE, named for the format)")  # fmt: skip
    p.add_argument("--firmware", choices=FIRMWARES,
                   help="the plan's firmwareType (default ardupilot)")  # fmt: skip
    p.add_argument("--skip-unsupported", action="store_true", help=SKIP_HELP)
    _allow_outside_argument(p)
    p.set_defaults(handler="fitl.exchange_cmd:cmd_export")
    return parser


def _log_source_arguments(p: argparse.ArgumentParser, scen_help: str) -> None:
    """``--scenario`` and ``--fix-topic``: check a log from another tool (positions only)."""
    p.add_argument("--scenario", help=scen_help + "; checked against instead of the log's"
                   " /scenario (needed when the log has none)")  # fmt: skip
    p.add_argument("--fix-topic", metavar="TOPIC", help="the foxglove.LocationFix topic to take"
                   " positions from (default: the only one, or /aircraft/fix)")  # fmt: skip
    _allow_outside_argument(p)


def _allow_outside_argument(p: argparse.ArgumentParser) -> None:
    """On every command that loads a scenario: a scenario is untrusted input by default."""
    p.add_argument("--allow-outside-paths", action="store_true",
                   help="let the scenario name files outside its own folder (GeoJSON files,"
                   " aircraft_dir); refused by default")  # fmt: skip


class _Stops:
    """SIGTERM and SIGHUP taken as Ctrl-C, remembering which came (for the exit code).

    A stop becomes the KeyboardInterrupt that Ctrl-C raises, so it ends a command the same
    way: the flight log finalized under its final name, no half-written output. It goes
    through the current SIGINT handler, so the log writer's guard still holds it until the
    record being written is whole.
    """

    SIGNALS = (signal.SIGTERM, signal.SIGHUP)

    def __init__(self) -> None:
        self.signum: int = signal.SIGINT
        self._previous: dict[int, object] = {}

    def __enter__(self) -> _Stops:
        if threading.current_thread() is threading.main_thread():
            for signum in self.SIGNALS:
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for signum, previous in self._previous.items():
            signal.signal(signum, previous)  # type: ignore[arg-type]

    def _handle(self, signum: int, frame: object) -> None:
        self.signum = signum
        handler = signal.getsignal(signal.SIGINT)
        if callable(handler) and handler is not signal.default_int_handler:
            handler(signal.SIGINT, frame)
        else:
            raise KeyboardInterrupt

    def message(self) -> str:
        if self.signum == signal.SIGINT:
            return "interrupted"
        return f"stopped by {signal.Signals(self.signum).name}"


def _engine_flags(p: argparse.ArgumentParser, lead: str = "") -> None:
    """Where a sweep's cases fly: ``sweep`` and ``run --repair``."""
    p.add_argument(
        "--workers",
        type=_positive_int,
        metavar="N",
        help=lead + "cases at a time (default: one per core; ray: the cluster's CPUs)",
    )
    p.add_argument(
        "--engine",
        choices=["local", "ray"],
        default="local",
        help=lead + "local processes (default) or Ray tasks (pip install 'fitl[ray]')",
    )
    p.add_argument("--address", metavar="ADDR", help=lead + "Ray cluster address (auto: the one"
                   " this machine is in; default: a local Ray)")  # fmt: skip


def _condition_flags(p: argparse.ArgumentParser) -> None:
    """One flight's conditions: ``run`` and ``fly`` (``sweep`` takes lists)."""
    p.add_argument("--aircraft", help="JSBSim aircraft model (default: the scenario's)")
    p.add_argument("--wind", type=parse_wind, help="SPEED@FROM_DEG, e.g. 10@270 (m/s, degrees)")
    p.add_argument("--turbulence", type=parse_turbulence,
                   help="none, light, moderate or severe (default: the scenario's)")  # fmt: skip
    p.add_argument("--seed", type=parse_seed, help="turbulence seed (default: the scenario's)")


def _positive_int(text: str) -> int:
    return parse_int(text, 1)


def main(argv: Sequence[str] | None = None) -> int:
    command = "fitl"
    with _Stops() as stops:
        try:
            parser = build_parser()
            args, extra = parser.parse_known_args(argv)
            if extra:  # said by the command that does not take them: `fitl check: ...`
                _command_parser(parser, args.command).error(
                    f"unrecognized arguments: {' '.join(extra)}"
                )
            command = f"fitl {args.command}"
            try:
                return _handler(args.handler)(args)
            except FitlError as e:  # every stage's root: bad input
                print(f"{command}: {e}", file=sys.stderr)
                return EXIT_BAD_INPUT
            except OSError as e:
                if e.filename is None and e.errno != errno.ENOSPC:
                    raise
                print(f"{command}: {_os_error_line(e)}", file=sys.stderr)
                return EXIT_BAD_INPUT
        except KeyboardInterrupt as e:  # its args, if any: what the command kept, one line
            detail = "; ".join(str(a) for a in e.args)
            print(f"{command}: {stops.message()}{'; ' if detail else ''}{detail}", file=sys.stderr)
            return exit_for_signal(stops.signum)
        except BrokenPipeError:  # `fitl check x.mcap | head`
            return EXIT_OK


def _command_parser(parser: argparse.ArgumentParser, command: str) -> argparse.ArgumentParser:
    """The parser of ``fitl COMMAND``."""
    for action in parser._actions:  # argparse keeps its subparsers only there
        if isinstance(action, argparse._SubParsersAction):
            return action.choices[command]  # type: ignore[no-any-return]
    return parser


def _os_error_line(e: OSError) -> str:
    """An output that cannot be written (disk full, permissions) is the user's to fix."""
    if e.errno == errno.ENOSPC:
        where = f" writing {e.filename}" if e.filename else ""
        return f"no space left on device{where}"
    return f"cannot write {e.filename}: {e.strerror}"


if __name__ == "__main__":
    sys.exit(main())
