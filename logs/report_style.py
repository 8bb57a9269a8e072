"""What the flight report's plan view, time plots and page share: decimation, escaping of
strings from scenarios and logs, a colour per violation kind, where a violation is and how it
reads ("km 12.4-12.9: ROW 52 m < 60 m")."""

from __future__ import annotations

import html
import math

import numpy as np

from scenarios.frame import lonlat_to_local

from .chainage import km_span_text
from .track import Track
from .violations import Violation, ViolationKind

MAX_PLAN_POINTS = 2000  # one SVG marker each: the page opens fast; violations drawn in full
MAX_TIME_POINTS = 2400  # per trace, as min/max pairs: 1200 buckets, about one per pixel
MAX_VIOLATION_POINTS = 2000  # per violating stretch drawn on the plan view
MAX_MARKED_VIOLATIONS = 200  # shaded on the time plots (more would bury the plots)
OTHER_COLOUR = "#e377c2"  # a violation kind this page has no colour of its own for
VIOLATION_COLOURS = {
    ViolationKind.ROW: "#d62728",
    ViolationKind.DOF: "#9467bd",
    ViolationKind.NO_FLY: "#8c564b",
    ViolationKind.STORAGE_OVERFLOW: "#ff7f0e",
    ViolationKind.LOSS_OF_CONTROL: "#000000",
    ViolationKind.INCOMPLETE: "#7f7f7f",
    ViolationKind.EVIDENCE: "#e377c2",
    ViolationKind.ALTITUDE: "#17becf",
}


def stride(n: int, cap: int) -> slice:
    return slice(None, None, max(1, -(-n // cap)))


def plot_text(value: object) -> str:
    """A string from a scenario or log, safe in plotly's pseudo-HTML (names, hover, titles):
    its tags become entities, which plotly shows as the characters they are."""
    return html.escape(str(value), quote=True)


def colour_of(kind: ViolationKind) -> str:
    return VIOLATION_COLOURS.get(kind, OTHER_COLOUR)


def minmax_indices(y: np.ndarray, cap: int) -> np.ndarray:
    """Indices of at most ~``cap`` samples of ``y`` that keep every bucket's lowest and highest
    value (NaN ignored), in order: a decimated line that still shows its spikes."""
    n = len(y)
    if n <= cap:
        return np.arange(n)
    size = -(-n // max(cap // 2, 1))
    buckets = -(-n // size)
    padded = np.full(buckets * size, np.nan)
    padded[:n] = y
    rows = padded.reshape(buckets, size)
    valid = np.isfinite(rows)
    low = np.where(valid, rows, np.inf).argmin(axis=1)
    high = np.where(valid, rows, -np.inf).argmax(axis=1)
    base = np.arange(buckets) * size
    idx = np.unique(np.concatenate([base + low, base + high]))
    return idx[idx < n]


def violation_xy(v: Violation, origin: tuple[float, float]) -> tuple[float, float]:
    if v.lon is None or not np.isfinite(v.lon):
        return np.nan, np.nan
    x, y = lonlat_to_local(v.lon, v.lat, origin)
    return float(x), float(y)


def violation_samples(v: Violation, track: Track) -> np.ndarray:
    """Indices of the track samples from the violation's start to its end, finite positions."""
    t = track.t_s
    inside = (t >= v.t_start_s) & (t <= v.t_end_s)
    return np.flatnonzero(inside & track.known_xy)


def _beyond(value: float, limit: float, *, below: bool) -> str:
    """``value`` (under ``limit`` if ``below``, else over it) to the metre, or to a decimetre
    rounded away from the limit where the metre would read as the limit ("ROW 50 m < 50 m")."""
    whole = round(value)
    if (whole < limit if below else whole > limit) and f"{value:.0f}" != "-0":
        return f"{value:.0f}"
    tenths = round(value * 10, 6)  # float noise dropped before rounding
    return f"{(math.floor(tenths) if below else math.ceil(tenths)) / 10:.1f}"


def violation_line(v: Violation) -> str:
    """Where and what, as an inspector reads it: "km 12.4-12.9: ROW 52 m < 60 m"."""
    where = km_span_text(v.chainage_from_m, v.chainage_to_m)
    w, lim = v.worst, v.limit
    known = w is not None and lim is not None and math.isfinite(w)
    detail = f" ({v.detail})" if v.detail else ""
    kind = v.kind.value
    if kind == "row" and known:
        what = f"ROW {_beyond(w, lim, below=True)} m < {lim:g} m"
    elif kind == "dof" and known:
        what = f"DOF {_beyond(w, lim, below=False)} m > {lim:g} m"
    elif kind == "no_fly" and known:
        what = f"no-fly zone {v.detail}: {w:.0f} m inside"
        detail = ""
    elif kind == "storage_overflow" and known:
        what = f"storage: {w:.0f} MB of video lost, buffer {lim:g} MB full"
    elif kind == "altitude" and known:
        what = f"altitude {v.detail or f'{w:+.0f} m off the route'} (limit ±{lim:g} m)"
        detail = ""
    elif kind == "terrain" and known and not v.detail:  # the check's detail says it best
        what = f"terrain: {_beyond(w, lim, below=True)} m above the ground < {lim:g} m"
    elif v.detail:  # loss of control, incomplete, evidence: the cause says it best
        what, detail = f"{kind.replace('_', ' ')}: {v.detail}", ""
    else:
        worst = "" if w is None or not math.isfinite(w) else f" worst {w:.1f}"
        what = kind.replace("_", " ") + worst
    return f"{where}: {what}{detail}"
