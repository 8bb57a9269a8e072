"""The checks of what the log covers (SPEC.md ``evidence``): damage the reader found, gaps in
the required topics, ``t_s`` off its log time, a logged ``/link`` or ``/aircraft/fix`` that
disagrees with the track, state values no flight gives. The tolerances and the gap rule are
:mod:`logs.evidence`'s."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from scenarios import Scenario
from scenarios.frame import lonlat_to_local
from scenarios.link import LinkBudget, link_at, rate_mbps, station_name
from scenarios.runs import runs

from . import evidence
from .columns import Columns
from .link_recompute import LinkRecomputed, known_only
from .schemas import FIX, LINK, STATE, STATE_FIELDS
from .track import POSITION_LIMIT_M, Bools, Floats, Track, as_floats, nan_stat, plausible_m
from .violations import Violation, ViolationKind, fmt_number, number_text

if TYPE_CHECKING:
    from .reader import FlightLog


def _where_at(track: Track, scenario: Scenario, t_s: float) -> tuple[float, float]:
    if len(track.t_s) == 0:
        return math.nan, math.nan
    i = int(np.clip(np.searchsorted(track.t_s, t_s), 0, len(track.t_s) - 1))
    return track.lonlat(i, scenario.origin)


def check_evidence(log: FlightLog, track: Track, link: LinkRecomputed) -> list[Violation]:
    """Whether the log covers the flight (SPEC.md ``evidence``): what the reader found damaged
    (a cut, a failed CRC, a broken summary), required topics with gaps, too few samples or a
    ``t_s`` off its log time, and a logged ``/link`` that disagrees with the recomputation.
    ``track`` and ``link``: as logged, and recomputed for the log's own ``/scenario`` (the one
    its ``/link`` was written for, whichever scenario the flight is checked against)."""
    scenario = log.own_scenario or log.scenario_model
    span = _span(log)
    out = []
    if log.truncated and not log.damage:  # a FlightLog from an adapter that only knows this
        out.append(_evidence(track, scenario, span[1], span[1], None, None, "the log is cut short"))
    for d in log.damage:
        t0 = span[0] if d.t_start_s is None else d.t_start_s
        t1 = span[1] if d.t_end_s is None else max(d.t_end_s, t0)
        limit = None if d.lost_s is None else 0.0  # no second of the log may be lost
        out.append(_evidence(track, scenario, t0, t1, d.lost_s, limit, d.what))
    period = 1.0 / scenario.sim.log_rate_hz
    for topic in log.evidence_topics:
        times = log.table(topic).log_time_s
        if len(times) < 2:
            what = "no messages" if len(times) == 0 else "a single message"
            # worst: the longest stretch of the span the topic leaves without a message
            uncovered = float(np.diff(np.concatenate([[span[0]], times, [span[1]]])).max())
            limit = evidence.GAP_PERIODS * period
            detail = f"{topic}: {what}"
            out.append(_evidence(track, scenario, *span, uncovered, limit, detail))
            continue
        for g in evidence.gaps(times, span, period):
            how = (
                f"a gap of {g.longest_s:.1f} s"
                if g.count == 1
                else (f"{g.count} gaps, the longest {g.longest_s:.1f} s")
            )
            detail = f"{topic}: {how} between t={g.t_start_s:.1f} and {g.t_end_s:.1f} s"
            limit = evidence.GAP_PERIODS * period
            t0, t1 = g.t_start_s, g.t_end_s
            out.append(_evidence(track, scenario, t0, t1, g.longest_s, limit, detail))
    for topic in (STATE.name, LINK.name):
        table = log.table(topic)
        lag = np.abs(as_floats(table["t_s"]) - table.log_time_s)
        with np.errstate(invalid="ignore"):
            off = ~(lag <= period + evidence.TIME_TOL_S)
        for a, b in runs(off):
            detail = f"{topic}: t_s differs from its message's log time by over {period:g} s"
            t0, t1 = float(table.log_time_s[a]), float(table.log_time_s[b])
            worst = nan_stat(np.max, lag[a : b + 1])  # None: t_s null (NaN) all through the run
            out.append(_evidence(track, scenario, t0, t1, worst, period, detail))
    out += _link_disagreement(log, track, link, scenario)
    out += _fix_disagreement(log, track, scenario)
    if STATE.name in log.evidence_topics:  # (a positions-only log's state is made, not logged)
        out += _missing_state_values(log, track, scenario)
    return out


def _missing_state_values(log: FlightLog, track: Track, scenario: Scenario) -> list[Violation]:
    """``/aircraft/state`` values other than the position and ``t_s`` (which have their own
    findings) that are null, not finite or beyond :data:`POSITION_LIMIT_M` in magnitude where
    the position is known: the log does not say what the aircraft did there. A diverged
    sample (no position) is a loss of control instead."""
    state = log.table(STATE.name)
    known = track.known_xyz
    out = []
    for name in STATE_FIELDS:
        if name in ("t_s", "x_m", "y_m", "alt_m"):
            continue
        missing = np.isnan(plausible_m(state[name])) & known
        for a, b in runs(missing):
            detail = (
                f"/aircraft/state: {name} is null or not a number a flight gives"
                f" ({number_text(as_floats(state[name])[a])}) at t={track.t_s[a]:.1f} s"
            )
            t0, t1 = float(state.log_time_s[a]), float(state.log_time_s[b])
            out.append(_evidence(track, scenario, t0, t1, None, None, detail))
    return out


def _fix_disagreement(log: FlightLog, track: Track, scenario: Scenario) -> list[Violation]:
    """``/aircraft/fix`` that is not a place on Earth (latitude outside [-90, 90], longitude
    outside [-180, 180], null), or, in a log with its own ``/aircraft/state``, more than
    :data:`~logs.evidence.FIX_TOL_M` from the state's position (``scenario``'s frame) at its
    log time: the same sample's, or the track interpolated between the two around it. A log
    made from positions alone (``logs.foreign``) has no other track to hold its fixes to."""
    fix = log.table(FIX.name)
    if len(fix) == 0:
        return []
    t = fix.log_time_s
    lat, lon = as_floats(fix["latitude"]), as_floats(fix["longitude"])
    alt = as_floats(fix["altitude"])
    with np.errstate(invalid="ignore"):
        on_earth = (np.abs(lat) <= 90.0) & (np.abs(lon) <= 180.0)  # NaN: False
        on_earth &= np.abs(alt) <= POSITION_LIMIT_M
    unknown = np.zeros(len(t), dtype=bool)  # where the state has no position either
    off_m = np.full(len(t), np.nan)
    state_t = log.table(STATE.name).log_time_s
    if STATE.name in log.evidence_topics and len(state_t):
        j = np.clip(np.searchsorted(state_t, t), 0, len(state_t) - 1)
        same = state_t[j] == t
        x, y = (np.where(same, v[j], np.interp(t, state_t, v)) for v in (track.x_m, track.y_m))
        unknown = ~(np.isfinite(x) & np.isfinite(y))
        fx, fy = lonlat_to_local(np.where(on_earth, lon, 0.0), np.where(on_earth, lat, 0.0),
                                 scenario.origin)  # fmt: skip
        during = (t >= state_t[0]) & (t <= state_t[-1])
        off_m = np.where(on_earth & during & ~unknown, np.hypot(fx - x, fy - y), np.nan)
    out = []
    for a, b in runs(~on_earth & ~unknown):  # a diverged state logs no fix either: no news
        detail = (
            f"/aircraft/fix: latitude {number_text(lat[a])}, longitude {number_text(lon[a])},"
            f" altitude {number_text(alt[a])} is not a place on Earth at t={t[a]:.1f} s"
        )
        out.append(_evidence(track, scenario, float(t[a]), float(t[b]), None, None, detail))
    with np.errstate(invalid="ignore"):
        apart = off_m > evidence.FIX_TOL_M
    for a, b in runs(apart):
        i = a + int(np.nanargmax(off_m[a : b + 1]))
        detail = (
            f"/aircraft/fix is {off_m[i]:.1f} m from /aircraft/state's position at t={t[i]:.1f} s"
        )
        worst, limit = float(off_m[i]), evidence.FIX_TOL_M
        out.append(_evidence(track, scenario, float(t[a]), float(t[b]), worst, limit, detail))
    return out


def _span(log: FlightLog) -> tuple[float, float]:
    """The log-time span (s) the required topics cover together."""
    firsts, lasts = [], []
    for topic in log.evidence_topics:
        index = log.table(topic).log_time_s
        if len(index):
            firsts.append(float(index[0]))
            lasts.append(float(index[-1]))
    return (min(firsts), max(lasts)) if firsts else (0.0, 0.0)


def _evidence(
    track: Track,
    scenario: Scenario,
    t_start_s: float,
    t_end_s: float,
    worst: float | None,
    limit: float | None,
    detail: str,
) -> Violation:
    lon, lat = _where_at(track, scenario, t_start_s)
    return Violation(
        ViolationKind.EVIDENCE, t_start_s, max(t_end_s, t_start_s), worst, limit, lon, lat, detail
    )


def _link_disagreement(
    log: FlightLog, track: Track, link: LinkRecomputed, scenario: Scenario
) -> list[Violation]:
    """The logged ``/link`` against the link recomputed from the track for ``scenario`` (the
    track in its frame), at the ``/link`` samples: the station chosen, distance to 1 m, path
    loss and SNR to 0.1 dB, rate to 1 % (of the rates of an SNR within 0.1 dB), buffer and
    lost video to 1 MB (only where the position is known)."""
    logged = log.table(LINK.name)
    if len(logged) == 0 or len(track.t_s) == 0:
        return []
    t = as_floats(logged["t_s"])
    same_times = len(t) == len(track.t_s) and np.array_equal(t, track.t_s)
    if same_times and link.budget is not None:
        budget, buf, drop, known = link.budget, link.buffer_mb, link.dropped_mb, link.known
        x, y, alt = track.x_m, track.y_m, track.alt_m
    else:  # another writer's rates: the track interpolated to the /link times
        x, y, alt = (np.interp(t, track.t_s, v) for v in (track.x_m, track.y_m, track.alt_m))
        finite = np.isfinite(x) & np.isfinite(y) & np.isfinite(alt)
        budget = link_at(scenario, np.nan_to_num(x), np.nan_to_num(y), np.nan_to_num(alt))
        budget = known_only(budget, finite)
        buf, drop = (np.interp(t, track.t_s, v) for v in (link.buffer_mb, link.dropped_mb))
        first_unknown = track.t_s[~link.known][:1]
        known = finite & (t < first_unknown[0] if len(first_unknown) else True)
        # beyond the track's ends interp holds its end: no position to recompute from (a
        # state that starts late or stops early is a gap)
        known &= (t >= track.t_s[0]) & (t <= track.t_s[-1])
    snr = budget.snr_db
    radio = scenario.radio
    with np.errstate(invalid="ignore"):  # no station: NaN, rate 0
        low = np.where(np.isfinite(snr), rate_mbps(radio, snr - evidence.SNR_TOL_DB), 0.0)
        high = np.where(np.isfinite(snr), rate_mbps(radio, snr + evidence.SNR_TOL_DB), 0.0)
    differ = evidence.disagrees
    checks = (
        ("distance_m", "m", budget.distance_m, differ, evidence.DISTANCE_TOL_M),
        ("pathloss_db", "dB", budget.pathloss_db, differ, evidence.PATHLOSS_TOL_DB),
        ("snr_db", "dB", snr, differ, evidence.SNR_TOL_DB),
        ("rate_mbps", "Mbit/s", budget.rate_mbps, None, evidence.RATE_TOL),
        ("buffer_mb", "MB", buf, differ, evidence.BUFFER_TOL_MB),
        ("dropped_mb", "MB", drop, differ, evidence.BUFFER_TOL_MB),
    )
    out = _station_disagreement(logged, t, (x, y, alt), budget, known, track, scenario)
    for name, unit, expected, disagrees, limit in checks:
        got = as_floats(logged[name])
        if disagrees is None:
            bad = evidence.rate_disagrees(got, low, high) & known
        else:
            bad = disagrees(got, expected, limit) & known
        for a, b in runs(bad):
            diff = np.abs(got[a : b + 1] - expected[a : b + 1])
            worst = float(np.nanmax(diff)) if np.isfinite(diff).any() else None
            i = a + (int(np.nanargmax(diff)) if worst is not None else 0)
            detail = (
                f"/link {name} disagrees with the link budget and buffer recomputed from the"
                f" track: logged {fmt_number(got[i])}, recomputed {fmt_number(expected[i])} {unit}"
                f" at t={t[i]:.1f} s"
            )
            if disagrees is None:  # the rate's tolerance is a fraction of it: in Mbit/s there
                limit = float(evidence.RATE_TOL * expected[i])
            out.append(_evidence(track, scenario, float(t[a]), float(t[b]), worst, limit, detail))
    return out


def _station_disagreement(
    logged: Columns,
    t: Floats,
    xyz_m: tuple[Floats, Floats, Floats],
    budget: LinkBudget,
    known: Bools,
    track: Track,
    scenario: Scenario,
) -> list[Violation]:
    """The logged ``/link`` station against the best one (SPEC.md: the highest rate, ties the
    highest SNR). Another station of the scenario passes where it ties within the tolerances
    (its rate within the best's band, its SNR within 0.1 dB of the best's)."""
    names = np.array(
        [station_name(scenario, k) for k in range(len(scenario.base_stations))] + [None],
        dtype=object,
    )
    expected = names[budget.station_index]  # index -1: the None at the end
    got = np.asarray(logged["station"], dtype=object)
    bad = (got != expected) & known
    for station in scenario.base_stations:
        tie = np.flatnonzero(bad & (got == station.name))
        if not len(tie):
            continue
        alone = replace(scenario, base_stations=(station,))
        its = link_at(alone, *(v[tie] for v in xyz_m))
        best_snr, best_rate = budget.snr_db[tie], budget.rate_mbps[tie]
        with np.errstate(invalid="ignore"):
            ok = (its.station_index == 0) & (its.snr_db >= best_snr - evidence.SNR_TOL_DB)
            ok &= its.rate_mbps >= best_rate * (1.0 - evidence.RATE_TOL) - evidence.RATE_TOL_MBPS
        bad[tie[ok]] = False
    out = []
    for a, b in runs(bad):
        detail = (
            f"/link station is {got[a]!r}, where the link budget recomputed from the track"
            f" chooses {expected[a]!r} at t={t[a]:.1f} s"
        )
        out.append(_evidence(track, scenario, float(t[a]), float(t[b]), None, None, detail))
    return out


# -- metrics and the report ----------------------------------------------------------------------
