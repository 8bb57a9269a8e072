"""Scenario texts for the planner tests (local frame: x east, y north, metres)."""

from __future__ import annotations

# A 3 km straight line along y = 0; the corridor's north band is y in [50, 300].
HEAD = """\
name = "{name}"
crs = "local"
origin = [10.0, 50.0]

[infrastructure]
line = [[0, 0], [3000, 0]]
row_m = 50
dof_m = 300

[mission]
start = [{sx}, {sy}]
goal = [{gx}, {gy}]
altitude_m = 150
airspeed_mps = 30

[aircraft]
model = "c172x"
max_turn_deg = 30
min_leg_m = 50

[storage]
capacity_mb = 10
video_mbps = 8

[planner]
cell_m = 10
"""

# A U-shaped no-fly zone opening toward the start: the greedy search runs into the pocket.
CONCAVE = (
    HEAD.format(name="concave", sx=100, sy=175, gx=2900, gy=175)
    + """
[[no_fly]]
name = "u-block"
polygon = [[1400, 110], [1700, 110], [1700, 240], [1400, 240], [1400, 210], [1650, 210],
           [1650, 140], [1400, 140]]

[[base_station]]
name = "all"
position = [1500, 0]
max_range_m = 5000
"""
)


def _stations(xs: range, y: float, r: float, tag: str) -> str:
    return "".join(
        f'\n[[base_station]]\nname = "{tag}{x}"\nposition = [{x}, {y}]\nmax_range_m = {r}\n'
        for x in xs
    )


def hole_case(hole_from_m: int, hole_to_m: int) -> str:
    """Covered everywhere near the line (y < ~98) and up high except x in the given span.

    d_zero = 10 MB * 8 / 8 Mbps * 30 m/s = 300 m.
    """
    lane = _stations(range(0, 3001, 100), 0, 110, "lane")
    upper = _stations(range(0, hole_from_m, 100), 250, 110, "up") + _stations(
        range(hole_to_m + 100, 3001, 100), 250, 110, "up"
    )
    return HEAD.format(name="hole", sx=100, sy=250, gx=2900, gy=250) + lane + upper


UNREACHABLE = (
    HEAD.format(name="walled", sx=100, sy=175, gx=2900, gy=175)
    + """
[[no_fly]]
name = "wall"
polygon = [[1400, -400], [1500, -400], [1500, 400], [1400, 400]]
"""
)
