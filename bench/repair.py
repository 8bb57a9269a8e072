"""What a repair round costs: `fitl run --repair` on the examples/repair scenarios.

Run from the repository root: ``python -m bench.repair [-o bench/results/repair.txt]`` (also
writes the figures as JSON beside it). For each scenario: the rounds it took and how it ended,
then per round the wall seconds planning, sweeping (the campaign engine, 2 workers) and
learning from the failed cases (reading their logs and check reports); and the whole repair's
wall time against the sum of its sweeps' (target: the repair adds rounds x the sweep's time
and nothing more, so the ratio is near 1). Beside them, in the same run, one plain
``fitl sweep``-equivalent campaign of the first round's route (the cost of a round without
repair), interleaved with the repairs.

The machine is shared: the load average is written beside the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from bench._common import emit
from fitl.campaign import CaseJob, run_campaign
from fitl.repair_loop import run_repair
from planner import plan
from scenarios import load_scenario

EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "repair"
SCENARIOS = ("bend70", "s-bend70", "bend70-8dirs", "s-bend70-8dirs", "narrow40")
WORKERS = 2


def _repair(name: str, tmp: Path) -> dict:
    scenario = load_scenario(EXAMPLES / f"{name}.toml")
    out = tmp / f"{name}-repair"
    out.mkdir()
    t0 = time.perf_counter()
    result = run_repair(scenario, out, rounds=8, workers=WORKERS)
    wall_s = time.perf_counter() - t0
    rounds = [
        {
            "round": r.index,
            "failed": r.failed,
            "cases": len(r.rows),
            "plan_s": r.plan_s,
            "sweep_s": r.sweep_s,
            "learn_s": r.learn_s,
        }
        for r in result.rounds
    ]
    return {
        "scenario": name,
        "ok": result.ok,
        "rounds": rounds,
        "wall_s": wall_s,
        "sweeps_s": sum(r["sweep_s"] for r in rounds),
        "reasons": list(result.reasons),
    }


def _plain_sweep_s(name: str, tmp: Path) -> float:
    """One campaign of the scenario's own planned route: a round without the repair."""
    scenario = load_scenario(EXAMPLES / f"{name}.toml")
    waypoints = plan(scenario).waypoints_m
    out = tmp / f"{name}-sweep"
    t0 = time.perf_counter()
    run_campaign(CaseJob(scenario, np.asarray(waypoints)), out, workers=WORKERS)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=Path)
    args = parser.parse_args()
    figures = []
    with tempfile.TemporaryDirectory(prefix="bench-repair-") as tmp:
        for name in SCENARIOS:
            plain_s = _plain_sweep_s(name, Path(tmp))
            fig = _repair(name, Path(tmp))
            fig["plain_sweep_s"] = plain_s
            figures.append(fig)
    lines = [
        f"fitl run --repair on examples/repair, {WORKERS} workers"
        f" (load average {os.getloadavg()[0]:.1f} at the end)",
        "",
    ]
    for f in figures:
        verdict = "repaired" if f["ok"] else "not repaired (exit 1)"
        lines.append(f"{f['scenario']}: {verdict} in {len(f['rounds'])} round(s)")
        for r in f["rounds"]:
            lines.append(
                f"  round {r['round']}: {r['failed']:2d} of {r['cases']} failed;"
                f" plan {r['plan_s']:5.2f} s, sweep {r['sweep_s']:6.2f} s,"
                f" learn {r['learn_s']:5.2f} s"
            )
        per_round = f["wall_s"] / max(1, len(f["rounds"]))
        lines.append(
            f"  whole repair {f['wall_s']:.1f} s = {f['wall_s'] / f['sweeps_s']:.3f} x its"
            f" sweeps' {f['sweeps_s']:.1f} s; {per_round:.1f} s a round against"
            f" {f['plain_sweep_s']:.1f} s for a plain sweep of the planned route"
            f" ({per_round / f['plain_sweep_s']:.2f} x)"
        )
        for reason in f["reasons"]:
            lines.append(f"  reason: {reason}")
        lines.append("")
    emit(lines, args.output)
    if args.output is not None:
        args.output.with_suffix(".json").write_text(json.dumps(figures, indent=2) + "\n")


if __name__ == "__main__":
    main()
