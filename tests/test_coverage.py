"""Coverage holes at the mission altitude: mask, polygons, and the corridor's centre path."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
import shapely

from scenarios import Scenario, parse_scenario
from scenarios.coverage import centre_path, corridor_coverage, hole_mask, hole_polygons
from scenarios.link import link_at

ROW_M, DOF_M = 60.0, 300.0
CENTRE_OFFSET_M = (ROW_M + DOF_M) / 2


def straight_scenario(
    stations: list[dict[str, Any]],
    radio: dict[str, Any] | None = None,
    length_m: float = 30000.0,
    side: float = 1.0,
) -> Scenario:
    """A straight line along x; the mission flies on the ``side`` (+1 north, -1 south)."""
    y = side * 150.0
    return parse_scenario(
        {
            "name": "coverage-test",
            "crs": "local",
            "origin": [10.0, 50.0],
            "infrastructure": {"line": [[0, 0], [length_m, 0]], "row_m": ROW_M, "dof_m": DOF_M},
            "mission": {"start": [0, y], "goal": [length_m, y], "airspeed_mps": 40},
            "aircraft": {"model": "c172x"},
            "base_station": stations,
            "radio": radio or {},
            "storage": {"capacity_mb": 300, "video_mbps": 8},
        }
    )


def hard_disc(name: str, x: float, range_m: float) -> dict[str, Any]:
    # 15 dBi within a few km saturates the link, so the hard range alone shapes the cover
    return {"name": name, "position": [x, 0], "gain_dbi": 15, "max_range_m": range_m}


def half_chord(range_m: float) -> float:
    return math.sqrt(range_m**2 - CENTRE_OFFSET_M**2)


def test_hole_mask_is_rate_below_video() -> None:
    s = straight_scenario([{"name": "a", "position": [5000, 0]}])
    x = np.linspace(0, 30000, 301)
    y = np.full_like(x, 180.0)
    rate = link_at(s, x, y, s.mission.altitude_m).rate_mbps
    mask = hole_mask(s, x, y)
    assert mask.any() and not mask.all()
    assert np.array_equal(mask, rate < s.storage.video_mbps)


def test_polygons_agree_with_the_mask() -> None:
    # budget-limited omni, a sector looking east, and a hard range: all three cover shapes
    s = straight_scenario(
        [
            {"name": "omni", "position": [3000, 400], "gain_dbi": 3},
            {"name": "sector", "position": [12000, -500], "azimuth_deg": 80, "beamwidth_deg": 40},
            hard_disc("disc", 24000, 2500),
        ]
    )
    holes = hole_polygons(s)
    corridor = s.infrastructure.corridor
    x, y = np.meshgrid(np.arange(-300, 30300, 25.0), np.arange(-300, 300, 25.0))
    in_corridor = shapely.contains_xy(corridor, x, y)
    points = shapely.points(x, y)
    # compare away from the edges, where the polygonal circles may differ by a metre
    clear = (shapely.distance(holes.boundary, points) > 2.0) & in_corridor
    in_polygon = shapely.contains_xy(holes, x, y)
    mask = hole_mask(s, x, y)
    assert clear.sum() > 10000
    assert np.array_equal(in_polygon[clear], mask[clear])
    assert 0 < holes.area < corridor.area
    assert holes.within(corridor.buffer(1e-6))


def test_a_far_sectors_polygon_is_turned_to_true_north_like_the_mask() -> None:
    # 45 km east of the origin the grid is ~0.48 degree off true north; the sector's edge
    # crosses the corridor ~29 km away, so an unturned wedge would be off by ~240 m
    far = {"name": "far", "position": [45000, -2000], "azimuth_deg": 276, "beamwidth_deg": 4}
    s = straight_scenario([{**far, "gain_dbi": 25}], radio={"tx_power_dbm": 30})
    holes = hole_polygons(s)
    x, y = np.meshgrid(np.arange(-300, 30300, 25.0), np.arange(-300, 300, 25.0))
    clear = shapely.distance(holes.boundary, shapely.points(x, y)) > 2.0
    clear &= shapely.contains_xy(s.infrastructure.corridor, x, y)
    assert 0.2 < holes.area / s.infrastructure.corridor.area < 0.8  # the edge is inside
    assert np.array_equal(shapely.contains_xy(holes, x, y)[clear], hole_mask(s, x, y)[clear])


def test_sector_covers_nothing_behind_it() -> None:
    s = straight_scenario([{"name": "s", "position": [15000, 0], "azimuth_deg": 90,
                            "beamwidth_deg": 60, "gain_dbi": 15}])  # fmt: skip
    assert hole_mask(s, np.array([14000.0, 16000.0]), np.array([180.0, 180.0])).tolist() == [
        True,
        False,
    ]


def test_no_station_means_the_whole_corridor_is_a_hole() -> None:
    s = straight_scenario([])
    cov = corridor_coverage(s)
    assert cov.covered_fraction == pytest.approx(0.0, abs=1e-9)
    assert len(cov.holes) == 1
    assert cov.holes[0].entry_m == 0.0
    assert cov.holes[0].length_m == pytest.approx(cov.centre_length_m)
    assert not cov.holes[0].within_d_zero  # 30 km > d_zero = 12 km
    assert cov.dropped_mb > 0


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_centre_path_is_on_the_mission_side(side: float) -> None:
    s = straight_scenario([], side=side)
    path = centre_path(s)
    ys = np.asarray(path.coords)[:, 1]
    assert np.allclose(ys, side * CENTRE_OFFSET_M)
    assert path.length == pytest.approx(30000.0)
    assert path.coords[0][0] == pytest.approx(0.0)  # oriented start to goal


def test_hole_crossing_matches_the_geometry() -> None:
    s = straight_scenario([hard_disc("west", 0, 4000), hard_disc("east", 30000, 4000)])
    cov = corridor_coverage(s)
    (hole,) = cov.holes
    assert hole.entry_m == pytest.approx(half_chord(4000), abs=1.0)
    assert hole.exit_m == pytest.approx(30000 - half_chord(4000), abs=1.0)
    assert hole.length_m > s.d_zero_m and not hole.within_d_zero
    lines = cov.summary_lines()
    assert any("hole 1" in line and "> d_zero" in line for line in lines)


def test_two_short_holes_with_a_short_gap_overflow_though_each_passes_d_zero() -> None:
    # d_zero = 300 MB * 8 / 8 Mbit/s * 40 m/s = 12 km; two 9 km holes with ~0.5 km of cover
    # between them: the seed's per-hole bound passes, the buffer overflows.
    gap_range_m = 300.0
    s = straight_scenario(
        [
            hard_disc("a", 0, 3000),
            hard_disc("gap", 12250, gap_range_m),
            hard_disc("b", 24500, 3000),
        ],
        length_m=26000.0,
    )
    cov = corridor_coverage(s)
    assert len(cov.holes) == 2
    assert all(h.within_d_zero for h in cov.holes)
    gap_m = cov.holes[1].entry_m - cov.holes[0].exit_m
    assert gap_m == pytest.approx(2 * half_chord(gap_range_m), abs=2.0)
    # fill 1 MB/s in the holes, drain (44 - 8) / 8 MB/s over the gap, lose what exceeds 300 MB
    fill_mb = sum(h.length_m for h in cov.holes) / 40.0
    expected_mb = fill_mb - gap_m / 40.0 * 36.0 / 8.0 - 300.0
    assert expected_mb > 0
    assert cov.dropped_mb == pytest.approx(expected_mb, abs=1.0)
    assert any("video lost" in line and "no video" not in line for line in cov.summary_lines())


def test_full_coverage_has_no_holes() -> None:
    s = straight_scenario(
        [{"name": "big", "position": [15000, 0], "gain_dbi": 30}], radio={"tx_power_dbm": 40}
    )
    cov = corridor_coverage(s)
    assert cov.holes == ()
    assert cov.covered_fraction == pytest.approx(1.0)
    assert hole_polygons(s).is_empty
    assert cov.peak_buffer_mb == 0.0
    assert any("none on the centre path" in line for line in cov.summary_lines())
