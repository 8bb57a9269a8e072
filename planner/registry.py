"""One registry of route planners and the one call that runs them on a scenario."""

from __future__ import annotations

import time
from dataclasses import dataclass
from enum import Enum
from typing import Protocol

import numpy as np
import shapely
from numpy.typing import NDArray

from scenarios.model import Algorithm, Scenario

from . import astar, bruteforce, constrained_theta, theta
from ._search_common import move_budget
from .local import LocalConstraints
from .scenario_world import flight_margin_m, scenario_constraints, scenario_world
from .world import XY, Constraints, RasterWorld, SearchOutcome


class Search(Protocol):
    def __call__(
        self,
        world: RasterWorld,
        start_m: XY,
        goal_m: XY,
        constraints: Constraints,
        *,
        max_moves: int | None = None,
    ) -> SearchOutcome: ...


# Algorithm -> search(world, start_m, goal_m, constraints). astar and theta ignore the turn,
# leg and storage constraints (they are the seed's unconstrained baselines).
ALGORITHMS: dict[Algorithm, Search] = {
    Algorithm.ASTAR: astar.search,
    Algorithm.THETA: theta.search,
    Algorithm.CONSTRAINED_THETA: constrained_theta.search,
    Algorithm.BRUTEFORCE: bruteforce.search,
}


class PlanStatus(Enum):
    """How a plan ended. Only INFEASIBLE is a proof that no route exists."""

    FOUND = "found"
    # proved: the start or the goal is enclosed, or no free connection joins them
    INFEASIBLE = "infeasible"
    # the searches closed what they search (the lattice, the off-lattice headings and legs)
    # without a route: routes off them are not ruled out
    NOT_FOUND = "not_found"
    GAVE_UP = "gave_up"  # the move budget ran out: no route found, none ruled out


@dataclass(frozen=True)
class PlanResult:
    """A planned route (local metres, start first, goal last) or why there is none."""

    status: PlanStatus
    waypoints_m: NDArray[np.float64]
    length_m: float
    expansions: int
    iterations: int
    plan_time_s: float
    algorithm: Algorithm
    reason: str = ""
    backtracks: int = 0
    # the route's exact distance to the nearest no-fly zone (None: no zone), metres
    clearance_m: float | None = None
    # the search work the plan spent, every search of it, and its budget (moves: successors
    # examined; _search_common.move_budget); GAVE_UP when spent reaches the budget
    moves: int = 0
    budget_moves: int = 0
    # the route (or the last attempt) came from the off-lattice fallback of constrained-theta
    off_lattice: bool = False

    @property
    def headline(self) -> str:
        """How a plan without a route ended, for a message before its ``reason``: "no
        feasible route" only where that is proved (INFEASIBLE), else "no route found"."""
        what = "no feasible route" if self.status is PlanStatus.INFEASIBLE else "no route found"
        return f"{what} ({self.algorithm.value})"

    @property
    def found(self) -> bool:
        return self.status is PlanStatus.FOUND


def achieved_clearance_m(scenario: Scenario, waypoints_m: NDArray[np.float64]) -> float | None:
    """The route's exact distance to the nearest no-fly zone; None when there is none."""
    if not scenario.no_fly or len(waypoints_m) < 2:
        return None
    route = shapely.LineString(waypoints_m)
    return min(float(route.distance(z.polygon)) for z in scenario.no_fly)


def plan(
    scenario: Scenario, algorithm: Algorithm | None = None, local: LocalConstraints | None = None
) -> PlanResult:
    """Plan ``scenario`` with ``algorithm`` (default: the scenario's ``planner.algorithm``),
    under the bounds ``local`` adds along stretches of the line (:mod:`planner.local`; kept
    in both worlds below).

    First with a flight margin inside the corridor edges and ``planner.clearance_m`` from the
    no-fly zones; if that fails, with neither (the whole band, touching forbidden only). Both
    searches together spend at most the move budget of the first world
    (``_search_common.move_budget``); when it runs out the plan gives up (GAVE_UP).
    """
    algo = algorithm or scenario.planner.algorithm
    t0 = time.perf_counter()
    search = ALGORITHMS[algo]
    local = local or LocalConstraints()
    constraints = scenario_constraints(scenario)  # the local limits are the worlds'
    args = (scenario.mission.start, scenario.mission.goal, constraints)
    world = scenario_world(scenario, flight_margin_m(scenario), scenario.planner.clearance_m, local)
    budget = move_budget(world)
    out = search(world, *args, max_moves=budget)
    moves = out.moves
    if not out.found and not out.gave_up:
        out = search(scenario_world(scenario, local=local), *args, max_moves=budget - moves)
        moves += out.moves
    elapsed = time.perf_counter() - t0
    if not out.found:
        return PlanResult(
            status=_status(out),
            waypoints_m=np.empty((0, 2)),
            length_m=0.0,
            expansions=out.expansions,
            iterations=out.iterations,
            plan_time_s=elapsed,
            algorithm=algo,
            reason=out.reason,
            backtracks=out.backtracks,
            moves=moves,
            budget_moves=budget,
            off_lattice=out.off_lattice,
        )
    return PlanResult(
        status=PlanStatus.FOUND,
        waypoints_m=out.waypoints_m,
        length_m=out.length_m,
        expansions=out.expansions,
        iterations=out.iterations,
        plan_time_s=elapsed,
        algorithm=algo,
        backtracks=out.backtracks,
        clearance_m=achieved_clearance_m(scenario, out.waypoints_m),
        moves=moves,
        budget_moves=budget,
        off_lattice=out.off_lattice,
    )


def _status(out: SearchOutcome) -> PlanStatus:
    """A search outcome without a route, as a plan's status."""
    if out.gave_up:
        return PlanStatus.GAVE_UP
    return PlanStatus.INFEASIBLE if out.proved else PlanStatus.NOT_FOUND
