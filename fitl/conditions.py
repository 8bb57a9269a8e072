"""The conditions a route is validated in: the cases of a scenario's ``[validation]`` table.

One :class:`Condition` is one flight: aircraft model, wind (speed and the compass direction it
blows from), turbulence severity and seed. :func:`conditions` expands the table (SPEC.md
``[validation]``) into cases, in a fixed order, so that ``fitl sweep`` and the pytest plugin
fly the same cases under the same ids:

- ``samples == 0``: the full grid, aircraft x wind speeds x directions x turbulence x seeds
  (the scenario's own ``[aircraft] model`` first, then ``validation.aircraft``).
- ``samples == N > 0``: N Monte Carlo draws of (speed, direction, turbulence seed), speed and
  direction uniform over the [min, max] of their lists, from a PCG64 generator seeded by
  ``seeds[0]``; each draw is flown for every aircraft and turbulence severity. Draws are
  rounded (0.01 m/s, 0.1 degree) so that a case's id says exactly what flew.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from scenarios.model import MAX_WIND_MPS, Scenario, Turbulence

SPEED_DECIMALS = 2  # Monte Carlo draws are rounded to 0.01 m/s ...
DIRECTION_DECIMALS = 1  # ... and 0.1 degree
MAX_DRAWN_SEED = 2**31 - 1  # JSBSim's turbulence seed is a C int


@dataclass(frozen=True)
class Condition:
    """One flight's conditions. ``wind_from_deg``: compass direction the wind blows FROM."""

    aircraft: str
    wind_mps: float
    wind_from_deg: float
    turbulence: Turbulence
    seed: int

    def __post_init__(self) -> None:
        if not self.aircraft:
            raise ValueError("aircraft must not be empty")
        if not (math.isfinite(self.wind_mps) and 0 <= self.wind_mps <= MAX_WIND_MPS):
            raise ValueError(f"wind_mps must be in [0, {MAX_WIND_MPS:g}], got {self.wind_mps}")
        if not (math.isfinite(self.wind_from_deg) and 0 <= self.wind_from_deg <= 360):
            raise ValueError(f"wind_from_deg must be in [0, 360], got {self.wind_from_deg}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")

    def fields(self) -> dict[str, str | float | int]:
        """The conditions as plain values (turbulence by name), as the sweep's rows and the
        pytest plugin's markers carry them."""
        return {
            "aircraft": self.aircraft,
            "wind_mps": self.wind_mps,
            "wind_from_deg": self.wind_from_deg,
            "turbulence": self.turbulence.value,
            "seed": self.seed,
        }

    @property
    def wind(self) -> str:
        """``SPEED@FROM_DEG`` as the command line writes it (``10@270``)."""
        return f"{self.wind_mps:g}@{self.wind_from_deg:g}"

    def case_id(self, *, with_aircraft: bool = True) -> str:
        """A readable, unique, file-name-safe id: ``wind=10@270,seed=0`` (turbulence only when
        not "none", aircraft when ``with_aircraft``)."""
        parts = [f"wind={self.wind}"]
        if self.turbulence is not Turbulence.NONE:
            parts.append(f"turbulence={self.turbulence.value}")
        parts.append(f"seed={self.seed}")
        if with_aircraft:
            parts.append(f"aircraft={_safe(self.aircraft)}")
        return ",".join(parts)

    def apply(self, scenario: Scenario) -> Scenario:
        """``scenario`` flown in these conditions (its ``[sim]`` and aircraft model replaced)."""
        sim = dataclasses.replace(
            scenario.sim,
            wind_mps=self.wind_mps,
            wind_from_deg=self.wind_from_deg,
            turbulence=self.turbulence,
            seed=self.seed,
        )
        aircraft = dataclasses.replace(scenario.aircraft, model=self.aircraft)
        return dataclasses.replace(scenario, sim=sim, aircraft=aircraft)


def case_ids(cases: Sequence[Condition]) -> list[str]:
    """The id of each case of one table, as ``fitl sweep`` (its ``cases/ID/`` folders, its rows)
    and the pytest plugin (``SCENARIO::ID``) both name them: the aircraft only when more than
    one model flies, and ``,n=2``, ``,n=3`` ... after a Monte Carlo draw that rounded to an
    earlier case (so every id is unique and stays a plain file name and URL path)."""
    with_aircraft = len({c.aircraft for c in cases}) > 1
    seen: set[str] = set()
    ids = []
    for case in cases:
        base = case.case_id(with_aircraft=with_aircraft)
        name = base
        for n in itertools.count(2):
            if name not in seen:
                break
            name = f"{base},n={n}"
        seen.add(name)
        ids.append(name)
    return ids


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", text)


def conditions(scenario: Scenario) -> list[Condition]:
    """Every case of ``scenario.validation``, in a fixed order (see the module docstring)."""
    v = scenario.validation
    models = list(dict.fromkeys((scenario.aircraft.model, *v.aircraft)))  # no model twice
    if v.samples == 0:
        grid = itertools.product(models, v.wind_mps, v.wind_from_deg, v.turbulence, v.seeds)
        return [Condition(m, s, d, t, k) for m, s, d, t, k in grid]
    rng = np.random.Generator(np.random.PCG64(v.seeds[0]))
    speeds = rng.uniform(min(v.wind_mps), max(v.wind_mps), v.samples)
    directions = rng.uniform(min(v.wind_from_deg), max(v.wind_from_deg), v.samples)
    seeds = rng.integers(0, MAX_DRAWN_SEED, v.samples, endpoint=True)
    draws = [
        (round(float(s), SPEED_DECIMALS), round(float(d), DIRECTION_DECIMALS), int(k))
        for s, d, k in zip(speeds, directions, seeds, strict=True)
    ]
    return [Condition(m, s, d, t, k) for m in models for (s, d, k) in draws for t in v.turbulence]
