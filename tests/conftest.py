"""Shared fixtures: small scenario files written on the fly."""

from __future__ import annotations

import dataclasses
import gc
import os
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest


def _rewrite_the_tests_asserts_only() -> None:
    """pytest rewrites the asserts of every module of every distribution with a pytest11 entry
    point: hypothesis, xdist, and fitl's own (all of scenarios, planner, logs, flightsim and
    fitl), some 160 modules. With PYTHONDONTWRITEBYTECODE set (as on this machine) it cannot
    cache them, so each run parsed, rewrote and compiled them all again: 0.8 s of CPU before
    the first test. Their asserts gain nothing from it; the tests' own (test_*.py, conftest.py)
    are still rewritten. pytest has no public switch for this, hence its hook's own set of
    marked names, left alone should a later pytest not have it."""
    for finder in sys.meta_path:
        marked = getattr(finder, "_must_rewrite", None)
        if type(finder).__name__ == "AssertionRewritingHook" and isinstance(marked, set):
            marked.clear()
            cache = getattr(finder, "_marked_for_rewrite_cache", None)
            if isinstance(cache, dict):
                cache.clear()


_rewrite_the_tests_asserts_only()  # before hypothesis and the stages are imported

# pytester's in-process runs drop the modules first imported inside them, and pyarrow keeps a
# registry that refuses pandas' arrow extension types when pandas is imported a second time
# (ArrowKeyError: pandas.period already defined): so they are imported before any such run
import pandas.core.arrays.arrow.extension_types  # noqa: E402, F401
from hypothesis import settings  # noqa: E402

from scenarios.model import Scenario  # noqa: E402

pytest_plugins = ["pytester"]  # the pytest plugin is tested the way pytest tests its own


def _freeze_what_lives_on() -> None:
    """Collect the garbage, then move every object still alive out of the cyclic collector's
    reach (:func:`gc.freeze`). The suite's heap is mostly modules, classes and functions
    (numpy, pandas, plotly, numba, JSBSim's bindings, hypothesis: some 270,000 objects) that
    live until the process ends, and each full collection walked them all again: 4 s of a
    40 s quick run went to the collector, 3.6 s of it to those full collections. Frozen at
    each module boundary (after the module's fixtures are torn down), the collector walks
    only what the tests made since; nothing a test makes is frozen while it runs."""
    gc.collect()
    gc.freeze()


def pytest_collectreport(report: pytest.CollectReport) -> None:
    _freeze_what_lives_on()  # each test module's imports, as they are collected


@pytest.hookimpl(wrapper=True)
def pytest_runtest_teardown(item: pytest.Item, nextitem: pytest.Item | None) -> Iterator[None]:
    try:
        return (yield)
    finally:
        module = getattr(item, "module", None)
        if nextitem is None or getattr(nextitem, "module", None) is not module:
            _freeze_what_lives_on()  # what a module imported lazily (plotly on a first page)


# Property tests take their number of examples from the profile, not from their decorators
# (a test fixes its own only where its sample is the point):
# - "dev", the default: 20 examples each, new ones every run, so that `pytest -m "not slow"`
#   stays quick and still explores over many runs;
# - "ci" (`--hypothesis-profile=ci`, as .ci/run passes it, or CI set in the environment): 200
#   examples each, the same ones every run, so a red CI is a reproducible finding, never luck.
settings.register_profile("dev", max_examples=20, deadline=None)
settings.register_profile("ci", max_examples=200, derandomize=True, deadline=None)
settings.load_profile("ci" if os.environ.get("CI") else "dev")

# A 3.6 km east-west line in Germany; start and goal ~167 m south of it, inside [50, 300] m.
BASE_TOML = """\
name = "unit"
crs = "EPSG:4326"

[infrastructure]
line = [[10.0, 50.0], [10.05, 50.0]]
row_m = 50
dof_m = 300

[mission]
start = [10.002, 49.9985]
goal = [10.048, 49.9985]

[aircraft]
model = "c172x"
"""

# BASE_TOML at 40 m/s: a shorter flight, and well inside the c172x's envelope (its estimated
# stall in a 30-degree bank is 29 m/s; the default 30 m/s flies, but with little margin)
FLYABLE_TOML = BASE_TOML.replace(
    "goal = [10.048, 49.9985]\n", "goal = [10.048, 49.9985]\nairspeed_mps = 40\n"
)


@pytest.fixture
def write_scenario(tmp_path: Path):
    """write_scenario(text, name="s.toml", **files) -> path; extra kwargs become side files."""

    def write(text: str = BASE_TOML, name: str = "s.toml", **files: str) -> Path:
        for file_name, content in files.items():
            (tmp_path / file_name.replace("__", ".")).write_text(content, encoding="utf-8")
        path = tmp_path / name
        path.write_text(text, encoding="utf-8")
        return path

    return write


@pytest.fixture(scope="session")
def powerline_waypoints_m() -> np.ndarray:
    """The bundled powerline scenario's planned route (its waypoints, m), planned once: the
    planner takes half a second over its 40 km. Read only."""
    from planner import plan
    from scenarios import load_scenario, resolve_scenario

    waypoints_m = plan(load_scenario(resolve_scenario("powerline"))).waypoints_m.copy()
    waypoints_m.flags.writeable = False
    return waypoints_m


@pytest.fixture(scope="session")
def clean_flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One real, clean flight of FLYABLE_TOML, made once: a folder with ``scenario.toml``,
    ``route.geojson`` and ``flight.mcap`` (a few seconds of JSBSim). Treat it as read only:
    copy a file before damaging it."""
    from .hostile import make_clean_flight

    return make_clean_flight(tmp_path_factory.mktemp("clean-flight"))


@pytest.fixture(scope="session", autouse=True)
def envelope_checks_run_once() -> Iterator[None]:
    """Each distinct :func:`flightsim.check_envelope` runs once in this process (20 s and more of
    JSBSim flying each, 0.1-2 s of wall time; the suite asks many of them more than once: the
    same aircraft and mission in several tests, and every campaign's check of each aircraft).
    The check is deterministic, and its Envelope frozen, so a repeat gets the first answer.

    Keyed by all of check_envelope's inputs, the scenario's ``[validation]`` table set aside:
    the check never reads it (a campaign applies each condition to the scenario before it
    flies), and the sweep tests differ in little else. :func:`flightsim.fly` is untouched: it
    imports the check by name, and every flight is checked afresh. A run whose tests import
    nothing of flightsim does not load it here."""
    if "flightsim" not in sys.modules:
        yield
        return
    import flightsim.envelope as envelope
    import flightsim.loop  # noqa: F401  (first: fly() must bind the real check, not this one)
    from scenarios.model import Validation

    checked = envelope.begin_envelope_check
    answers: dict[tuple[object, ...], envelope.Envelope] = {}

    def check_once(
        scenario: Scenario,
        aircraft_model: str | None,
        aircraft_dir: Path | None,
        altitude_m: float | None,
    ) -> envelope.EnvelopeCheck:
        key = (
            dataclasses.replace(scenario, validation=Validation()),
            aircraft_model,
            aircraft_dir,
            altitude_m,
        )
        if key not in answers:
            answers[key] = checked(scenario, aircraft_model, aircraft_dir, altitude_m).result()
        return envelope.EnvelopeCheck(answers[key])  # done: check_envelope takes its result

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(envelope, "begin_envelope_check", check_once)
        yield
