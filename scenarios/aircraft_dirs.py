"""Where a scenario's JSBSim aircraft are found: those shipped with jsbsim (found without
importing it: only `flightsim` does) and a scenario's own ``aircraft_dir``."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from .aircraft_xml import AircraftFileError, aircraft_files
from .errors import ScenarioError
from .geometry_fields import inside_folder
from .limits import (
    MAX_AIRCRAFT_XML_BYTES,
    read_bounded,
)
from .model import (
    FieldError,
    Scenario,
)


def jsbsim_root_dir() -> Path | None:
    """The folder of the installed jsbsim package (its aircraft/ ships beside), without importing
    jsbsim (only `flightsim` does that)."""
    spec = importlib.util.find_spec("jsbsim")
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations)))


def available_aircraft(aircraft_dir: Path | None = None) -> list[str]:
    """Names of JSBSim aircraft: those shipped with jsbsim, plus those under ``aircraft_dir``."""
    roots = [d for d in (aircraft_dir, _shipped_aircraft_dir()) if d is not None]
    names = set()
    for root in roots:
        if root.is_dir():
            names.update(p.name for p in root.iterdir() if (p / f"{p.name}.xml").is_file())
    return sorted(names)


def _shipped_aircraft_dir() -> Path | None:
    root = jsbsim_root_dir()
    return root / "aircraft" if root else None


def resolve_aircraft_dir(scenario: Scenario, base_dir: Path | None) -> Path | None:
    """The scenario's ``aircraft_dir`` as a path (relative to the scenario file's folder)."""
    if scenario.aircraft.aircraft_dir is None:
        return None
    path = Path(scenario.aircraft.aircraft_dir)
    return path if path.is_absolute() or base_dir is None else base_dir / path


def check_aircraft_available(
    scenario: Scenario, base_dir: Path | None, label: str, allow_outside_paths: bool = False
) -> None:
    written = scenario.aircraft.aircraft_dir
    aircraft_dir = resolve_aircraft_dir(scenario, base_dir)
    if aircraft_dir is not None and written is not None:
        where = f"{label}: aircraft.aircraft_dir"
        if base_dir is not None:
            try:
                inside_folder(base_dir, written, allow_outside_paths, "aircraft_dir")
            except FieldError as e:
                raise ScenarioError(f"{where}: {e.reason}") from None
        if not aircraft_dir.is_dir():
            raise ScenarioError(f"{where}: folder not found: {written}")
        for model in dict.fromkeys((scenario.aircraft.model, *scenario.validation.aircraft)):
            xml = aircraft_dir / model / f"{model}.xml"
            if not xml.exists():  # a shipped model of that name, or unknown (below)
                continue
            try:
                if allow_outside_paths:
                    read_bounded(xml, f"{written}/{model}/{xml.name}", MAX_AIRCRAFT_XML_BYTES)
                else:
                    aircraft_files(xml, aircraft_dir, jsbsim_root_dir(), written)
            except (ScenarioError, AircraftFileError) as e:
                raise ScenarioError(f"{where}: {e}") from None
    names = available_aircraft(aircraft_dir)
    wanted = [("aircraft.model", scenario.aircraft.model)]
    wanted += [("validation.aircraft", model) for model in scenario.validation.aircraft]
    for field_path, model in wanted:
        if model not in names:
            shown = ", ".join(names) if names else "none (is jsbsim installed?)"
            raise ScenarioError(
                f"{label}: {field_path}: unknown JSBSim aircraft {model!r}; available: {shown}"
            )
