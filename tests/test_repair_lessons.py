"""Each kind of lesson fires in a real repair: real sweeps of real JSBSim flights whose first
planned route fails with that kind, then a route that flies every case clean.

(A flown loss of control is not among them: with the bundled aircraft, every route the
envelope check lets fly that we tried flew without one; the check refuses first, and its
refusal of the route's turns is the lesson tested here. tests/test_repair_learn.py has the
loss-of-control lesson from a check report.)
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

import fitl
from planner import HoleStretch, read_route, verify_route
from planner.scenario_world import scenario_constraints
from scenarios import load_scenario

EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "repair"


def _repair(name: str, out: Path) -> tuple[fitl.RepairResult, list[dict[str, str]]]:
    """The repair of ``examples/repair/NAME.toml`` (at most 4 rounds), and its rounds.csv."""
    result = fitl.repair(EXAMPLES / f"{name}.toml", out_dir=out, rounds=4, workers=2)
    with (out / "rounds.csv").open(encoding="utf-8") as f:
        rounds = list(csv.DictReader(f))
    sc = load_scenario(EXAMPLES / f"{name}.toml")  # the route kept keeps the scenario's rules
    assert verify_route(sc, read_route(out / "route.geojson", sc)[:, :2]) == []
    assert len(rounds) == len(result.rounds)
    return result, rounds


@pytest.mark.slow  # two rounds of two 2 km flights
def test_a_no_fly_incursion_is_repaired_by_a_clearance_of_that_zone(tmp_path) -> None:
    result, rounds = _repair("nofly-corner", tmp_path)
    assert result.ok, result
    assert int(rounds[0]["failed_no_fly"]) >= 1 and rounds[-1]["failed"] == "0"
    assert "m from substation" in rounds[0]["constraints"]
    (clearance,) = {c.zone for c in result.best.constraints.clearances}
    assert clearance == "substation"
    planned_m = load_scenario(EXAMPLES / "nofly-corner.toml").planner.clearance_m
    # the depth flown inside, beyond what the first route kept
    assert result.best.constraints.clearance_m("substation") > planned_m
    assert not (result.best.constraints.margins or result.best.constraints.turn_limits)


@pytest.mark.slow  # two rounds of a calm and a headwind flight of 2 km at 30 m/s
def test_a_storage_overflow_is_repaired_by_a_shorter_stretch_in_that_hole(tmp_path) -> None:
    result, rounds = _repair("hole-headwind", tmp_path)
    assert result.ok, result
    assert int(rounds[0]["failed_storage_overflow"]) >= 1 and rounds[-1]["failed"] == "0"
    assert "hole stretch <=" in rounds[0]["constraints"]
    stretches = result.best.constraints.hole_stretches
    assert stretches and all(isinstance(h, HoleStretch) for h in stretches)
    sc = load_scenario(EXAMPLES / "hole-headwind.toml")
    for h in stretches:  # shorter than the planner's own bound, at the hole (x 700-1300)
        assert h.max_run_m < scenario_constraints(sc).max_hole_run_m
        assert 300.0 < h.from_m < 1300.0 and 700.0 < h.to_m < 1700.0
    # the hole's only headwind case failed; in calm air the first route flew clean
    first = result.rounds[0].rows.set_index("case")["verdict"]
    assert first["wind=0@90,seed=0"] == "pass" and first["wind=10@90,seed=0"] == "fail"


@pytest.mark.slow  # an envelope check refused, then one 2 km flight of the Short_S23
def test_the_envelope_refusing_the_turns_is_repaired_by_a_smaller_turn_limit(tmp_path) -> None:
    result, rounds = _repair("flying-boat", tmp_path)
    assert result.ok, result
    # round 1: not flown, the check refused the aircraft for the route's 30-degree turns
    assert (rounds[0]["failed"], rounds[0]["failed_other"], rounds[0]["max_turn_deg"]) == (
        "1", "1", "30"
    )  # fmt: skip
    assert "on the whole route" in rounds[0]["constraints"]
    assert float(rounds[1]["max_turn_deg"]) < 30.0 and rounds[1]["failed"] == "0"
    results = tmp_path / "rounds" / "01" / "results.csv"
    assert "the route's 30-degree turns" in results.read_text(encoding="utf-8")
