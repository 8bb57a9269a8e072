"""The on-board video buffer (SPEC.md storage): fill, drain, overflow."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from scenarios.buffer import VideoBuffer, fill_mb, integrate

CAPACITY_MB = 300.0
VIDEO_MBPS = 8.0


def test_fill_then_drain_returns_to_zero() -> None:
    buf = VideoBuffer(CAPACITY_MB, VIDEO_MBPS)
    buf.step(0.0, 100.0)  # no link: 100 s of 8 Mbit/s = 100 MB
    assert buf.buffer_mb == pytest.approx(100.0)
    buf.step(24.0, 50.0)  # 16 Mbit/s spare for 50 s drains exactly 100 MB
    assert buf.buffer_mb == pytest.approx(0.0, abs=1e-9)
    buf.step(24.0, 50.0)  # draining an empty buffer keeps it empty
    assert buf.buffer_mb == 0.0
    assert buf.dropped_mb == 0.0
    assert buf.peak_mb == pytest.approx(100.0)


def test_overflow_drops_exactly_the_excess() -> None:
    buf = VideoBuffer(CAPACITY_MB, VIDEO_MBPS)
    buf.step(2.0, 500.0)  # fills at 6 Mbit/s: 375 MB offered, 300 fit
    assert buf.buffer_mb == pytest.approx(CAPACITY_MB)
    assert buf.dropped_mb == pytest.approx(75.0)
    assert buf.overflowing
    buf.step(VIDEO_MBPS, 10.0)  # link keeps pace: full but losing nothing more
    assert buf.dropped_mb == pytest.approx(75.0)
    assert not buf.overflowing
    buf.step(0.0, 1.0)
    assert buf.dropped_mb == pytest.approx(76.0)


def test_two_short_holes_with_a_short_gap_overflow() -> None:
    # The seed's storage bound only caps each hole at d_zero; two holes of 0.8 d_zero each,
    # with a covered gap too short to drain, still lose video.
    airspeed_mps = 40.0
    d_zero_m = CAPACITY_MB * 8.0 / VIDEO_MBPS * airspeed_mps
    hole_m, gap_m, gap_rate_mbps = 0.8 * d_zero_m, 1000.0, 20.0
    assert hole_m <= d_zero_m  # each hole passes the per-hole check
    buf = VideoBuffer(CAPACITY_MB, VIDEO_MBPS)
    buf.step(0.0, hole_m / airspeed_mps)
    assert buf.dropped_mb == 0.0
    buf.step(gap_rate_mbps, gap_m / airspeed_mps)
    buf.step(0.0, hole_m / airspeed_mps)
    drained_mb = (gap_rate_mbps - VIDEO_MBPS) / 8.0 * gap_m / airspeed_mps
    expected_mb = 2 * 0.8 * CAPACITY_MB - drained_mb - CAPACITY_MB
    assert buf.dropped_mb == pytest.approx(expected_mb)
    assert buf.dropped_mb > 0


rates = st.floats(min_value=0.0, max_value=40.0)
durations = st.floats(min_value=0.0, max_value=200.0)


@given(st.lists(st.tuples(rates, durations), max_size=30))
def test_mass_balance(steps: list[tuple[float, float]]) -> None:
    """Offered video = sent + still on board + dropped; the level stays within its bounds."""
    buf = VideoBuffer(CAPACITY_MB, VIDEO_MBPS)
    sent_mb = 0.0
    for rate, dt in steps:
        before_mb, dropped_before_mb = buf.buffer_mb, buf.dropped_mb
        buf.step(rate, dt)
        assert 0.0 <= buf.buffer_mb <= CAPACITY_MB
        # what left over the link: the offered video minus the change on board and the loss
        step_sent_mb = VIDEO_MBPS / 8.0 * dt - (buf.buffer_mb - before_mb)
        step_sent_mb -= buf.dropped_mb - dropped_before_mb
        assert step_sent_mb <= rate / 8.0 * dt + 1e-6  # never more than the link carries
        assert buf.dropped_mb >= dropped_before_mb
        sent_mb += step_sent_mb
    offered_mb = VIDEO_MBPS / 8.0 * sum(d for _, d in steps)
    assert math.isclose(
        offered_mb, sent_mb + buf.buffer_mb + buf.dropped_mb, rel_tol=1e-9, abs_tol=1e-6
    )


@given(rates, st.floats(min_value=0.0, max_value=400.0), st.integers(min_value=1, max_value=50))
def test_splitting_a_constant_rate_step_changes_nothing(rate: float, dt: float, n: int) -> None:
    whole, split = VideoBuffer(CAPACITY_MB, VIDEO_MBPS), VideoBuffer(CAPACITY_MB, VIDEO_MBPS)
    whole.step(0.0, 20.0)
    split.step(0.0, 20.0)
    whole.step(rate, dt)
    for _ in range(n):
        split.step(rate, dt / n)
    assert split.buffer_mb == pytest.approx(whole.buffer_mb, abs=1e-6)
    assert split.dropped_mb == pytest.approx(whole.dropped_mb, abs=1e-6)


@pytest.mark.parametrize(("rate", "dt"), [(-1.0, 1.0), (1.0, -1.0), (math.nan, 1.0)])
def test_rejects_bad_steps(rate: float, dt: float) -> None:
    with pytest.raises(ValueError):
        VideoBuffer(CAPACITY_MB, VIDEO_MBPS).step(rate, dt)


def test_integrate_holds_each_rate_until_the_next_sample() -> None:
    # no link for the first 10 s, then a link fast enough to drain 2 MB/s
    trace = integrate([0.0, 10.0, 20.0], [0.0, 24.0, 24.0], CAPACITY_MB, VIDEO_MBPS)
    assert trace.buffer_mb[0] == 0.0
    assert trace.buffer_mb[1] == pytest.approx(10.0)  # 10 s at 1 MB/s: sample 0's rate
    assert trace.buffer_mb[2] == pytest.approx(0.0, abs=1e-9)  # drained in 5 s, then empty
    assert trace.peak_mb == pytest.approx(10.0)


samples = st.lists(st.tuples(rates, st.floats(min_value=0.0, max_value=100.0)), max_size=30)


@given(samples)
def test_integrate_is_the_step_by_step_buffer(steps: list[tuple[float, float]]) -> None:
    t = np.concatenate([[0.0], np.cumsum([dt for _, dt in steps])])
    rate = [r for r, _ in steps] + [123.0]  # the last sample's rate is never held
    trace = integrate(t, rate, CAPACITY_MB, VIDEO_MBPS)
    buf = VideoBuffer(CAPACITY_MB, VIDEO_MBPS)
    for i, (r, dt) in enumerate(steps, 1):
        buf.step(r, dt)
        # t went through cumsum and diff: equal up to rounding only
        assert trace.buffer_mb[i] == pytest.approx(buf.buffer_mb, abs=1e-9)
        assert trace.dropped_mb[i] == pytest.approx(buf.dropped_mb, abs=1e-9)
    assert trace.final_dropped_mb == pytest.approx(buf.dropped_mb, abs=1e-9)
    assert trace.peak_mb == pytest.approx(buf.peak_mb, abs=1e-9)


@given(samples, st.integers(min_value=0, max_value=29), st.floats(0.0, 1.0))
def test_integrate_ignores_a_sample_that_repeats_the_held_rate(
    steps: list[tuple[float, float]], k: int, frac: float
) -> None:
    """Exact for piecewise-constant rates: sampling the same rate once more changes nothing."""
    if not steps:
        return
    k = k % len(steps)
    t = np.concatenate([[0.0], np.cumsum([dt for _, dt in steps])])
    rate = np.array([r for r, _ in steps] + [0.0])
    fine_t = np.insert(t, k + 1, t[k] + frac * (t[k + 1] - t[k]))
    fine_rate = np.insert(rate, k + 1, rate[k])
    coarse = integrate(t, rate, CAPACITY_MB, VIDEO_MBPS)
    fine = integrate(fine_t, fine_rate, CAPACITY_MB, VIDEO_MBPS)
    keep = np.delete(np.arange(fine_t.size), k + 1)
    assert np.allclose(fine.buffer_mb[keep], coarse.buffer_mb, atol=1e-6)
    assert np.allclose(fine.dropped_mb[keep], coarse.dropped_mb, atol=1e-6)


def test_integrate_rejects_mismatched_samples_and_time_going_back() -> None:
    with pytest.raises(ValueError):
        integrate([0.0, 1.0], [1.0], CAPACITY_MB, VIDEO_MBPS)
    with pytest.raises(ValueError):
        integrate([0.0, 2.0, 1.0], [1.0, 1.0, 1.0], CAPACITY_MB, VIDEO_MBPS)


@given(
    st.lists(
        st.tuples(st.one_of(rates, st.sampled_from([0.0, VIDEO_MBPS])), durations), max_size=40
    ),
    st.lists(st.integers(min_value=0, max_value=40), max_size=5),
)
def test_steps_are_fill_mb_step_after_step_to_the_bit_however_they_are_split(
    steps: list[tuple[float, float]], cuts: list[int]
) -> None:
    # the flight log integrates a batch at a time, skipping the runs where the buffer stays
    # empty: its buffer must be the plain recursion's, whatever the batches
    level = dropped = peak = 0.0
    expected = []
    for rate, dt in steps:
        level, lost = fill_mb(level, (VIDEO_MBPS - rate) / 8.0 * dt, CAPACITY_MB)
        dropped += lost
        peak = max(peak, level)
        expected.append((level, dropped, lost > 0))
    batched = VideoBuffer(CAPACITY_MB, VIDEO_MBPS)
    got = []
    bounds = [0, *sorted(c % (len(steps) + 1) for c in cuts), len(steps)]
    for a, b in itertools.pairwise(bounds):
        part = batched.steps([r for r, _ in steps[a:b]], [dt for _, dt in steps[a:b]])
        got += zip(part.buffer_mb, part.dropped_mb, part.overflowing, strict=True)
    assert got == expected  # exact floats
    assert (batched.buffer_mb, batched.dropped_mb, batched.peak_mb) == (level, dropped, peak)
    assert batched.overflowing == (bool(expected) and expected[-1][2])


def test_steps_flag_the_steps_that_lose_video_and_refuse_a_bad_one_before_any() -> None:
    buf = VideoBuffer(CAPACITY_MB, VIDEO_MBPS)
    # 300 MB fills in 300 s of no link; then a step at the video rate loses nothing
    steps = buf.steps([0.0, 0.0, VIDEO_MBPS, 0.0], [299.0, 2.0, 1.0, 1.0])
    assert steps.overflowing == [False, True, False, True]
    assert steps.dropped_mb == pytest.approx([0.0, 1.0, 1.0, 2.0])
    assert buf.overflowing
    with pytest.raises(ValueError, match=r"dt_s must be a finite number >= 0, got -1\.0"):
        buf.steps([0.0, 0.0], [1.0, -1.0])
    assert (buf.buffer_mb, buf.dropped_mb) == (CAPACITY_MB, pytest.approx(2.0))  # untouched
