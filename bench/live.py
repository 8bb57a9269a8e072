"""The live view's cost and pace: `fitl fly --live` against the same flight without it.

Run from the repository root: ``python -m bench.live [-o bench/results/live.txt]``. One
3.3 km route (conftest's FLYABLE scenario, start to goal, 82 s of flight), flown by the
command line in a process of its own, with a Foxglove WebSocket client (``websockets``,
tests/foxglove_client.py) in this one reading everything:

- serving at full speed (``--live 0 --realtime 0``, a client reading) against no server: the
  whole command's wall time (best of five each, interleaved, in one run: a ratio);
- pacing: a flight at ``--realtime F`` should take 82 s / F of flight; its reported wall time
  against that, for a few F (the excess: loading JSBSim, the envelope check's start, closing
  the log, which an unpaced flight's wall time includes too);
- delivery: each ``/aircraft/state`` message's arrival against its due time (its ``t_s`` / F
  from the flight's start), as the spread above the earliest (the paced batches are 0.2 s of
  wall time each, so most of it is batching, by design);
- the logs: every paced and served flight's log compared byte for byte with the unpaced one.
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path[0] = str(Path(__file__).resolve().parent.parent)

from bench._common import emit  # noqa: E402
from tests.conftest import FLYABLE_TOML  # noqa: E402
from tests.foxglove_client import LiveClient  # noqa: E402

ROUTE = """{"type": "FeatureCollection", "features": [{"type": "Feature",
 "properties": {"kind": "route"}, "geometry": {"type": "LineString", "coordinates": [
 [10.002, 49.9985, 150.0], [10.048, 49.9985, 150.0]]}}]}"""
REPEATS = 5
WALL = re.compile(r"([0-9.]+) s simulated, .* ([0-9.]+) s wall\)")


def _fly(
    work: Path, name: str, *flags: str, client: bool
) -> tuple[float, float, float, list[float]]:
    """One flight: (simulated s, its wall s as it reports it, the whole command's wall s, the
    arrival offsets of /aircraft/state, s)."""
    out = work / f"{name}.mcap"
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "fitl", "fly", str(work / "s.toml"), "--route",
         str(work / "route.geojson"), "-o", str(out), *flags],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    offsets: list[float] = []
    if client:
        assert proc.stderr is not None
        url = next(m.group(0) for line in proc.stderr if (m := re.search(r"ws://\S+", line)))
        c = LiveClient(url)
        c.read_until_advertised({"/aircraft/state"})
        c.subscribe_all()
        factor = float(flags[flags.index("--realtime") + 1])
        while True:
            try:
                frame = c.ws.recv(timeout=120)
            except Exception:
                break
            now = time.monotonic()
            before = len(c.got.messages.get("/aircraft/state", []))
            c._handle(frame)
            state = c.got.messages.get("/aircraft/state", [])
            if len(state) > before and factor > 0:
                t_s = json.loads(state[-1][1])["t_s"]
                offsets.append(now - t_s / factor)
    stdout, stderr = proc.communicate(timeout=300)
    whole_s = time.perf_counter() - t0
    assert proc.returncode == 0, stderr
    found = WALL.search(stdout)
    assert found, stdout
    return float(found.group(1)), float(found.group(2)), whole_s, offsets


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=Path, help="also write the results here")
    args = parser.parse_args()
    lines = [
        "# bench/live.py: `fitl fly --live` (foxglove-sdk server, one websockets client)",
        f"# {platform.platform()}, Python {platform.python_version()}",
    ]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        (work / "s.toml").write_text(FLYABLE_TOML, encoding="utf-8")
        (work / "route.geojson").write_text(ROUTE, encoding="utf-8")
        plain, served = [], []
        for i in range(REPEATS):  # interleaved: the machine's load hits both alike
            sim_s, _, whole_s, _ = _fly(work, f"plain{i}", client=False)
            plain.append(whole_s)
            flags = ("--live", "0", "--realtime", "0")
            served.append(_fly(work, f"served{i}", *flags, client=True)[2])
        reference = (work / "plain0.mcap").read_bytes()
        lines += [
            f"flight: {sim_s:.1f} s simulated, 3.3 km (c172x at 120 Hz, log at 10 Hz)",
            f"unpaced, no server:            {min(plain):6.2f} s wall, the whole command"
            f" (best of {REPEATS})",
            f"unpaced, served to a client:   {min(served):6.2f} s wall, the whole command"
            f" (best of {REPEATS}); ratio {min(served) / min(plain):.2f}",
        ]
        same = all((work / f"served{i}.mcap").read_bytes() == reference for i in range(REPEATS))
        for factor in (10.0, 40.0):
            flags = ("--live", "0", "--realtime", f"{factor:g}")
            sim_s, wall_s, _, offsets = _fly(work, f"paced{factor:g}", *flags, client=True)
            due_s = sim_s / factor
            late = np.array(offsets) - min(offsets)
            same &= (work / f"paced{factor:g}.mcap").read_bytes() == reference
            lines.append(
                f"--realtime {factor:>3g}: {wall_s:6.2f} s wall for {due_s:6.2f} s due"
                f" ({wall_s - due_s:+.2f} s: setup and end, paced or not); arrival after due,"
                " above the earliest:"
                f" median {np.median(late):.3f} s, 99th percentile"
                f" {np.percentile(late, 99):.3f} s, max {late.max():.3f} s"
                f" ({len(offsets)} /aircraft/state messages)"
            )
        lines.append(f"every served and paced log byte for byte the unpaced one: {same}")
    emit(lines, args.output)


if __name__ == "__main__":
    main()
