"""The layout is the design: each stage imports only the stages before it, and only
`flightsim` imports jsbsim (`fitl`, the face users touch, is the last stage). Checked on the
source, so a stray import fails here, not in review."""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# scenarios (the world) and routes (the route) are the bottom; routes may read the world
STAGES = ["scenarios", "routes", "planner", "logs", "flightsim", "fitl"]


@functools.cache  # both tests read every source: parsed once
def _imported_top_levels(path: Path) -> frozenset[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return frozenset(names)


@pytest.mark.parametrize("stage", STAGES)
def test_a_stage_imports_only_earlier_stages(stage: str) -> None:
    later = set(STAGES[STAGES.index(stage) + 1 :])
    sources = sorted((ROOT / stage).rglob("*.py"))
    assert sources, f"{stage} has no source"
    offenders = {str(p.relative_to(ROOT)): sorted(_imported_top_levels(p) & later) for p in sources}
    assert {k: v for k, v in offenders.items() if v} == {}


@pytest.mark.parametrize("stage", ["scenarios", "routes", "planner", "logs", "fitl"])
def test_only_flightsim_imports_jsbsim(stage: str) -> None:
    users = [
        str(p.relative_to(ROOT))
        for p in sorted((ROOT / stage).rglob("*.py"))
        if "jsbsim" in _imported_top_levels(p)
    ]
    assert users == []


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _run_time_imports(path: Path) -> set[str]:
    """The modules ``path`` imports when it runs, deferred imports in functions included;
    ``if TYPE_CHECKING:`` blocks are not run."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            node.body = []
    here = _module_name(path).split(".")
    package = here if path.name == "__init__.py" else here[:-1]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = ".".join(package[: len(package) - node.level + 1]) if node.level else ""
            module = ".".join(p for p in (base, node.module or "") if p)
            out.add(module)
            out.update(f"{module}.{alias.name}" for alias in node.names)
    return out


@pytest.mark.slow
def test_no_module_imports_itself_round_a_circle() -> None:
    """A circle of imports (a imports b, b imports a, even deferred into a function) means
    neither can be read, tested or moved alone: each module's imports form no cycle."""
    sources = [p for stage in STAGES for p in sorted((ROOT / stage).rglob("*.py"))]
    modules = {_module_name(p): p for p in sources}
    # a module importing its own package (a lazy re-export) is not a circle of modules
    graph = {
        m: {
            d for d in _run_time_imports(p) if d in modules and d != m and not m.startswith(d + ".")
        }
        for m, p in modules.items()
    }
    state: dict[str, int] = {}  # 1: on the path being walked, 2: done
    cycles = []

    def walk(m: str, path: list[str]) -> None:
        state[m] = 1
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                cycles.append([*path[path.index(d) :], d])
            elif d not in state:
                walk(d, [*path, d])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            walk(m, [m])
    assert cycles == []
