"""Terrain: what a DEM costs. A 3601 x 3601 tile of 1-arcsecond posts (an SRTM/Copernicus
tile's shape, about 30 m) loads in <= 1 s through the corridor's window; a 40 km flight over it
above the ground costs <= 10 % more wall time than the same flight over flat ground.

Run from the repository root: ``python -m bench.terrain [-o bench/results/terrain.txt]``. The
tile is synthetic (rolling hills with 30 m-scale roughness), written by rasterio to a temporary
folder: nothing is downloaded. The route is the bundled ``powerline`` scenario's (39.8 km),
planned once over flat ground and flown both ways. Each flight is ``fitl fly`` as a user runs
it, a whole process (the scenario's load with the DEM, the flight, its log writer); the two
alternate, the fastest of ``--rounds`` of each kept (the machine is shared), with the CPU time
of the process and its children (which a busy machine inflates least). The reference for the load is
reading the whole tile's band with rasterio, which a window read must beat. Last, where the
terrain flight's extra CPU time goes: each stage it adds, timed alone in this process (CPU
time, fastest of ``--rounds``), rasterio's import in a fresh interpreter.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from bench._common import emit
from flightsim.loop import LOG_BATCH
from scenarios import Scenario, bundled_scenarios, load_scenario

TILE_POSTS = 3601
LOAD_TARGET_S = 1.0
FLIGHT_TARGET_RATIO = 1.10


def write_tile(path: Path) -> None:
    """A synthetic one-degree tile, lon 77-78, lat 12.5-13.5 (the corridor crosses lat 13),
    posts on whole arcseconds."""
    import rasterio
    from rasterio.transform import from_origin

    step = 1.0 / (TILE_POSTS - 1)
    lon = 77.0 + step * np.arange(TILE_POSTS)
    lat = 13.5 - step * np.arange(TILE_POSTS)
    glon, glat = np.meshgrid(lon, lat)
    rng = np.random.default_rng(0)
    # 30 m of relief over 6 km (a 3 % slope at most: a c172 climbs it) and 2 m of roughness
    z = 800.0 + 30.0 * np.sin(glon * 2 * np.pi / 0.055) * np.cos(glat * 2 * np.pi / 0.06)
    z += rng.normal(0.0, 1.0, z.shape)
    with rasterio.open(
        path, "w", driver="GTiff", width=TILE_POSTS, height=TILE_POSTS, count=1,
        dtype="float32", crs="EPSG:4326", nodata=-32768.0,
        transform=from_origin(77.0 - step / 2, 13.5 + step / 2, step, step),
    ) as ds:  # fmt: skip
        ds.write(z.astype(np.float32), 1)


def scenario_over(folder: Path, tile: Path | None) -> Path:
    """The bundled powerline scenario, over ``tile`` above the ground (or flat, as bundled)."""
    text = bundled_scenarios()["powerline"].read_text(encoding="utf-8")
    if tile is not None:
        text = text.replace("altitude_m = 150", 'altitude_m = 150\naltitude_ref = "agl"', 1)
        text += f'\n[terrain]\nfile = "{tile.name}"\n'
    path = folder / ("terrain.toml" if tile else "flat.toml")
    path.write_text(text, encoding="utf-8")
    return path


def load_cold(path: Path):
    from scenarios.terrain import _load_cached

    _load_cached.cache_clear()
    return load_scenario(path)


def run(rounds: int) -> list[str]:
    import rasterio

    from logs import check_log, read_log

    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        tile = folder / "tile.tif"
        write_tile(tile)
        flat_path, terrain_path = scenario_over(folder, None), scenario_over(folder, tile)

        def whole_tile() -> None:
            with rasterio.open(tile) as ds:
                ds.read(1)

        load_s, whole_s = [], []
        for _ in range(rounds):
            t0 = time.perf_counter()
            over = load_cold(terrain_path)
            load_s.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            whole_tile()
            whole_s.append(time.perf_counter() - t0)
        grid = over.terrain.grid
        route = folder / "route.geojson"
        fitl("plan", str(flat_path), "-o", str(route))

        def flight(path: Path, name: str) -> tuple[float, float]:
            """`fitl fly` as a user runs it: (wall s, CPU s of it and its children)."""
            return fitl("fly", str(path), "--route", str(route), "-o", str(folder / name))

        flight(flat_path, "warm.mcap")  # the page cache, JSBSim's files
        flat, hilly = [], []
        for _ in range(rounds):
            flat.append(flight(flat_path, "flat.mcap"))
            hilly.append(flight(terrain_path, "terrain.mcap"))
        fly_out = subprocess.run(
            [sys.executable, "-m", "fitl", "fly", str(terrain_path), "--route", str(route),
             "-o", str(folder / "terrain.mcap")], capture_output=True, text=True, check=True,
        ).stderr  # fmt: skip
        warnings = [line for line in fly_out.splitlines() if "terrain too steep" in line]
        log = read_log(folder / "terrain.mcap")
        checked = check_log(log)
        ground = over.terrain.height_m(log.state.x_m.to_numpy(), log.state.y_m.to_numpy())
        agl = log.state.alt_m.to_numpy() - ground
        km = float(checked.metrics["distance_m"] or 0.0) / 1000.0
        stages = stage_costs(terrain_path, route, rounds, log.state)
    best_load, best_flat, best_hilly = (
        min(load_s),
        min(f[0] for f in flat),
        min(h[0] for h in hilly),
    )
    ratio = best_hilly / best_flat
    cpu_flat, cpu_hilly = min(f[1] for f in flat), min(h[1] for h in hilly)
    cpu_ratio = cpu_hilly / cpu_flat
    return [
        f"# bench/terrain.py  python {platform.python_version()}  rasterio {rasterio.__version__}"
        f"  {platform.machine()}  {os.cpu_count()} cpus (shared; fastest of {rounds}; load"
        f" average {load_before:.1f} before, {os.getloadavg()[0]:.1f} after)",
        f"# a synthetic {TILE_POSTS} x {TILE_POSTS} EPSG:4326 tile of 1-arcsecond posts (float32,"
        f" {tile_mb(TILE_POSTS)} MB), the powerline scenario's 39.8 km corridor in it",
        "",
        "## loading the DEM (the scenario's load, its DEM cache cleared)",
        f"window read + reprojection: {best_load:.3f} s  (target <= {LOAD_TARGET_S:g} s:"
        f" {'PASS' if best_load <= LOAD_TARGET_S else 'FAIL'})",
        f"  local grid {grid.shape[1]} x {grid.shape[0]} posts {grid.post_m:.1f} m apart"
        f" ({grid.heights_m.size / TILE_POSTS**2:.0%} of the tile's posts)",
        f"reading the whole tile's band (the reference): {min(whole_s):.3f} s",
        "",
        "## a 40 km flight, `fitl fly` as a whole process, over the tile above the ground and flat",
        f"flat:    {best_flat:.2f} s",
        f"terrain: {best_hilly:.2f} s  ({km:.1f} km flown; altitude_ref agl, terrain following,"
        " lines of sight to 4 stations)",
        f"wall ratio: {ratio:.3f}  (target <= {FLIGHT_TARGET_RATIO:.2f}:"
        f" {'PASS' if ratio <= FLIGHT_TARGET_RATIO else 'FAIL'})",
        f"CPU time, flat / terrain: {cpu_flat:.2f} / {cpu_hilly:.2f} s, ratio {cpu_ratio:.3f}"
        f" ({'PASS' if cpu_ratio <= FLIGHT_TARGET_RATIO else 'FAIL'}; the process and its log"
        " writer: what a busy machine inflates least)",
        f"the rounds' own ratios, median: wall {paired(flat, hilly, 0):.3f}, CPU"
        f" {paired(flat, hilly, 1):.3f} (each round's flights back to back: what the fastest"
        " of each may pair from different moments of a busy machine)",
        "every round, wall (CPU) s, flat / terrain: "
        + ", ".join(
            f"{f[0]:.2f} ({f[1]:.2f}) / {h[0]:.2f} ({h[1]:.2f})"
            for f, h in zip(flat, hilly, strict=True)
        ),
        f"terrain warnings: {len(warnings)}" + (f" (first: {warnings[0]})" if warnings else ""),
        f"the terrain flight: {agl.min():.0f}-{agl.max():.0f} m above the ground (asked 150 m),"
        f" ground {np.nanmin(ground):.0f}-{np.nanmax(ground):.0f} m MSL; its check:"
        f" {'clean' if checked.ok else sorted({v.kind.value for v in checked.violations})}",
        "",
        "## where the terrain flight's extra CPU time goes (each stage alone, CPU s)",
        *(f"{name}: {cpu_s:.3f}" for name, cpu_s in stages),
        f"sum: {sum(c for _, c in stages):.3f}  (the whole processes' difference above:"
        f" {cpu_hilly - cpu_flat:.3f})",
    ]


def stage_costs(
    terrain_path: Path, route_path: Path, rounds: int, state: pd.DataFrame
) -> list[tuple[str, float]]:
    """(stage, fastest CPU s of ``rounds``) of what flying over the DEM adds to ``fitl fly``,
    each timed alone here with the caches it fills cleared; ``state``: the flight's /state."""
    from routes import load_route, verify_route
    from scenarios import parse_scenario
    from scenarios.coverage import _terrain_hole_cells
    from scenarios.line_of_sight import station_horizon
    from scenarios.terrain import _sha256_cached, file_sha256

    def best(fn: Callable[[], object], *caches: Any) -> float:
        times = []
        for _ in range(rounds):
            for cache in caches:
                cache.cache_clear()
            t0 = time.process_time()
            fn()
            times.append(time.process_time() - t0)
        return min(times)

    imports = (
        "import time, numpy, shapely, pyproj; t = time.process_time();"
        " import rasterio, rasterio.warp, rasterio.features; print(time.process_time() - t)"
    )
    import_s = min(
        float(subprocess.run([sys.executable, "-c", imports], capture_output=True, text=True,
                             check=True).stdout)
        for _ in range(rounds)
    )  # fmt: skip
    over = load_scenario(terrain_path)
    dem = Path(over.terrain.file)
    route = load_route(route_path, over).waypoints_m[:, :2]
    x, y, alt = (state[c].to_numpy() for c in ("x_m", "y_m", "alt_m"))
    data = over.to_dict()
    mb = len(json.dumps(data)) / 1e6

    flat = flat_like(over)
    folder = terrain_path.parent
    updates = len(state)  # (the log's 10 Hz: the guidance rate is about the same)

    def holes() -> None:
        verify_route(over, route)

    def links(scenario: Scenario) -> float:
        return best(lambda: batched_links(scenario, x, y, alt))

    return [
        ("rasterio's import (GDAL's libraries; a fresh interpreter)", import_s),
        ("the DEM's window read and reprojection, its gaps checked (the digest cached)",
         best(lambda: load_cold(terrain_path))),
        ("the DEM file's sha256", best(lambda: file_sha256(dem), _sha256_cached)),
        ("the route check's coverage holes over terrain (the stations' horizons in them)",
         best(holes, _terrain_hole_cells, station_horizon) - best(holes)),
        (f"the log's lines of sight, every sample to each station, in batches of {LOG_BATCH}",
         links(over) - links(flat)),
        (f"the log's /scenario with the grid ({mb:.1f} MB of JSON): Scenario.to_dict",
         best(over.to_dict) - best(flat.to_dict)),
        (f"  the writer's parse-back check of it ({best(lambda: parse_scenario(data)):.3f} s),"
         " its JSON and its zstd chunk (a log of it alone)",
         best(lambda: scenario_log(over, folder)) - best(lambda: scenario_log(flat, folder))),
        (f"the terrain-following demand: its profile, and {updates} lookups (one a guidance"
         " update)", best(lambda: follow_updates(over, route, updates))),
    ]  # fmt: skip


