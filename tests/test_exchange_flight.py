"""QGroundControl's own ArduPlane SITL plan, flown (issue 15): with --skip-unsupported every item
is handled, and what remains (a relative waypoint, an AMSL one, a loiter to altitude, two more
relative ones) flies in JSBSim at the altitudes home's 584 m AMSL gives them."""

from __future__ import annotations

from pathlib import Path

import pytest

from fitl.cli import main
from logs import check_log, read_log

from .test_exchange import SITL_SCENARIO, shared_plan


@pytest.mark.slow
def test_qgc_sitl_plan_flies_with_skip_unsupported(tmp_path: Path, capsys) -> None:
    plan = shared_plan()
    out = tmp_path / "flight.mcap"
    code = main(["fly", str(SITL_SCENARIO), "--route", str(plan), "--skip-unsupported",
                 "-o", str(out)])  # fmt: skip
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "goal_reached" in captured.out
    warnings = [line for line in captured.err.splitlines() if line.startswith("warning: ")]
    item_lines = [w for w in warnings if f"{plan}: item " in w]
    assert len(item_lines) == 9  # every item but the plain AMSL waypoint (item 3)
    assert sum(": skipped: " in w for w in item_lines) == 5
    assert sum(": applied: " in w for w in item_lines) == 4
    # the route from elsewhere breaks fitl's turn limit and the loiter its shortest leg: said
    assert any("route check: turn of" in w for w in warnings)
    log = read_log(out)
    route = next(f for f in log.route["features"] if f["properties"].get("kind") == "route")
    # 4 waypoints and item 6's way round its circle (18 vertices: under one turn)
    assert len(route["geometry"]["coordinates"]) == 22
    alt = log.frames["/aircraft/state"]["alt_m"]
    # flown at AMSL altitudes from home's 584 m: 704 m at the start, up to item 3's 784 m,
    # down on the way to item 6's loiter at 664 m and on to 624 m at the goal
    assert alt.iloc[0] == pytest.approx(704.0, abs=5.0)
    assert alt.max() == pytest.approx(784.0, abs=15.0)
    assert alt.iloc[-1] == pytest.approx(624.0, abs=15.0)
    report = check_log(log)
    kinds = {v.kind.value for v in report.violations}
    assert "altitude" not in kinds and "loss_of_control" not in kinds and "incomplete" not in kinds
