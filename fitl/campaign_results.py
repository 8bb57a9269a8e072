"""A campaign's folder: the journal a rerun resumes from (bound to the scenario and route by a
fingerprint), the rows as a table, the summary, and the results files and failing cases'
files written."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from scenarios.model import Scenario, Turbulence, Validation

from .campaign_cases import (
    CASES_DIR,
    COLUMNS,
    INT_COLUMNS,
    KINDS,
    TEXT_COLUMNS,
    WORST_IS_LOWEST,
    WORST_METRICS,
    Case,
    Row,
    Verdict,
)
from .conditions import Condition
from .errors import UsageError
from .outputs import atomic_output, write_json

JOURNAL = "journal.jsonl"


def fingerprint(scenario: Scenario, waypoints_m: ArrayLike) -> str:
    """What a case's row depends on besides its conditions: the scenario with its validation
    table and the conditions' fields neutralized, and the route. Hex SHA-256."""
    neutral = Condition("-", 0.0, 0.0, Turbulence.NONE, 0).apply(
        dataclasses.replace(scenario, validation=Validation())
    )
    doc = {
        "scenario": neutral.to_dict(),
        "route": np.round(np.asarray(waypoints_m, dtype=float), 6).tolist(),
    }
    text = json.dumps(doc, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


class Journal:
    """``journal.jsonl``: one line per finished case, appended and flushed as it finishes.

    A last line cut short by a crash is ignored; a line of another campaign (another
    fingerprint) makes the folder refuse this one."""

    def __init__(self, path: Path, campaign: str) -> None:
        self.path = path
        self.campaign = campaign

    def load(self) -> dict[str, Row]:
        rows: dict[str, Row] = {}
        if not self.path.exists():
            return rows
        with self.path.open(encoding="utf-8") as f:
            for line in f:
                try:
                    entry = json.loads(line)
                    row = entry["row"]
                    campaign = entry["campaign"]
                    case_id = row["case"]
                except (ValueError, KeyError, TypeError):
                    continue  # a line cut short when a run was killed
                if campaign != self.campaign:
                    raise UsageError(
                        f"-o: {self.path.parent} holds a sweep of another scenario or route;"
                        " give another folder (or delete it)"
                    )
                rows[case_id] = row
        return rows

    def append(self, row: Row) -> None:
        line = json.dumps({"campaign": self.campaign, "row": row}, allow_nan=False) + "\n"
        with self.path.open("a+b") as f:
            if f.tell() > 0:
                f.seek(-1, os.SEEK_END)
                if f.read(1) != b"\n":  # a line cut short by a kill: end it, do not extend it
                    line = "\n" + line
            f.write(line.encode("utf-8"))
            f.flush()


def refuse_other_campaign(out_dir: Path, scenario: Scenario, waypoints_m: ArrayLike) -> None:
    """:class:`UsageError` if ``out_dir``'s journal holds another scenario's or route's cases:
    asked before anything (the route) is written there."""
    Journal(out_dir / JOURNAL, fingerprint(scenario, waypoints_m)).load()


def rows_frame(rows: list[Row]) -> pd.DataFrame:
    """The results table: :data:`COLUMNS` in order, integers nullable, text never null."""
    frame = pd.DataFrame(rows, columns=list(COLUMNS))
    for name in COLUMNS:
        if name in INT_COLUMNS:
            frame[name] = frame[name].astype("Int64")
        elif name in TEXT_COLUMNS:
            frame[name] = frame[name].fillna("").astype(str)
        else:
            frame[name] = frame[name].astype(float)
    return frame


def summarize(
    scenario: Scenario, frame: pd.DataFrame, total: int, interrupted: bool
) -> dict[str, Any]:
    """``summary.json``: counts by verdict, cases failed per violation kind (a case counts once
    per kind it has), the worst case per metric."""
    verdicts = frame["verdict"].value_counts().to_dict() if len(frame) else {}
    failed_by_kind = {
        kind: int((frame[f"violations_{kind}"].fillna(0) > 0).sum()) for kind in KINDS
    }
    worst: dict[str, dict[str, Any]] = {}
    for name in WORST_METRICS:
        values = frame[name].dropna() if len(frame) else frame[name]
        if values.empty:
            continue
        index = values.idxmin() if name in WORST_IS_LOWEST else values.idxmax()
        worst[name] = {"case": frame.at[index, "case"], "value": float(values[index])}
    passed = int(verdicts.get(Verdict.PASS.value, 0))
    return {
        "scenario": scenario.name,
        "cases": total,
        "done": len(frame),
        "passed": passed,
        "failed": int(verdicts.get(Verdict.FAIL.value, 0)),
        "not_flyable": int(verdicts.get(Verdict.NOT_FLYABLE.value, 0)),
        "errors": int(verdicts.get(Verdict.ERROR.value, 0)),
        "interrupted": interrupted,
        "ok": passed == total and not interrupted,
        "failed_by_kind": {k: n for k, n in failed_by_kind.items() if n},
        "worst": worst,
    }


def _write_case_files(out_dir: Path, case: Case, files: dict[str, bytes]) -> None:
    """``cases/ID/`` appears whole: written beside it, then renamed into place."""
    final = out_dir / CASES_DIR / case.id
    tmp = final.with_name(f".{case.id}.{os.getpid()}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        for name, data in files.items():
            (tmp / name).write_bytes(data)
        shutil.rmtree(final, ignore_errors=True)
        tmp.rename(final)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_results(
    out_dir: Path, scenario: Scenario, rows: list[Row], total: int, interrupted: bool
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """results.csv, results.parquet, summary.json and report.html, each whole or not at all."""
    from .campaign_report import write_campaign_report

    frame = rows_frame(rows)
    summary = summarize(scenario, frame, total, interrupted)
    with atomic_output(out_dir / "results.csv") as tmp:
        frame.to_csv(tmp, index=False)
    with atomic_output(out_dir / "results.parquet") as tmp:
        frame.to_parquet(tmp, index=False)
    write_json(out_dir / "summary.json", summary)
    write_campaign_report(scenario, frame, summary, out_dir / "report.html")
    return frame, summary
