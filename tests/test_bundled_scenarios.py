"""Every bundled scenario loads, describes itself, and has the features its header claims."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import Point

from scenarios import DEFAULT_SCENARIO, RadioModel, Scenario, bundled_scenarios, load_scenario
from scenarios.catalog import describe
from scenarios.coverage import centre_path, corridor_coverage, station_coverage

BUNDLED = bundled_scenarios()
# the airspeeds each bundled aircraft flies well with the autopilot
AIRSPEED_RANGE_MPS = {"c172x": (35.0, 50.0), "J3Cub": (25.0, 30.0)}


@pytest.fixture(scope="module", params=sorted(BUNDLED))
def bundled(request: pytest.FixtureRequest) -> tuple[Path, Scenario]:
    path = BUNDLED[request.param]
    return path, load_scenario(path)


def bends_deg(s: Scenario) -> np.ndarray:
    seg = np.diff(np.asarray(s.infrastructure.line.coords), axis=0)
    heading = np.degrees(np.arctan2(seg[:, 0], seg[:, 1]))
    return np.abs((np.diff(heading) + 180.0) % 360.0 - 180.0)


def mission_side_band(s: Scenario) -> shapely.Geometry:
    """The corridor on the start's side only, minus the no-fly zones."""
    infra = s.infrastructure
    sides = [infra.line.buffer(sign * infra.dof_m, single_sided=True) for sign in (1, -1)]
    band = next(b for b in sides if b.buffer(1.0).contains(Point(s.mission.start)))
    band = band.difference(infra.line.buffer(infra.row_m))
    for zone in s.no_fly:
        band = band.difference(zone.polygon)
    return band


def test_the_default_and_the_issue_scenarios_are_bundled() -> None:
    assert DEFAULT_SCENARIO == "powerline"
    assert {"powerline", "pipeline", "rail", "holes"} <= set(BUNDLED)


def test_loads_and_describes_itself(bundled: tuple[Path, Scenario]) -> None:
    path, s = bundled
    assert s.name == path.stem  # `fitl run NAME` finds the file named NAME
    assert s.description and "\n" not in s.description
    assert describe(path) == s.description
    header = path.read_text(encoding="utf-8").splitlines()[0]
    assert header.startswith(f"# {s.name}:")


def test_is_flyable_and_plannable(bundled: tuple[Path, Scenario]) -> None:
    _, s = bundled
    lo, hi = AIRSPEED_RANGE_MPS[s.aircraft.model]
    assert lo <= s.mission.airspeed_mps <= hi
    if s.radio.model is RadioModel.RMA_AV:
        assert 10 < s.mission.altitude_m <= 300
    assert 10_000 <= s.infrastructure.line.length <= 100_000  # tens of km
    assert bends_deg(s).max() <= 2 * s.aircraft.max_turn_deg
    # a lane from start to goal on the mission's side, clear of every no-fly zone
    band = mission_side_band(s)
    lanes = getattr(band, "geoms", [band])
    start, goal = Point(s.mission.start), Point(s.mission.goal)
    assert any(
        lane.buffer(1.0).contains(start) and lane.buffer(1.0).contains(goal) for lane in lanes
    )
    # every hole on the centre path passes the seed's per-hole storage check
    cov = corridor_coverage(s)
    assert all(h.within_d_zero for h in cov.holes)


def test_powerline_has_one_crossable_hole() -> None:
    s = load_scenario(BUNDLED["powerline"])
    cov = corridor_coverage(s)
    assert len(cov.holes) == 1
    assert 4000 < cov.holes[0].length_m < 5500
    assert cov.dropped_mb == 0
    assert len(bends_deg(s)) == 3 and bends_deg(s).max() > s.aircraft.max_turn_deg


def test_pipeline_reads_its_no_fly_zones_from_geojson() -> None:
    path = BUNDLED["pipeline"]
    assert 'file = "pipeline-zones.geojson"' in path.read_text(encoding="utf-8")
    s = load_scenario(path)
    names = {z.name for z in s.no_fly}
    # the MultiPolygon feature becomes one zone per part, named after its `name` property
    assert {
        "elk-island-buffer",
        "compressor-station-7",
        "wellsite-pads-0",
        "wellsite-pads-1",
    } <= names
    corridor = s.infrastructure.corridor
    assert sum(z.polygon.intersects(corridor) for z in s.no_fly) >= 3
    assert s.aircraft.model == "J3Cub" and s.radio.model is RadioModel.FREE_SPACE
    assert all(b.max_range_m is None for b in s.base_stations)  # the budget alone decides
    assert len(corridor_coverage(s).holes) >= 2


def test_rail_has_sector_antennas_one_facing_away() -> None:
    s = load_scenario(BUNDLED["rail"])
    assert s.radio.model is RadioModel.RMA_AV
    assert all(b.is_sector for b in s.base_stations)
    corridor = s.infrastructure.corridor
    away = [b for b in s.base_stations if not station_coverage(s, b).intersects(corridor)]
    assert [b.name for b in away] == ["ladhowal-nh44"]
    # the track-side mast covers up and down the line but leaves a hole beside itself
    mast = next(b for b in s.base_stations if b.name == "phagwara-jn-north")
    along = corridor_coverage(s)
    at_mast = centre_path(s).project(Point(mast.position))
    assert any(h.entry_m < at_mast < h.exit_m for h in along.holes)
    assert len(along.holes) >= 4


def test_holes_overflow_although_every_hole_is_shorter_than_d_zero() -> None:
    s = load_scenario(BUNDLED["holes"])
    cov = corridor_coverage(s)
    assert len(cov.holes) >= 5
    assert all(h.within_d_zero for h in cov.holes)
    gaps = [b.entry_m - a.exit_m for a, b in zip(cov.holes, cov.holes[1:], strict=False)]
    assert min(gaps) < 1000.0  # two holes with a short covered gap between them
    assert cov.dropped_mb > 0  # ... which the per-hole bound misses
