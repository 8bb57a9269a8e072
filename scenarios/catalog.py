"""The scenarios bundled with fitl (package data), found by name."""

from __future__ import annotations

import tomllib
from importlib.resources import as_file, files
from pathlib import Path

from .errors import ScenarioError

DEFAULT_SCENARIO = "powerline"


def _data_dir() -> Path:
    # the package is installed from a tree (pip -e or a wheel), so its data is a real folder
    with as_file(files("scenarios") / "data") as path:
        return Path(path)


def bundled_scenarios() -> dict[str, Path]:
    """name -> path of every bundled scenario, sorted by name."""
    return {p.stem: p for p in sorted(_data_dir().glob("*.toml"))}


def describe(path: Path) -> str:
    """The one-line ``description`` of a scenario file ("" if it has none or cannot be read)."""
    try:
        value = tomllib.loads(path.read_text(encoding="utf-8")).get("description", "")
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return ""
    return value if isinstance(value, str) else ""


def resolve_scenario(name_or_path: str | Path | None) -> Path:
    """A scenario argument (path, bundled name, or None for the default) -> the file's path."""
    if name_or_path is None:
        name_or_path = DEFAULT_SCENARIO
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists() or len(path.parts) > 1:
        return path
    bundled = bundled_scenarios()
    if str(name_or_path) in bundled:
        return bundled[str(name_or_path)]
    raise ScenarioError(
        f"{name_or_path}: no such file and no bundled scenario of that name "
        f"(bundled: {', '.join(bundled)})"
    )
