"""The hostile-input tally: every case of every tests/test_hostile_*.py module, run as a user
runs fitl (a child process), sorted into clean / traceback / hang / wrong verdict / wrong
message / leftovers (tests/hostile.py says what each means).

Run from the repository root: ``python -m bench.hostile [-o bench/results/hostile.md]``.
Target (issue 9): 0 tracebacks, 0 hangs, 0 wrong verdicts. Counts, not timings: the figures
do not depend on the machine's load (a hang is a case still running at its own time limit).
"""

from __future__ import annotations

import argparse
import importlib
import platform
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path[0] = str(REPO)  # run as a script, bench/ would come first

from bench._common import emit  # noqa: E402
from tests.hostile import HostileCase, Outcome, Result, make_clean_flight, run_case  # noqa: E402

COLUMNS = [Outcome.CLEAN, Outcome.TRACEBACK, Outcome.HANG, Outcome.WRONG_VERDICT,
           Outcome.WRONG_MESSAGE, Outcome.LEFTOVERS]  # fmt: skip


def hostile_modules() -> dict[str, list[HostileCase]]:
    """module name -> its CASES, for every tests/test_hostile_*.py that has them."""
    found = {}
    for path in sorted((REPO / "tests").glob("test_hostile_*.py")):
        module = importlib.import_module(f"tests.{path.stem}")
        cases = getattr(module, "CASES", None)
        if cases:
            found[path.stem] = list(cases)
    return found


def run(only: str | None) -> tuple[list[str], bool]:
    """The tally as markdown lines, and whether it meets the target."""
    modules = hostile_modules()
    if only:
        modules = {k: v for k, v in modules.items() if only in k}
    results: dict[str, list[Result]] = {}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        base.mkdir()
        make_clean_flight(base)
        for name, cases in modules.items():
            results[name] = [run_case(c, Path(tmp) / name / c.name, base) for c in cases]
    wall_s = time.perf_counter() - t0
    head = "| module | tried | " + " | ".join(o.value for o in COLUMNS) + " |"
    lines = [
        "# Hostile inputs: the tally",
        "",
        f"`python -m bench.hostile` — python {platform.python_version()},"
        f" {platform.machine()}; {sum(len(r) for r in results.values())} cases in"
        f" {wall_s:.0f} s wall. Target: 0 tracebacks, 0 hangs, 0 wrong verdicts.",
        "",
        head,
        "|" + "---|" * (len(COLUMNS) + 2),
    ]
    total: Counter[Outcome] = Counter()
    for name, rs in results.items():
        counts = Counter(r.outcome for r in rs)
        total.update(counts)
        cells = " | ".join(str(counts[o]) for o in COLUMNS)
        lines.append(f"| {name} | {len(rs)} | {cells} |")
    cells = " | ".join(f"**{total[o]}**" for o in COLUMNS)
    lines.append(f"| **all** | **{sum(total.values())}** | {cells} |")
    bad = [r for rs in results.values() for r in rs if r.outcome is not Outcome.CLEAN]
    lines += ["", "Not clean:" if bad else "Every case clean."]
    for r in bad:
        last = r.stderr.strip().splitlines()[-1:] or [""]
        lines.append(f"- `{r.case.name}`: {r.outcome.value} ({r.detail}) {last[0][:200]}")
    met = not (total[Outcome.TRACEBACK] or total[Outcome.HANG] or total[Outcome.WRONG_VERDICT])
    return lines, met


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", type=Path, help="also write the results to this file")
    ap.add_argument("-k", "--only", help="only the modules whose name contains this")
    args = ap.parse_args()
    lines, met = run(args.only)
    emit(lines, args.output)
    return 0 if met else 1


if __name__ == "__main__":
    raise SystemExit(main())
