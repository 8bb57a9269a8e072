"""The public Python API (``import fitl``): what the command line does, as functions.

``load_scenario`` -> ``plan`` -> ``fly`` -> ``check`` -> ``report`` (and ``sweep``, from
:mod:`fitl.campaign`), each the library call behind one ``fitl`` command, with the same checks
and the same one-line :class:`fitl.FitlError` for bad input. Expected outcomes are results,
never exceptions: no route is a :class:`planner.PlanResult` whose ``found`` is False,
violations are a :class:`CheckResult` whose ``ok`` is False.

The stages are imported inside the functions that use them, so ``import fitl`` and ``fitl
check`` stay cheap (tests/test_startup.py).
"""

from __future__ import annotations

import dataclasses
import os
import sys
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .arguments import (
    as_callable,
    as_enum,
    as_int,
    as_output_file,
    as_path,
    as_str,
    as_wind,
)
from .errors import UsageError

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from flightsim.loop import FlightOutcome
    from logs.violations import CheckReport, Violation
    from planner.registry import PlanResult
    from scenarios.model import Algorithm, Scenario, Turbulence

PathLike = str | os.PathLike[str]
SCENARIO_EXPECTED = "a Scenario, a scenario file or the name of a bundled scenario"


class Metrics(Mapping[str, "float | None"]):
    """A check's metrics (SPEC.md "Check report"), by name or as attributes:
    ``metrics["max_crosstrack_m"] == metrics.max_crosstrack_m``. ``None``: not measurable
    (e.g. no sample in the log). Read only."""

    __slots__ = ("_values",)

    def __init__(self, values: Mapping[str, float | None]) -> None:
        object.__setattr__(self, "_values", dict(values))

    def __getitem__(self, name: str) -> float | None:
        return self._values[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def __getattr__(self, name: str) -> float | None:
        try:
            return self._values[name]
        except KeyError:
            known = ", ".join(self._values) or "none"
            raise AttributeError(f"no metric {name!r}; the metrics are: {known}") from None

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError("metrics are read only")

    def __repr__(self) -> str:
        return f"Metrics({self._values!r})"


@dataclass(frozen=True)
class CheckResult:
    """The verdict on one flight log: ``ok`` iff no violation (SPEC.md "Check report").

    ``report`` is the checker's own :class:`logs.CheckReport` (``to_dict()`` gives the JSON
    of ``fitl check --json``); ``violations`` and ``metrics`` are its contents.
    """

    log_path: Path
    report: CheckReport

    @property
    def ok(self) -> bool:
        return self.report.ok

    @property
    def violations(self) -> tuple[Violation, ...]:
        return self.report.violations

    @property
    def metrics(self) -> Metrics:
        return Metrics(self.report.metrics)

    def summary(self) -> str:
        """What ``fitl check`` prints: the verdict, one line per violation (kind, time span,
        worst against the limit, where), then the metrics."""
        return "\n".join(self.report.summary_lines())


@dataclass(frozen=True)
class FlightResult:
    """One flight and the check of its log: ``ok``, ``violations``, ``metrics`` and
    ``log_path`` as :class:`CheckResult`'s; ``outcome`` says how the flight ended
    (``outcome.end``: goal reached, loss of control, time limit)."""

    outcome: FlightOutcome
    check: CheckResult

    @property
    def log_path(self) -> Path:
        return self.check.log_path

    @property
    def ok(self) -> bool:
        return self.check.ok

    @property
    def violations(self) -> tuple[Violation, ...]:
        return self.check.violations

    @property
    def metrics(self) -> Metrics:
        return self.check.metrics

    def summary(self) -> str:
        return self.check.summary()

    def __repr__(self) -> str:  # what a failing ``assert flight.ok`` shows
        kinds = ", ".join(
            f"{v.kind.value} {v.t_start_s:.1f}-{v.t_end_s:.1f} s" for v in self.violations
        )
        return (
            f"FlightResult(ok={self.ok}, end={self.outcome.end.value},"
            f" violations=[{kinds}], log_path={str(self.log_path)!r})"
        )


# -- the functions -------------------------------------------------------------------------------


def load_scenario(scenario: PathLike) -> Scenario:
    """A scenario file, or the name of a bundled scenario (``fitl scenarios``), loaded and
    validated. Its ``aircraft.aircraft_dir``, if relative, is made absolute against the file's
    folder, so the returned value flies the same from any working directory.

    Raises :class:`fitl.ScenarioError` (``FILE: FIELD: what is wrong``) on bad input.
    """
    from scenarios import load_scenario as load
    from scenarios import resolve_scenario

    path = resolve_scenario(as_path(scenario, "scenario", SCENARIO_EXPECTED))
    loaded = load(path)
    aircraft_dir = loaded.aircraft.aircraft_dir
    if aircraft_dir is None or Path(aircraft_dir).is_absolute():
        return loaded
    absolute = str((path.parent / aircraft_dir).resolve())
    return dataclasses.replace(
        loaded, aircraft=dataclasses.replace(loaded.aircraft, aircraft_dir=absolute)
    )


def as_scenario(scenario: Scenario | PathLike) -> Scenario:
    """What every public function taking a scenario takes: a :class:`Scenario`, a scenario
    file or a bundled scenario's name (:func:`load_scenario`)."""
    from scenarios.model import Scenario

    return scenario if isinstance(scenario, Scenario) else load_scenario(scenario)


def refuse_input_outputs(
    outputs: list[Path], name: str, scenario: object = None, **files: object
) -> None:
    """As the commands refuse it (:func:`fitl.outputs.refuse_inputs`): an output (argument
    ``name``) that is a file the call reads: ``scenario``'s, if given as a file or a bundled
    name (its TOML and the files it names), and each of ``files`` given as a path."""
    from scenarios import resolve_scenario
    from scenarios.loader import scenario_inputs

    from .outputs import refuse_inputs

    inputs: dict[str, Path] = {}
    if isinstance(scenario, str | os.PathLike):
        inputs.update(scenario_inputs(resolve_scenario(scenario)))
    for what, value in files.items():
        if isinstance(value, str | os.PathLike):
            inputs[what.replace("_", " ")] = Path(value)
    refuse_inputs(outputs, inputs, name)


def plan(
    scenario: Scenario | PathLike,
    algorithm: Algorithm | str | None = None,
    out: PathLike | None = None,
) -> PlanResult:
    """Plan a route (default algorithm: the scenario's ``[planner] algorithm``).

    Returns the planner's :class:`fitl.PlanResult`: ``found`` (else ``status`` says whether
    no route is proved, INFEASIBLE, or just none found, and ``reason`` what was searched and
    which constraint binds), ``waypoints_m`` (local metres, start first), ``length_m``.
    A found route is verified against every constraint of SPEC.md; with ``out`` it is also
    written there as route GeoJSON (what ``fitl plan -o`` writes). Bad input raises
    :class:`fitl.FitlError`; a route that breaks the constraints (a planner bug) raises
    :class:`fitl.PlannerError` rather than being returned.
    """
    from planner import PlannerError, route_to_geojson
    from planner import plan as plan_route
    from routes import verify_route
    from scenarios.model import Algorithm

    sc = as_scenario(scenario)
    if algorithm is not None:
        algorithm = as_enum(algorithm, Algorithm, "algorithm")
    if out is not None:
        out = as_output_file(out, "out")
        refuse_input_outputs([out], "out", scenario)
    result = plan_route(sc, algorithm)
    if result.found:
        problems = verify_route(sc, result.waypoints_m)
        if problems:
            raise PlannerError(
                f"{sc.name}: {result.algorithm.value} returned a route that breaks the"
                f" constraints: {problems[0].message}"
            )
        if out is not None:
            from .outputs import write_json

            write_json(Path(out), route_to_geojson(sc, result))
    return result


def route_waypoints(
    scenario: Scenario, route: PlanResult | NDArray[np.float64] | PathLike, label: str = "route"
) -> NDArray[np.float64]:
    """``route`` (a found :class:`PlanResult`, an (n x 2) or (n x 3) array of local metres,
    or a route file ``fitl fly --route`` takes) as waypoints that start at the scenario's
    start and end at its goal (SPEC.md); :class:`fitl.FitlError` otherwise."""
    import numpy as np

    from routes import read_route

    # a PlanResult is made by the planner: where it is not loaded, no route is one (a flight
    # of a given route does not load the planner to find out)
    planned = sys.modules.get("planner.registry")
    if planned is not None and isinstance(route, planned.PlanResult):
        if not route.found:
            raise UsageError(f"{label}: the plan found no route ({route.reason})")
        waypoints = np.asarray(route.waypoints_m, dtype=float)
    elif isinstance(route, str | os.PathLike):
        label = str(route)
        waypoints = read_route(Path(route), scenario)
    else:
        expected = f"{label}: expected an (n x 2) or (n x 3) array of waypoints in metres"
        try:
            waypoints = np.asarray(route, dtype=float)
        except (TypeError, ValueError):
            raise UsageError(f"{expected}, got {type(route).__name__}") from None
        if waypoints.ndim != 2 or waypoints.shape[0] < 2 or waypoints.shape[1] not in (2, 3):
            raise UsageError(f"{expected}, got shape {waypoints.shape}")
        if not np.isfinite(waypoints).all():
            raise UsageError(f"{label}: every waypoint coordinate must be finite")
    check_route_endpoints(scenario, waypoints, label)
    return waypoints


def check_route_endpoints(scenario: Scenario, waypoints: NDArray[np.float64], label: str) -> None:
    """A route flown for a scenario starts at its start and ends at its goal (SPEC.md)."""
    import numpy as np

    tolerance_m = max(scenario.planner.cell_m, 10.0)
    for which, index in (("start", 0), ("goal", -1)):
        gap_m = float(
            np.hypot(*np.subtract(waypoints[index][:2], getattr(scenario.mission, which)))
        )
        if gap_m > tolerance_m:
            end = "starts" if index == 0 else "ends"
            raise UsageError(
                f"{label}: the route {end} {gap_m:,.0f} m from the scenario's {which}"
                f" (tolerance {tolerance_m:g} m): is it a route for {scenario.name!r}?"
            )


def check_aircraft(model: str, aircraft_dir: PathLike | None, flag: str = "aircraft") -> None:
    """``model`` is a JSBSim aircraft fitl can load (shipped with jsbsim or in
    ``aircraft_dir``); :class:`fitl.FitlError` naming the available ones otherwise."""
    from scenarios.aircraft_dirs import available_aircraft

    names = available_aircraft(Path(aircraft_dir) if aircraft_dir else None)
    if model not in names:
        raise UsageError(
            f"{flag}: unknown JSBSim aircraft {model!r}; available: {', '.join(names)}"
        )


def _turbulence(scenario: Scenario, turbulence: Turbulence | str | None) -> Scenario:
    from scenarios.model import Turbulence

    from .condition_flags import with_turbulence

    if turbulence is None:
        return scenario
    return with_turbulence(scenario, as_enum(turbulence, Turbulence, "turbulence"))


def fly(
    scenario: Scenario | PathLike,
    route: PlanResult | NDArray[np.float64] | PathLike,
    out: PathLike,
    *,
    aircraft: str | None = None,
    wind: str | tuple[float, float] | None = None,
    turbulence: Turbulence | str | None = None,
    seed: int | None = None,
    progress: Callable[[float], Any] | None = None,
) -> FlightResult:
    """Fly ``route`` in JSBSim, log the flight to ``out`` (MCAP) and check the log.

    ``route``: a found :class:`fitl.PlanResult`, waypoints in local metres ((n x 2) or
    (n x 3) with altitudes), or a route file (what ``fitl fly --route`` takes). Overrides of
    the scenario's conditions: ``aircraft`` (a JSBSim model), ``wind`` (``"SPEED@FROM_DEG"``
    such as ``"12@90"``, or ``(speed_mps, from_deg)``; compass direction the wind blows
    from), ``turbulence`` (``"none" | "light" | "moderate" | "severe"``) and its ``seed``.
    ``progress(fraction)`` is called a few times a second. Loss of control and violations
    are in the result; bad input raises :class:`fitl.FitlError` before anything is flown.
    """
    from flightsim.loop import fly as fly_route
    from scenarios.options import MAX_SEED

    # every argument is checked before JSBSim loads
    wind_override = None if wind is None else as_wind(wind)
    if seed is not None:
        seed = as_int(seed, "seed", 0, MAX_SEED)
    if progress is not None:
        progress = as_callable(progress, "progress")
    out = as_output_file(out, "out")
    sc = _turbulence(as_scenario(scenario), turbulence)
    refuse_input_outputs([out], "out", scenario, route=route)
    if aircraft is not None:
        check_aircraft(as_str(aircraft, "aircraft"), sc.aircraft.aircraft_dir)
    waypoints = route_waypoints(sc, route)
    aircraft_dir = sc.aircraft.aircraft_dir
    outcome = fly_route(
        sc,
        waypoints,
        out,
        aircraft_model=aircraft,
        wind=wind_override,
        seed=seed,
        progress=progress,
        aircraft_dir=Path(aircraft_dir) if aircraft_dir else None,
    )
    return FlightResult(outcome, check(out))


def _flight_log(
    path: Path, scenario: Scenario | PathLike | None, fix_topic: str | None, display: bool
) -> Any:
    """The :class:`logs.FlightLog` that ``fitl check``/``report`` of ``path`` checks, with
    ``--scenario`` and ``--fix-topic`` as given (a real flight's log needs the scenario)."""
    from logs import load_flight, read_log
    from logs.logformat import LogFormat, sniff_format
    from logs.realflight import load_real_flight

    sc = None if scenario is None else as_scenario(scenario)
    found = sniff_format(path)
    if found not in (None, LogFormat.MCAP):  # a ULog, tlog or DataFlash log
        if fix_topic is not None:
            raise UsageError(f"{path}: fix_topic is for MCAP logs; this is {found.value}")
        if sc is None:
            raise UsageError(
                f"{path}: a {found.value} file has no scenario: give the one to check it"
                " against (scenario=)"
            )
        return load_real_flight(path, sc, display=display).log
    if sc is None and fix_topic is None:
        return read_log(path)
    return load_flight(path, sc, fix_topic=fix_topic, display=display).log


def check(
    log: PathLike, scenario: Scenario | PathLike | None = None, *, fix_topic: str | None = None
) -> CheckResult:
    """Check a flight log (SPEC.md "Check report"): what ``fitl check`` does. ``scenario``
    (a :class:`Scenario`, a scenario file or a bundled name), as ``--scenario``: the one to
    check a log of another tool against (an MCAP of positions, a ULog, tlog or DataFlash log,
    which carry none), or to check a fitl log against instead of its own; ``fix_topic``, as
    ``--fix-topic``: the MCAP topic of the positions. Raises :class:`fitl.LogError` if the
    log cannot be read or checked, :class:`fitl.UsageError` for a real flight's log without
    ``scenario``."""
    from logs import check_log

    path = as_path(log, "log")
    return CheckResult(path, check_log(_flight_log(path, scenario, fix_topic, display=False)))


def report(
    log: PathLike,
    out: PathLike | None = None,
    scenario: Scenario | PathLike | None = None,
    *,
    fix_topic: str | None = None,
) -> Path:
    """Write the self-contained HTML report of a flight log (default: beside it, ``.html``);
    returns its path. ``scenario`` and ``fix_topic`` as :func:`check`'s. Raises
    :class:`fitl.LogError` if the log is not readable."""
    from logs import check_log, write_report_html
    from logs.realflight import with_display_values

    path = as_path(log, "log")
    html = as_output_file(out, "out") if out is not None else path.with_suffix(".html")
    refuse_input_outputs([html], "out", scenario, flight_log=path)
    flight_log = _flight_log(path, scenario, fix_topic, display=True)
    write_report_html(with_display_values(flight_log), check_log(flight_log), html)
    return html
