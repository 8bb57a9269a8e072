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
