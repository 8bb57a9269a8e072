"""The raster kernels against exact geometry: hole stretches along a segment."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, box

from planner._kernels import (
    chebyshev_clearance,
    hole_run,
    hole_run_fast,
    segment_clear,
    segment_clear_fast,
    turn_rad,
    uniform_radius,
)

coords = st.floats(0.0, 12.0, allow_nan=False)


def on_grid_line(a: float, b: float) -> bool:
    """Both ends of a coordinate within 1e-9 of the same integer (a grid line, in cells)."""
    return round(a) == round(b) and abs(a - round(a)) <= 1e-9 and abs(b - round(b)) <= 1e-9


@settings(deadline=None)
@given(
    x0=st.integers(0, 8),
    y0=st.integers(0, 8),
    w=st.integers(1, 4),
    h=st.integers(1, 4),
    ax=coords,
    ay=coords,
    bx=coords,
    by=coords,
    run0=st.floats(0.0, 5.0),
)
def test_hole_run_is_the_length_inside_one_hole_block(x0, y0, w, h, ax, ay, bx, by, run0) -> None:
    # a segment lying on a grid line is on the boundary of two cells: the kernel takes cells
    # half-open ([i, i + 1)), shapely closed, so the two agree only off that measure-zero case
    # (and off its neighbours within rounding: hypothesis found y from 5e-324 to 0, which the
    # test's probe 1e-7 before the end sees at y = 0, on the block's edge)
    assume(not on_grid_line(ax, bx) and not on_grid_line(ay, by))
    hole = np.zeros((12, 12), dtype=np.uint8)
    hole[y0 : y0 + h, x0 : x0 + w] = 1
    seg = LineString([(ax, ay), (bx, by)])
    block = box(x0, y0, x0 + w, y0 + h)
    inside = seg.intersection(block).length
    worst, end = hole_run(hole, ax, ay, bx, by, run0)
    starts_inside = block.contains(seg.interpolate(1e-7)) if seg.length > 1e-6 else False
    expected = inside + (run0 if starts_inside else 0.0)
    # a convex block is crossed once: the longest stretch is all of it
    assert abs(worst - max(expected, run0)) < 1e-6
    ends_inside = block.contains(seg.interpolate(seg.length - 1e-7)) if seg.length > 1e-6 else False
    if seg.length > 1e-6 and not ends_inside:
        assert end == 0.0


def test_turn_angle_is_the_heading_change() -> None:
    assert abs(np.degrees(turn_rad(0, 0, 1, 0, 2, 1)) - 45.0) < 1e-9
    assert abs(np.degrees(turn_rad(0, 0, 1, 0, 0, 0)) - 180.0) < 1e-9
    assert turn_rad(0, 0, 1, 1, 3, 3) == 0.0


@settings(deadline=None)
@given(
    seed=st.integers(0, 2**31),
    density=st.floats(0.0, 0.08),
    ax=st.floats(0, 60),
    ay=st.floats(0, 40),
    bx=st.floats(0, 60),
    by=st.floats(0, 40),
)
# b within TOUCH_EPS of the raster's edge: a + 1.0 * (b - a) rounded past it (hypothesis found it)
@example(seed=0, density=0.0, ax=2.0, ay=9.0, bx=1e-9, by=1.0)
# b within TOUCH_EPS of the raster's edge: y interpolated at b's column rounded across it
@example(seed=0, density=0.0, ax=9.0, ay=2.0, bx=1.0, by=1e-9)
def test_fast_line_of_sight_agrees_with_the_exact_sweep(seed, density, ax, ay, bx, by) -> None:
    rng = np.random.default_rng(seed)
    free = (rng.random((40, 60)) >= density).astype(np.uint8)
    clear = chebyshev_clearance(free)
    assert segment_clear_fast(free, clear, ax, ay, bx, by) == segment_clear(free, ax, ay, bx, by)


def test_clearance_is_the_chessboard_distance_to_the_nearest_blocked_cell() -> None:
    free = np.ones((9, 9), dtype=np.uint8)
    free[4, 4] = 0
    c = chebyshev_clearance(free)
    jj, ii = np.mgrid[0:9, 0:9]
    to_block = np.maximum(abs(ii - 4), abs(jj - 4))
    to_edge = np.minimum.reduce([ii + 1, jj + 1, 9 - ii, 9 - jj])
    np.testing.assert_array_equal(c, np.minimum(to_block, to_edge))


@settings(deadline=None)
@given(
    seed=st.integers(0, 2**31),
    blobs=st.integers(0, 6),
    run0=st.floats(0, 20),
    ax=st.floats(0, 60),
    ay=st.floats(0, 40),
    bx=st.floats(0, 60),
    by=st.floats(0, 40),
)
def test_fast_hole_run_agrees_with_the_exact_walk(seed, blobs, run0, ax, ay, bx, by) -> None:
    rng = np.random.default_rng(seed)
    hole = np.zeros((40, 60), dtype=np.uint8)
    for _ in range(blobs):
        x, y, w, h = (
            rng.integers(0, 50),
            rng.integers(0, 30),
            rng.integers(1, 20),
            rng.integers(1, 15),
        )
        hole[y : y + h, x : x + w] ^= 1
    fast = hole_run_fast(hole, uniform_radius(hole), ax, ay, bx, by, run0)
    exact = hole_run(hole, ax, ay, bx, by, run0)
    np.testing.assert_allclose(fast, exact, atol=1e-7)


@settings(deadline=None)
@given(st.lists(st.floats(-5.0, 5.0, allow_nan=False), min_size=8, max_size=8))
def test_segment_distance_is_shapelys(xy) -> None:
    from shapely.geometry import LineString

    from planner._kernels import segment_distance

    a = LineString([xy[0:2], xy[2:4]])
    b = LineString([xy[4:6], xy[6:8]])
    assume(a.length > 1e-6 and b.length > 1e-6)
    assert abs(segment_distance(*xy) - a.distance(b)) < 1e-9
