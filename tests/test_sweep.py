"""Campaigns (fitl.campaign): cases, the local and Ray engines, crashing and hanging workers,
resume, the results folder. The slow tests fly real JSBSim flights of a 3.3 km route, or run a
campaign whose verdicts a cheaper test holds too (a hung worker waits out its timeout; the
not-flyable verdicts are the envelope check's and the plugin's; the Monte Carlo draws are
test_conditions'); the quick subset keeps a resumed, an interrupted and a refused campaign."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fitl.campaign import run_campaign, sweep
from fitl.campaign_cases import (
    COLUMNS,
    Case,
    CaseJob,
    CaseOutcome,
    Verdict,
    campaign_cases,
    fly_case,
    unflown_outcome,
)
from fitl.campaign_engines import Engine, ray_available
from fitl.campaign_results import rows_frame, summarize
from fitl.errors import UsageError
from planner import plan
from scenarios import Scenario, load_scenario, parse_scenario

from .conftest import BASE_TOML

# conftest's BASE_TOML (a 3.3 km route) at 40 m/s, well inside the c172x's envelope
SWEEP_TOML = BASE_TOML.replace("[aircraft]", "airspeed_mps = 40\n\n[aircraft]")
# ... with a video buffer a calm flight (82 s, 82 MB) fits in and a 10 m/s headwind (from the
# east: the route flies east) overflows: ~110 s of video at 1 MB/s
SMALL_BUFFER_TOML = SWEEP_TOML + "\n[storage]\ncapacity_mb = 95\n"

DOC = {
    "name": "campaign",
    "crs": "local",
    "origin": [10.0, 50.0],
    "infrastructure": {"line": [[0, 0], [5000, 0]], "row_m": 50, "dof_m": 300},
    "mission": {"start": [100, -150], "goal": [4900, -150], "airspeed_mps": 40},
    "aircraft": {"model": "c172x"},
}


def _job(validation: dict[str, object]) -> CaseJob:
    scenario = parse_scenario({**DOC, "validation": validation})
    return CaseJob(scenario, np.array([[100.0, -150.0], [4900.0, -150.0]]))


# -- runners that stand in for a flight to exercise the scheduler (module level: picklable) ----


def quick_runner(job: CaseJob, case: Case) -> CaseOutcome:
    outcome = unflown_outcome(case, Verdict.PASS, "")
    outcome.row["wall_time_s"] = 0.0
    return outcome


def misbehaving_runner(job: CaseJob, case: Case) -> CaseOutcome:
    """Dies on wind 5, hangs on wind 10, raises on wind 15, passes otherwise."""
    wind = case.condition.wind_mps
    if wind == 5:
        os.kill(os.getpid(), signal.SIGKILL)
    if wind == 10:
        time.sleep(3600)
    if wind == 15:
        raise RuntimeError("JSBSim said no")
    return quick_runner(job, case)


def short_timeout(job: CaseJob, case: Case) -> float:
    # the hanging case is stopped after a second; the others have all the time a loaded machine
    # may take to start their workers
    return 1.0 if case.condition.wind_mps == 10 else 60.0


# -- no flight: the scheduler, resume and the summary --------------------------------------------


@pytest.mark.slow
def test_a_dead_hung_or_raising_worker_fails_its_own_case_only(tmp_path: Path) -> None:
    job = _job({"wind_mps": [0, 5, 10, 15, 20], "wind_from_deg": [90]})
    t0 = time.monotonic()
    result = run_campaign(
        job, tmp_path, workers=2, runner=misbehaving_runner, timeout_s=short_timeout
    )
    assert time.monotonic() - t0 < 30
    by_wind = dict(zip(result.rows["wind_mps"], result.rows.to_dict("records"), strict=True))
    assert [by_wind[w]["verdict"] for w in (0, 20)] == ["pass", "pass"]
    assert by_wind[5]["verdict"] == "error" and "SIGKILL" in by_wind[5]["reason"]
    hung = by_wind[10]
    assert hung["verdict"] == "error" and "did not finish within 1 s" in hung["reason"]
    assert by_wind[15]["verdict"] == "error" and "JSBSim said no" in by_wind[15]["reason"]
    # the raising case keeps its traceback
    error_txt = tmp_path / by_wind[15]["report"]
    assert "RuntimeError: JSBSim said no" in error_txt.read_text()
    assert result.summary["errors"] == 3 and not result.ok
    assert not [p for p in tmp_path.glob("cases/.*")]  # no half-written case folder


@pytest.mark.slow
def test_a_rerun_resumes_and_flies_only_the_missing_and_the_errored(tmp_path: Path) -> None:
    job = _job({"wind_mps": [0, 15, 20], "wind_from_deg": [0, 90]})
    first = run_campaign(job, tmp_path, workers=2, runner=misbehaving_runner)
    assert first.summary["errors"] == 2  # the two wind-15 cases raised
    journal = (tmp_path / "journal.jsonl").read_text().splitlines()
    assert len(journal) == 6
    # drop the last finished case from the journal, as if the run had been killed there,
    # and cut a line in half, as a kill mid-write would
    (tmp_path / "journal.jsonl").write_text("\n".join(journal[:4]) + "\n" + journal[4][:30])
    kept = [json.loads(line)["row"] for line in journal[:4]]
    resumed = {r["case"]: r for r in kept if r["verdict"] != "error"}
    seen: list[tuple[int, int]] = []
    second = run_campaign(
        job,
        tmp_path,
        workers=2,
        runner=quick_runner,
        progress=lambda p: seen.append((p.done, p.total)),
    )
    # one call before any case (the resumed ones counted done), then one per case flown
    assert seen[0] == (len(resumed), 6)
    assert len(seen) - 1 == 6 - len(resumed)
    rows = second.rows.set_index("case")
    assert len(rows) == 6 and second.ok, second.summary  # the errored ones were flown again
    for case_id, row in resumed.items():  # resumed rows are the journal's, not new flights
        assert rows.at[case_id, "wall_time_s"] == row["wall_time_s"]
    lines = (tmp_path / "journal.jsonl").read_text().splitlines()
    assert len(lines) == 5 + 6 - len(resumed)  # the cut line stays cut; every new one whole
    assert sum(1 for line in lines if line.endswith("}}")) == 4 + 6 - len(resumed)


def test_a_folder_of_another_campaign_is_refused(tmp_path: Path) -> None:
    run_campaign(_job({"wind_mps": [0]}), tmp_path, workers=1, runner=quick_runner)
    other = _job({"wind_mps": [0]})
    other = CaseJob(other.scenario, other.waypoints_m + 1.0)  # another route
    with pytest.raises(UsageError, match="holds a sweep of another scenario or route"):
        run_campaign(other, tmp_path, workers=1, runner=quick_runner)


@pytest.mark.slow
def test_a_wind_at_or_above_the_airspeed_is_not_flown(tmp_path: Path) -> None:
    job = _job({"wind_mps": [39.99, 40, 55], "wind_from_deg": [0]})  # airspeed 40 m/s
    result = run_campaign(job, tmp_path, workers=1, runner=quick_runner)
    verdicts = dict(zip(result.rows["wind_mps"], result.rows["verdict"], strict=True))
    assert verdicts == {39.99: "pass", 40.0: "not_flyable", 55.0: "not_flyable"}
    reason = result.rows.set_index("wind_mps").at[40.0, "reason"]
    assert "at or above the mission airspeed 40 m/s" in reason


@pytest.mark.slow
def test_an_aircraft_that_cannot_fly_the_mission_is_not_flown(tmp_path: Path) -> None:
    job = _job({"wind_mps": [0, 5], "aircraft": ["ball"]})  # JSBSim's ball has no wing
    result = run_campaign(job, tmp_path, workers=1, runner=quick_runner)
    rows = result.rows.set_index("case")
    assert rows.loc["wind=0@270,seed=0,aircraft=c172x", "verdict"] == "pass"
    ball = rows[rows["aircraft"] == "ball"]
    assert len(ball) == 2 and (ball["verdict"] == "not_flyable").all()
    assert ball["reason"].str.startswith("aircraft ball: not an aircraft").all()
    assert result.summary["not_flyable"] == 2


def test_ctrl_c_writes_the_finished_cases_and_raises(tmp_path: Path) -> None:
    job = _job({"wind_mps": [0, 1, 2, 3], "wind_from_deg": [0]})

    def interrupt_after_two(p: object) -> None:
        if getattr(p, "done", 0) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_campaign(job, tmp_path, workers=1, runner=quick_runner, progress=interrupt_after_two)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["interrupted"] and summary["done"] == 2 and summary["cases"] == 4
    assert len(pd.read_csv(tmp_path / "results.csv")) == 2
    assert "Interrupted: 2 of 4 cases" in (tmp_path / "report.html").read_text()


@pytest.mark.slow
def test_a_monte_carlo_sweep_draws_the_same_cases_for_the_same_seed(tmp_path: Path) -> None:
    from fitl.condition_flags import override_validation

    base = parse_scenario(DOC)

    def drawn(seed: int) -> Scenario:
        return override_validation(base, wind=((2.0, 14.0), (0.0, 360.0)), seeds=(seed,), samples=6)

    # the cases a campaign flies, and those drawn again from the same and from another seed
    run = run_campaign(CaseJob(drawn(3), _job({}).waypoints_m), tmp_path, workers=2,
                       runner=quick_runner)  # fmt: skip
    first = run.rows["case"].tolist()
    again, other = ([c.id for c in campaign_cases(drawn(seed))] for seed in (3, 4))
    assert len(first) == len(set(first)) == 6
    assert first == again and first != other
    speeds = [float(c.split("=")[1].split("@")[0]) for c in first]
    assert all(2.0 <= v <= 14.0 for v in speeds)


@pytest.mark.slow
def test_the_envelope_page_shows_names_and_reasons_as_text(tmp_path: Path) -> None:
    job = _job({"wind_mps": [0, 50]})
    hostile = "<script>alert(1)</script> & <b>co</b>"
    job = CaseJob(dataclasses.replace(job.scenario, name=hostile), job.waypoints_m)
    run_campaign(job, tmp_path, workers=1, runner=quick_runner)
    page = (tmp_path / "report.html").read_text()
    body = page.split("<body>", 1)[1].split("<script", 1)[0]  # the page before the plots
    assert "&lt;script&gt;alert(1)&lt;/script&gt; &amp; &lt;b&gt;co&lt;/b&gt;" in body
    assert "<b>co</b>" not in page and "alert(1)</script>" not in page
    table = page.rsplit("</script>", 1)[1]  # the cases, after the plots
    assert "no headway into it" in table and "&lt;b&gt;" not in table  # the reason, as text


rows_strategy = st.lists(
    st.tuples(
        st.sampled_from(["pass", "fail", "not_flyable"]),
        st.floats(0, 50),
        st.floats(-20, 100),
        st.integers(0, 3),
    ),
    min_size=1,
    max_size=20,
)


@pytest.mark.slow
@settings(deadline=None)
@given(rows_strategy)
def test_the_summary_names_the_worst_case_of_each_metric(draws: list) -> None:
    cases = campaign_cases(parse_scenario({**DOC, "validation": {"seeds": list(range(20))}}))
    rows = []
    for case, (verdict, crosstrack, margin, n_row) in zip(cases, draws, strict=False):
        row = unflown_outcome(case, Verdict(verdict), "").row
        if verdict != "not_flyable":
            row.update(max_crosstrack_m=crosstrack, row_margin_m=margin, violations_row=n_row)
        rows.append(row)
    frame = rows_frame(rows)
    assert list(frame.columns) == list(COLUMNS)
    summary = summarize(cases[0].condition.apply(load_dummy()), frame, len(rows), False)
    flown = frame.dropna(subset=["max_crosstrack_m"])
    if flown.empty:
        assert "max_crosstrack_m" not in summary["worst"]
    else:
        assert summary["worst"]["max_crosstrack_m"]["value"] == flown["max_crosstrack_m"].max()
        worst_margin = summary["worst"]["row_margin_m"]
        assert worst_margin["value"] == flown["row_margin_m"].min()
        assert (
            frame.set_index("case").at[worst_margin["case"], "row_margin_m"]
            == (worst_margin["value"])
        )
    assert summary["passed"] + summary["failed"] + summary["not_flyable"] == len(rows)
    assert summary["failed_by_kind"].get("row", 0) == int((frame["violations_row"] > 0).sum())
    assert summary["ok"] == (summary["passed"] == len(rows))


def load_dummy():
    return parse_scenario(DOC)


def test_the_ray_engine_without_ray_is_one_clear_error(monkeypatch, tmp_path: Path) -> None:
    monkeypatch.setitem(__import__("sys").modules, "ray", None)  # what an uninstalled module is
    assert not ray_available()
    with pytest.raises(UsageError, match=r"Ray is not installed; pip install 'fitl\[ray\]'"):
        sweep(load_dummy(), [[100, -150], [4900, -150]], out_dir=tmp_path, engine="ray")
    assert not list(tmp_path.iterdir())  # nothing written


# -- slow: real flights ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_buffer(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, np.ndarray]:
    folder = tmp_path_factory.mktemp("small-buffer")
    path = folder / "s.toml"
    path.write_text(SMALL_BUFFER_TOML, encoding="utf-8")
    result = plan(load_scenario(path))
    return path, result.waypoints_m


FOUR_CASES = {"wind_mps": [0.0, 10.0], "wind_from_deg": [90.0, 270.0]}


def _four_case_scenario(path: Path):
    from scenarios.model import Validation

    scenario = load_scenario(path)
    return dataclasses.replace(
        scenario, validation=Validation(wind_mps=(0.0, 10.0), wind_from_deg=(90.0, 270.0))
    )


@pytest.mark.slow
def test_a_headwind_overflows_the_buffer_and_keeps_its_evidence(small_buffer, tmp_path) -> None:
    path, route = small_buffer
    result = sweep(_four_case_scenario(path), route, out_dir=tmp_path, workers=2)
    rows = result.rows.set_index("case")
    headwind = rows.loc["wind=10@90,seed=0"]
    assert headwind["verdict"] == "fail" and headwind["violations_storage_overflow"] == 1
    assert headwind["first_violation"] == "storage_overflow"
    assert headwind["duration_s"] > rows.loc["wind=0@90,seed=0", "duration_s"]
    assert (rows.drop(index=headwind.name)["verdict"] == "pass").all()
    case_dir = tmp_path / "cases" / headwind.name
    kept = sorted(p.name for p in case_dir.iterdir())
    assert kept == ["check.json", "flight.mcap", "report.html"]
    assert headwind["report"] == f"cases/{headwind.name}/report.html"
    assert len(list((tmp_path / "cases").iterdir())) == 1  # passing cases keep nothing
    assert result.summary["failed_by_kind"] == {"storage_overflow": 1}
    # the parquet table is the csv table
    csv = pd.read_csv(tmp_path / "results.csv", keep_default_na=False, na_values=[""])
    parquet = pd.read_parquet(tmp_path / "results.parquet")
    assert list(parquet.columns) == list(COLUMNS) == list(csv.columns)
    assert parquet["case"].tolist() == csv["case"].tolist()
    np.testing.assert_allclose(parquet["duration_s"], csv["duration_s"])
    page = (tmp_path / "report.html").read_text()
    assert 'href="cases/wind%3D10%4090%2Cseed%3D0/report.html"' in page
    assert "<script" in page and "https://" not in page.split("<body>")[1].split("<script")[0]


def _deterministic(frame: pd.DataFrame) -> str:
    return frame.drop(columns=["wall_time_s"]).to_csv(index=False)


@pytest.mark.slow
def test_a_case_flown_in_a_sweep_is_the_case_flown_alone(small_buffer, tmp_path) -> None:
    path, route = small_buffer
    scenario = _four_case_scenario(path)
    result = sweep(scenario, route, out_dir=tmp_path / "sweep", workers=2)
    job = CaseJob(scenario, route)
    alone = [fly_case(job, case).row for case in campaign_cases(scenario)]
    assert _deterministic(rows_frame(alone)) == _deterministic(result.rows)


@pytest.mark.slow
@pytest.mark.skipif(not ray_available(), reason="Ray is not installed (pip install 'fitl[ray]')")
def test_the_local_and_ray_engines_give_identical_rows(small_buffer, tmp_path) -> None:
    path, route = small_buffer
    scenario = _four_case_scenario(path)
    local = sweep(scenario, route, out_dir=tmp_path / "local", workers=2)
    ray = sweep(scenario, route, out_dir=tmp_path / "ray", engine=Engine.RAY, workers=2)
    assert len(local.rows) == 4 and local.summary["failed"] == 1
    assert _deterministic(local.rows) == _deterministic(ray.rows)
    local_csv = (tmp_path / "local" / "results.csv").read_text().splitlines()
    ray_csv = (tmp_path / "ray" / "results.csv").read_text().splitlines()
    # byte for byte but the last column, the wall time
    assert [line.rsplit(",", 1)[0] for line in local_csv] == [
        line.rsplit(",", 1)[0] for line in ray_csv
    ]
