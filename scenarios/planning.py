"""What a scenario must meet to be planned: the planner's grid (``planner.cell_m`` over the
corridor's bounding box) fits in memory and resolves the corridor. Checked by what plans (the
commands ``plan``, ``run``, ``sweep`` without ``--route``, and the planner's raster itself),
never by loading a scenario: a route flown from a ground station needs no grid."""

from __future__ import annotations

from .errors import ScenarioError
from .limits import MAX_PLANNING_BYTES, format_bytes, planning_grid_bytes
from .model import Scenario


def planning_problem(s: Scenario) -> tuple[str, str] | None:
    """(the field, what is wrong) where ``s`` cannot be planned on its grid; None where it can."""
    infra = s.infrastructure
    cell_m = s.planner.cell_m
    min_x, min_y, max_x, max_y = infra.line.bounds
    pad_m = infra.dof_m + 2 * cell_m  # as planner/scenario_world.py rasterizes
    box_m2 = (max_x - min_x + 2 * pad_m) * (max_y - min_y + 2 * pad_m)
    need = planning_grid_bytes(box_m2, infra.corridor.area, cell_m)
    if not need <= MAX_PLANNING_BYTES:
        return (
            "planner.cell_m",
            f"{cell_m:g} m cells over this corridor (dof_m={infra.dof_m:g}) make a planning grid"
            f" of about {format_bytes(need)}, more than the {format_bytes(MAX_PLANNING_BYTES)}"
            " allowed; use larger cells or a narrower corridor",
        )
    band_m = infra.dof_m - infra.row_m
    if cell_m > band_m / 2:
        return (
            "planner.cell_m",
            f"{cell_m:g} m cells cannot resolve a corridor {band_m:g} m wide (dof_m - row_m);"
            f" use at most {band_m / 2:g} m",
        )
    return None


def check_plannable(s: Scenario, label: str) -> None:
    """ScenarioError ``LABEL: FIELD: what is wrong`` where ``s`` cannot be planned."""
    problem = planning_problem(s)
    if problem is not None:
        raise ScenarioError(f"{label}: {problem[0]}: {problem[1]}")