def follow_updates(scenario: Scenario, route: np.ndarray, updates: int) -> None:
    """The terrain-following demand of ``route`` (at the mission's height above the ground),
    looked up ``updates`` times evenly along it, as the autopilot does."""
    from flightsim.terrain_following import terrain_profile

    wp = np.column_stack([route, np.full(len(route), scenario.mission.altitude_m)])
    profile = terrain_profile(scenario.terrain, wp, 0.06, 0.04)  # (c172x-like gradients)
    leg_m = np.hypot(*np.diff(route, axis=0).T)
    starts = np.concatenate([[0.0], np.cumsum(leg_m)])
    s = np.linspace(0.0, starts[-1], updates)
    legs = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(leg_m) - 1)
    at = profile.at
    for leg, along, length in zip(legs.tolist(), (s - starts[legs]).tolist(),
                                  leg_m[legs].tolist(), strict=True):  # fmt: skip
        at(leg, along, length)


def batched_links(scenario: Scenario, x: np.ndarray, y: np.ndarray, alt: np.ndarray) -> None:
    """The link budget of a flight's samples, batch by batch as the log writer takes them."""
    from scenarios.link import link_at

    for lo in range(0, x.size, LOG_BATCH):
        link_at(scenario, x[lo : lo + LOG_BATCH], y[lo : lo + LOG_BATCH], alt[lo : lo + LOG_BATCH])


