"""Closed-loop repair: plan, fly every case of ``[validation]``, learn from what failed, plan
again, until every case is clean or the rounds are spent.

A round plans the scenario under the local constraints learnt so far
(:class:`planner.LocalConstraints`), sweeps the route with the campaign engine
(:func:`fitl.campaign.run_campaign`, local or Ray, into ``rounds/NN/``) and turns each
violation of each failed case into a bound on the stretch of line where it happened
(:mod:`fitl.repair_learn`). A case the aircraft's envelope check refuses for the route's
turns (``not_flyable``: "cannot turn", "cannot hold its bank in the route's turns", ...) lowers
the route's turn limit as a whole, to the sharpest turn the planned route has and at most
:data:`~fitl.repair_learn.TURN_FACTOR` times the limit: the check flies turns of the limit
before any flight, not at a place.

It stops early, with a reason per remaining failure, when a learnt bound cannot be met (the
corridor narrower than the flown cross-track error, say), when the planner finds no route
under the bounds, when a failure teaches nothing (a case that is not flyable for its wind or
fuel, an error), when a round adds no bound it did not already have, and when
:data:`PATIENCE_ROUNDS` rounds in a row are no better than the best before them and fail
only where bounds were learnt before (no progress).

The output folder: ``route.geojson`` (the best round's route, fewest failed cases first,
then the largest worst margin; verified under the scenario's own rules), ``rounds.csv``,
``report.html`` (:mod:`fitl.repair_report`), ``sweep/`` (the last round's sweep results and
report) and ``rounds/NN/`` (every round's sweep, with its ``route.geojson``). Nothing in them
depends on the clock: the same scenario gives the same files, byte for byte (the sweeps'
``wall_time_s`` columns aside).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from planner.local import LocalConstraints
from scenarios.model import Scenario

if TYPE_CHECKING:
    from flightsim.terrain_following import TerrainWarning

from .arguments import as_callable, as_enum, as_int, as_path, as_str
from .campaign import CampaignProgress, CaseJob, Engine, Verdict, ray_available, run_campaign
from .errors import UsageError
from .outputs import atomic_output, locked_dir, write_json
from .repair_learn import TURN_FACTOR, Finding, Learner, turns_deg, wind_text

DEFAULT_ROUNDS = 8
# a repair stops when this many rounds in a row are no better than the best before them
PATIENCE_ROUNDS = 2
# the envelope check's refusals of the route's turns ("cannot turn: ... the route's 30-degree
# turns", "cannot hold its bank in the route's ...", "cannot hold 40 m/s in the route's turns")
ENVELOPE_TURN = "the route's "
ROUNDS_COLUMNS = (
    "round",
    "cases",
    "failed",
    "failed_row",
    "failed_dof",
    "failed_no_fly",
    "failed_storage_overflow",
    "failed_loss_of_control",
    "failed_other",
    "constraints_added",
    "constraints",
    "route_length_m",
    "waypoints",
    "worst_margin_m",
    "max_turn_deg",
)


@dataclass(frozen=True)
class RepairRound:
    """One round: the bounds it planned under, its route and how the route flew."""

    index: int  # 1-based
    constraints: LocalConstraints
    max_turn_deg: float  # the route's turn limit this round (lowered by envelope refusals)
    waypoints_m: NDArray[np.float64]
    rows: pd.DataFrame  # the round's sweep (fitl.campaign.COLUMNS)
    findings: tuple[Finding, ...] = ()
    added: tuple[str, ...] = ()  # the bounds this round's failures added, one line each
    # wall seconds planning, sweeping and learning (bench/repair.py; in no output file)
    plan_s: float = field(default=0.0, compare=False)
    sweep_s: float = field(default=0.0, compare=False)
    learn_s: float = field(default=0.0, compare=False)

    @property
    def failed(self) -> int:
        return int((self.rows["verdict"] != Verdict.PASS.value).sum())

    @property
    def ok(self) -> bool:
        return len(self.rows) > 0 and self.failed == 0

    @property
    def length_m(self) -> float:
        return float(np.sum(np.hypot(*np.diff(self.waypoints_m[:, :2], axis=0).T)))

    @property
    def worst_margin_m(self) -> float | None:
        """The smallest ROW or DOF margin of any flown case (m; negative: outside)."""
        values = pd.concat([self.rows["row_margin_m"], self.rows["dof_margin_m"]]).dropna()
        return None if values.empty else float(values.min())

    def failed_by_kind(self) -> dict[str, int]:
        out = {}
        for kind in ("row", "dof", "no_fly", "storage_overflow", "loss_of_control"):
            out[kind] = int((self.rows[f"violations_{kind}"].fillna(0) > 0).sum())
        flown_bad = self.rows["verdict"] != Verdict.PASS.value
        known = sum(self.rows[f"violations_{k}"].fillna(0) > 0 for k in out)
        out["other"] = int((flown_bad & (known == 0)).sum())
        return out

    def rank(self) -> tuple[float, float]:
        """Smaller is better: fewer failed cases, then a larger worst margin."""
        worst = self.worst_margin_m
        return (self.failed, -(worst if worst is not None else -1e9))


@dataclass(frozen=True)
class RepairResult:
    """The rounds flown, the best of them, and why the last one's failures remain."""

    rounds: tuple[RepairRound, ...]
    out_dir: Path
    reasons: tuple[str, ...] = ()  # one per remaining failure, or why no round was flown
    interrupted: bool = False
    best_index: int = field(default=0)  # 1-based; 0: no round

    @property
    def ok(self) -> bool:
        return bool(self.rounds) and self.best.ok and not self.interrupted

    @property
    def best(self) -> RepairRound:
        return self.rounds[self.best_index - 1]

    def summary(self) -> str:
        """What ``fitl run --repair`` prints at the end: the verdict, the reasons."""
        n = len(self.rounds)
        if self.ok:
            return f"every case clean in round {self.best_index} of {n}"
        kept = f"round {self.best_index}'s route kept" if self.rounds else "no route"
        return "\n".join([f"not repaired in {rounds_text(n)} ({kept})", *self.reasons])

    def __repr__(self) -> str:  # what a failing ``assert result.ok, result`` shows
        return f"RepairResult({self.summary()}; outputs in {self.out_dir})"

    @property
    def route_geojson(self) -> Path:
        return self.out_dir / "route.geojson"

    @property
    def rounds_csv(self) -> Path:
        return self.out_dir / "rounds.csv"

    @property
    def report_html(self) -> Path:
        return self.out_dir / "report.html"


