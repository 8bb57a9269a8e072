"""fitl run --repair: plan, sweep, learn local constraints from the failures, plan again."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from fitl.cli import main

EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "repair"


def _rounds(out: Path) -> list[dict[str, str]]:
    with (out / "rounds.csv").open(encoding="utf-8") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow  # two rounds of 12 flights of 4 km
def test_the_70_m_corridor_is_repaired_in_two_rounds_the_same_every_time(
    tmp_path: Path, capsys
) -> None:
    outs = []
    for name in ("a", "b"):
        out = tmp_path / name
        assert main(["run", str(EXAMPLES / "bend70.toml"), "--repair", "--rounds", "4",
                     "-o", str(out), "--workers", "2"]) == 0  # fmt: skip
        outs.append(out)
    said = capsys.readouterr().out
    # a 16 m margin from the ROW at the bend, and a smaller turn there: the envelope's other
    # winds push the route the other way, so this margin may take only half the room
    assert "+ turns <= 20.8 deg at km 1.6-2.4, 16.0 m from the ROW there" in said
    assert "OK: every case clean" in said
    rounds = _rounds(outs[0])
    assert len(rounds) == 2
    # round 1 fails in one case, at the ROW, and the bound it adds is what fixes it
    assert (rounds[0]["failed"], rounds[0]["failed_row"], rounds[0]["constraints_added"]) == (
        "1", "1", "1"
    )  # fmt: skip
    assert float(rounds[0]["worst_margin_m"]) < 0 < float(rounds[1]["worst_margin_m"])
    assert rounds[1]["failed"] == "0"
    route = json.loads((outs[0] / "route.geojson").read_text())
    assert route["features"][0]["properties"]["repair_round"] == 2
    summary = json.loads((outs[0] / "sweep" / "summary.json").read_text())
    assert summary["ok"] and summary["passed"] == 12
    for name in ("route.geojson", "rounds.csv", "report.html"):
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes(), name
    page = (outs[0] / "report.html").read_text()
    assert "round 1: 1 of 12 failed" in page and "round 2: 0 of 12 failed (kept)" in page


@pytest.mark.slow  # three rounds of 24 flights of 6 km
def test_eight_wind_directions_are_repaired_by_a_smaller_turn_at_the_one_bend(
    tmp_path: Path,
) -> None:
    import fitl

    result = fitl.repair(EXAMPLES / "s-bend70-8dirs.toml", out_dir=tmp_path, rounds=4, workers=2)
    assert result.ok, result
    rounds = _rounds(tmp_path)
    assert len(rounds) <= 4 and rounds[-1]["failed"] == "0"
    assert int(rounds[0]["failed_row"]) >= 1 and "turns <=" in rounds[0]["constraints"]
    limits = result.best.constraints.turn_limits
    assert limits, result.best.constraints
    for limit in limits:  # at the first bend (km 2.0), not the second (km 3.9)
        assert limit.from_m < 2000.0 < limit.to_m < 3000.0
        assert limit.max_turn_deg < 35.0
    margins = result.best.constraints.margins
    assert margins and all(m.from_m > 1500.0 and m.to_m < 3000.0 for m in margins)
    assert all(m.row_margin_m + m.dof_margin_m < 70.0 for m in margins)


@pytest.mark.slow  # one round of 12 flights
def test_a_corridor_narrower_than_the_tracking_error_ends_in_round_one(
    tmp_path: Path, capsys
) -> None:
    out = tmp_path / "narrow"
    code = main(["run", str(EXAMPLES / "narrow40.toml"), "--repair", "-o", str(out),
                 "--workers", "2"])  # fmt: skip
    said = capsys.readouterr().out
    assert code == 1
    assert len(_rounds(out)) == 1  # not a loop to 8
    assert (
        "the corridor (40 m) is narrower than the flown cross-track error" in said
        and "in 20 m/s from 270 deg" in said
    )
    # the best route is kept, valid under the scenario's own rules
    from planner import read_route, verify_route
    from scenarios import load_scenario

    sc = load_scenario(EXAMPLES / "narrow40.toml")
    assert verify_route(sc, read_route(out / "route.geojson", sc)[:, :2]) == []


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        (["--rounds", "3"], "--rounds: only with --repair"),
        (["--workers", "1"], "--workers: only with --repair"),
        (["--repair", "--wind", "5@90"], "--wind: --repair flies the conditions"),
        (["--repair", "--rounds", "0"], "--rounds"),
        (["--repair", "--address", "auto"], "--address: only with --engine ray"),
        (["--repair", "--live", "8765"], "--live: one flight's"),
    ],
)
def test_bad_repair_flags_exit_2_before_anything_runs(
    tmp_path: Path, capsys, extra: list[str], expected: str
) -> None:
    out = tmp_path / "out"
    try:
        code = main(["run", str(EXAMPLES / "bend70.toml"), "-o", str(out), *extra])
    except SystemExit as e:  # argparse's own refusals
        code = e.code
    assert code == 2
    assert expected in capsys.readouterr().err
    assert not (out / "rounds.csv").exists()


def test_the_api_refuses_bad_rounds(tmp_path: Path) -> None:
    import fitl

    with pytest.raises(fitl.FitlError, match="rounds"):
        fitl.repair(EXAMPLES / "bend70.toml", out_dir=tmp_path, rounds=0)


@pytest.mark.slow  # one round of 12 flights, and the start of the second
def test_ctrl_c_keeps_the_best_round_so_far(tmp_path: Path) -> None:
    import fitl

    starts = []

    def stop_in_round_two(p) -> None:
        if p.done == 0:
            starts.append(p)
            if len(starts) == 2:  # the second sweep's first report: Ctrl-C
                raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        fitl.repair(EXAMPLES / "bend70.toml", out_dir=tmp_path, workers=2,
                    progress=stop_in_round_two)  # fmt: skip
    assert [r["round"] for r in _rounds(tmp_path)] == ["1"]
    route = json.loads((tmp_path / "route.geojson").read_text())
    assert route["features"][0]["properties"]["repair_round"] == 1
    assert "interrupted" in (tmp_path / "report.html").read_text()