def scenario_log(scenario: Scenario, folder: Path) -> None:
    """A log holding only ``scenario``'s /scenario, closed: what the writer does with it."""
    from logs import FlightLogWriter

    with FlightLogWriter(folder / "scenario-only.mcap") as log:
        log.write_scenario(scenario.to_dict())


def flat_like(scenario: Scenario) -> Scenario:
    """``scenario`` over flat ground (its link budget without lines of sight)."""
    return dataclasses.replace(scenario, terrain=None)


def paired(flat: list[tuple[float, float]], hilly: list[tuple[float, float]], k: int) -> float:
    """The median over rounds of terrain / flat, of wall (``k`` 0) or CPU (1) time."""
    return float(np.median([h[k] / f[k] for f, h in zip(flat, hilly, strict=True)]))


def fitl(*args: str) -> tuple[float, float]:
    """Run ``python -m fitl ARGS``: (wall s, CPU s of it and its children)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "fitl", *args], check=True, capture_output=True)
    wall_s = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_s = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall_s, cpu_s


def tile_mb(posts: int) -> int:
    return round(posts * posts * 4 / 1e6)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", type=Path, help="also write the results to this file")
    ap.add_argument("-r", "--rounds", type=int, default=3)
    args = ap.parse_args()
    emit(run(args.rounds), args.output)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