Progress = Callable[[str, Any], Any]


def rounds_text(n: int) -> str:
    return f"{n} round{'s' * (n != 1)}"


def _rounds_csv(rounds: list[RepairRound]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(ROUNDS_COLUMNS)
    for r in rounds:
        kinds = r.failed_by_kind()
        worst = r.worst_margin_m
        w.writerow(
            [
                r.index,
                len(r.rows),
                r.failed,
                *(kinds[k] for k in ("row", "dof", "no_fly", "storage_overflow")),
                kinds["loss_of_control"],
                kinds["other"],
                len(r.added),
                "; ".join(r.added),
                f"{r.length_m:.1f}",
                len(r.waypoints_m),
                "" if worst is None else f"{worst:.2f}",
                f"{r.max_turn_deg:g}",
            ]
        )
    return buf.getvalue()


def _route_geojson(scenario: Scenario, r: RepairRound, rounds: int) -> dict[str, Any]:
    from planner import waypoints_to_geojson

    return waypoints_to_geojson(
        scenario,
        r.waypoints_m,
        {
            "algorithm": scenario.planner.algorithm.value,
            "length_m": round(r.length_m, 3),
            "repair_round": r.index,
            "repair_rounds": rounds,
            "cases_failed": r.failed,
        },
    )


def _write_outputs(
    out: Path, scenario: Scenario, rounds: list[RepairRound], best: int, reasons: list[str]
) -> None:
    from planner import verify_route

    from .repair_report import write_repair_report

    if rounds:
        chosen = rounds[best - 1]
        problems = verify_route(scenario, chosen.waypoints_m)
        if problems:  # a planner bug: the scenario's own rules are the contract
            from planner import PlannerError

            raise PlannerError(f"the repaired route breaks the constraints: {problems[0].message}")
        write_json(out / "route.geojson", _route_geojson(scenario, chosen, len(rounds)))
        last = out / "rounds" / f"{rounds[-1].index:02d}"
        sweep = out / "sweep"
        tmp = out / ".sweep.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.copytree(last, tmp, ignore=shutil.ignore_patterns(".*"))
        shutil.rmtree(sweep, ignore_errors=True)
        tmp.rename(sweep)
    with atomic_output(out / "rounds.csv") as tmp_csv:
        tmp_csv.write_text(_rounds_csv(rounds), encoding="utf-8")
    write_repair_report(scenario, rounds, best, reasons, out / "report.html")


def _best(rounds: list[RepairRound]) -> int:
    return min(rounds, key=lambda r: (*r.rank(), r.index)).index if rounds else 0


def _unlearnt(row: dict[str, Any]) -> Finding:
    verdict = row["verdict"]
    what = row["reason"] or verdict
    return Finding(
        case=row["case"],
        kind=verdict,
        where="the whole route",
        wind=wind_text(row),
        what=what,
        unmet=f"the case is {verdict.replace('_', ' ')}: no planning constraint helps",
    )


def _learn(
    scenario: Scenario,
    r: RepairRound,
    round_dir: Path,
    terrain_warnings: tuple[TerrainWarning, ...] = (),
) -> tuple[list[LocalConstraints], float, list[Finding], list[str]]:
    """(the next round's bounds, then what to plan under if no route meets them; its turn
    limit; the findings; the bounds added as text)."""
    learner = Learner(scenario, r.waypoints_m, r.constraints, terrain_warnings)
    findings: list[Finding] = []
    turn_deg = r.max_turn_deg
    turn_lowered = False
    sharpest_deg = float(np.max(turns_deg(r.waypoints_m), initial=0.0))
    for row in r.rows.to_dict("records"):
        verdict = row["verdict"]
        if verdict == Verdict.PASS.value:
            continue
        if verdict == Verdict.FAIL.value:
            findings += learner.learn(row, round_dir / "cases" / row["case"])
        elif verdict == Verdict.NOT_FLYABLE.value and ENVELOPE_TURN in row["reason"]:
            # the check flies turns of the route's limit: first the sharpest the route has
            new_turn = math.floor(10.0 * min(TURN_FACTOR * r.max_turn_deg, sharpest_deg)) / 10.0
            finding = Finding(
                case=row["case"],
                kind="envelope",
                where="the whole route",
                wind=wind_text(row),
                what=row["reason"],
                constraint=f"turns <= {new_turn:g} deg on the whole route",
            )
            if new_turn < 5.0:
                finding = dataclasses.replace(
                    finding, constraint="", unmet="the turn limit would be under 5 deg"
                )
            elif not turn_lowered:
                turn_deg, turn_lowered = new_turn, True
            findings.append(finding)
        else:
            findings.append(_unlearnt(row))
    added = list(dict.fromkeys(f.constraint for f in findings if f.constraint))
    return learner.tries(), turn_deg, findings, added


def _new_place(before: LocalConstraints, after: LocalConstraints) -> bool:
    """Whether ``after`` bounds a stretch of line (or a zone) that no bound of ``before``
    reaches."""
    spans = [(b.from_m, b.to_m) for b in (*before.margins, *before.hole_stretches,
                                          *before.turn_limits)]  # fmt: skip
    zones = {c.zone for c in before.clearances}
    return any(c.zone not in zones for c in after.clearances) or any(
        not any(b.from_m <= hi and b.to_m >= lo for lo, hi in spans)
        for b in (*after.margins, *after.hole_stretches, *after.turn_limits)
    )


def _plan(scenario: Scenario, local: LocalConstraints) -> tuple[NDArray[np.float64] | None, str]:
    from planner import PlanStatus, plan, verify_route

    result = plan(scenario, None, local)
    if result.status is not PlanStatus.FOUND:
        return None, f"{result.headline}: {result.reason}"
    problems = verify_route(scenario, result.waypoints_m)
    if problems:
        return None, f"the planned route breaks the constraints: {problems[0].message}"
    return result.waypoints_m, ""


def _terrain_warnings(
    scenario: Scenario, waypoints: NDArray[np.float64], aircraft_dir: Path | None
) -> tuple[TerrainWarning, ...]:
    """What ``fitl plan`` warns of the route over the scenario's ground (nothing on flat
    ground): a slope steeper than the aircraft climbs, a rise in the way."""
    if scenario.terrain is None:
        return ()
    from flightsim.terrain_following import terrain_warnings

    return tuple(terrain_warnings(scenario, waypoints, aircraft_dir))


def run_repair(
    scenario: Scenario,
    out: Path,
    *,
    rounds: int = DEFAULT_ROUNDS,
    engine: Engine = Engine.LOCAL,
    workers: int | None = None,
    address: str | None = None,
    aircraft_dir: Path | None = None,
    say: Callable[[str], Any] | None = None,
    progress: Callable[[CampaignProgress], Any] | None = None,
) -> RepairResult:
    """The loop (module docstring), into ``out`` (made and locked by the caller). ``say``
    gets a line per round; ``progress`` each sweep's progress. Ctrl-C writes the outputs of
    the rounds flown (the best round's route) and raises KeyboardInterrupt."""
    tell = say or (lambda line: None)
    done: list[RepairRound] = []
    reasons: list[str] = []
    tries = [LocalConstraints()]  # the bounds to plan under, in order, the first with a route
    turn_deg = scenario.aircraft.max_turn_deg
    seen: set[tuple[LocalConstraints, float]] = set()
    stalled = 0  # rounds in a row no better than the best before them
    try:
        for index in range(1, rounds + 1):
            planned_sc = dataclasses.replace(
                scenario, aircraft=dataclasses.replace(scenario.aircraft, max_turn_deg=turn_deg)
            )
            t0_s = time.perf_counter()
            waypoints, why, local = None, "", tries[0]
            for k, local in enumerate(tries):
                waypoints, why = _plan(planned_sc, local)
                if waypoints is not None:
                    if k:
                        tell(f"round {index}: no route keeps the learnt margins; plan {k + 1}")
                    break
            if waypoints is None:
                reasons.append(
                    f"round {index}: no route under the learnt constraints ({why})"
                    if index > 1
                    else why
                )
                break
            seen.add((local, turn_deg))
            t1_s = time.perf_counter()
            round_dir = out / "rounds" / f"{index:02d}"
            round_dir.mkdir(parents=True, exist_ok=True)
            length_km = float(np.sum(np.hypot(*np.diff(waypoints, axis=0).T))) / 1000
            tell(f"round {index}: route {length_km:.2f} km, {len(waypoints)} waypoints; sweeping")
            ground = _terrain_warnings(planned_sc, waypoints, aircraft_dir)
            for warning in ground:
                tell(f"round {index}: warning: {warning.text}")
            write_json(round_dir / "route.geojson", _plain_geojson(planned_sc, waypoints, index))
            job = CaseJob(planned_sc, np.asarray(waypoints, dtype=float), aircraft_dir)
            swept = run_campaign(
                job, round_dir, engine=engine, workers=workers, address=address, progress=progress
            )
            t2_s = time.perf_counter()
            r = RepairRound(index, local, turn_deg, np.asarray(waypoints), swept.rows,
                            plan_s=t1_s - t0_s, sweep_s=t2_s - t1_s)  # fmt: skip
            if r.ok:
                done.append(r)
                tell(f"round {index}: every case clean ({len(r.rows)} cases)")
                break
            tries, next_turn, findings, added = _learn(scenario, r, round_dir, ground)
            r = dataclasses.replace(r, findings=tuple(findings), added=tuple(added),
                                    learn_s=time.perf_counter() - t2_s)  # fmt: skip
            better = not done or r.rank() < min(d.rank() for d in done)
            # a round that failed where nothing was learnt before found more to repair
            stalled = 0 if better or _new_place(local, tries[0]) else stalled + 1
            done.append(r)
            kinds = ", ".join(f"{k} {n}" for k, n in r.failed_by_kind().items() if n)
            tell(f"round {index}: {r.failed} of {len(r.rows)} cases failed ({kinds})")
            for line in added:
                tell(f"  + {line}")
            unmet = [f for f in findings if f.unmet]
            if unmet:
                reasons += [f.line() for f in unmet]
                break
            if stalled >= PATIENCE_ROUNDS:
                reasons += [
                    f"{f.line()}: no progress ({PATIENCE_ROUNDS} rounds in a row no better"
                    " than the best before them)"
                    for f in findings
                ]
                break
            tries = [t for t in tries if (t, next_turn) not in seen]
            if not tries:
                reasons += [
                    f"{f.line()}: learnt before, the route still fails (no progress)"
                    for f in findings
                ]
                break
            turn_deg = next_turn
        else:
            last = done[-1] if done else None
            if last is not None and not last.ok:
                reasons += [
                    f"{f.line()}: not repaired within {rounds_text(rounds)}" for f in last.findings
                ]
    except KeyboardInterrupt:
        best = _best(done)
        _write_outputs(out, scenario, done, best, ["interrupted"])
        raise
    best = _best(done)
    if done and not done[best - 1].ok and best != len(done):
        reasons.append(f"the route kept is round {best}'s, the best of {len(done)}")
    _write_outputs(out, scenario, done, best, reasons)
    return RepairResult(tuple(done), out, tuple(reasons), best_index=best)


def _plain_geojson(scenario: Scenario, waypoints: NDArray[np.float64], index: int) -> dict:
    from planner import waypoints_to_geojson

    length_m = float(np.sum(np.hypot(*np.diff(waypoints, axis=0).T)))
    return waypoints_to_geojson(
        scenario,
        waypoints,
        {
            "algorithm": scenario.planner.algorithm.value,
            "length_m": round(length_m, 3),
            "repair_round": index,
        },
    )


def repair(
    scenario: Scenario | str | os.PathLike[str],
    *,
    out_dir: str | os.PathLike[str],
    rounds: int = DEFAULT_ROUNDS,
    engine: Engine | str = Engine.LOCAL,
    workers: int | None = None,
    address: str | None = None,
    progress: Callable[[CampaignProgress], Any] | None = None,
) -> RepairResult:
    """Plan, fly every case of ``[validation]``, and re-plan under what the failures teach,
    at most ``rounds`` times (:mod:`fitl.repair_loop`); the outputs go to ``out_dir``.

    ``result.ok``: the final route passed every case; else ``result.reasons`` says, per
    remaining failure, why (the best round's route is kept). ``engine``, ``workers``,
    ``address``: the sweep's (:func:`fitl.sweep`). Bad input raises :class:`fitl.FitlError`.
    """
    from .api import as_scenario

    sc = as_scenario(scenario)
    out = as_path(out_dir, "out_dir")
    rounds = as_int(rounds, "rounds", 1)
    chosen = as_enum(engine, Engine, "engine")
    if workers is not None:
        workers = as_int(workers, "workers", 1)
    if address is not None:
        address = as_str(address, "address")
    if progress is not None:
        progress = as_callable(progress, "progress")
    if chosen is Engine.RAY and not ray_available():
        raise UsageError("engine ray: Ray is not installed; pip install 'fitl[ray]'")
    folder = sc.aircraft.aircraft_dir
    out.mkdir(parents=True, exist_ok=True)
    with locked_dir(out, "out_dir"):
        return run_repair(
            sc,
            out,
            rounds=rounds,
            engine=chosen,
            workers=workers,
            address=address,
            aircraft_dir=None if folder is None else Path(folder),
            progress=progress,
        )
