"""What the checker finds (SPEC.md "Check report"): the kinds of violation, one violation,
the report on one log, and how they read as JSON and as text."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

from .chainage import km_span_text


class ViolationKind(Enum):
    ROW = "row"
    DOF = "dof"
    NO_FLY = "no_fly"
    STORAGE_OVERFLOW = "storage_overflow"
    LOSS_OF_CONTROL = "loss_of_control"
    INCOMPLETE = "incomplete"
    EVIDENCE = "evidence"
    ALTITUDE = "altitude"
    TERRAIN = "terrain"


@dataclass(frozen=True)
class Violation:
    """One contiguous run of samples in violation (SPEC.md "Check report")."""

    kind: ViolationKind
    t_start_s: float
    t_end_s: float
    worst: float | None
    limit: float | None
    lon: float
    lat: float
    detail: str = ""
    # where along the infrastructure line (m from its first vertex; logs.chainage): of the
    # worst sample, and the span the violating samples cover; None where no position is known
    chainage_m: float | None = None
    chainage_from_m: float | None = None
    chainage_to_m: float | None = None

    def __post_init__(self) -> None:
        if not self.t_start_s <= self.t_end_s:
            raise ValueError(f"violation ends before it starts: {self.t_start_s} > {self.t_end_s}")

    def to_dict(self) -> dict[str, Any]:
        out = {
            "kind": self.kind.value,
            "t_start_s": self.t_start_s,
            "t_end_s": self.t_end_s,
            "worst": json_number(self.worst),
            "limit": json_number(self.limit),
            "lon": json_number(self.lon),
            "lat": json_number(self.lat),
            "chainage_m": json_number(self.chainage_m),
            "chainage_from_m": json_number(self.chainage_from_m),
            "chainage_to_m": json_number(self.chainage_to_m),
        }
        if self.detail:
            out["detail"] = self.detail
        return out


@dataclass(frozen=True)
class CheckReport:
    """The verdict on one log: ``ok`` iff no violations. ``truncated`` is carried from the log:
    a cut log is checked as far as it goes, and says so."""

    violations: tuple[Violation, ...]
    metrics: dict[str, float | None]
    truncated: bool = False
    # /events, each {"t_s", "level" (foxglove.LogLevel name), "message", "chainage_m"}
    events: tuple[dict[str, Any], ...] = ()
    ok: bool = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "ok", not self.violations)

    def to_dict(self) -> dict[str, Any]:
        """SPEC.md's check report (``fitl check --json``), plus ``truncated``."""
        return {
            "ok": self.ok,
            "violations": [v.to_dict() for v in self.violations],
            "metrics": {k: json_number(v) for k, v in self.metrics.items()},
            "truncated": self.truncated,
            "events": list(self.events),
        }

    def summary_lines(self) -> list[str]:
        """Human summary for ``fitl check`` without ``--json``."""
        n = len(self.violations)
        head = "OK: no violations" if self.ok else f"FAIL: {n} violation{'s' * (n != 1)}"
        if self.truncated:
            head += " in a truncated log (checked up to its last readable sample)"
        lines = [head]
        for v in self.violations:
            worst = "-" if v.worst is None else f"{v.worst:.1f}"
            limit = "-" if v.limit is None else f"{v.limit:g}"
            detail = f" ({v.detail})" if v.detail else ""
            lines.append(
                f"  {v.kind.value:<16} {km_span_text(v.chainage_from_m, v.chainage_to_m)}"
                f"  t={v.t_start_s:.1f}-{v.t_end_s:.1f} s  worst {worst}"
                f" (limit {limit}) at {v.lon:.6f}, {v.lat:.6f}{detail}"
            )
        m = self.metrics
        lines.append("  ".join(f"{k}={fmt_number(m[k])}" for k in METRIC_KEYS if k in m))
        return lines


METRIC_KEYS = (
    "duration_s",
    "distance_m",
    "min_separation_m",
    "max_separation_m",
    "max_buffer_mb",
    "dropped_mb",
    "max_crosstrack_m",
)


def fmt_number(value: float | None) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.1f}"


def number_text(value: float) -> str:
    """A logged number as the user reads it: 6 digits, "inf", "null" for NaN (a JSON null)."""
    return "null" if math.isnan(value) else f"{value:.6g}"


def json_number(value: float | None) -> float | None:
    if value is None or isinstance(value, int):
        return value
    value = float(value)
    return value if math.isfinite(value) else None
