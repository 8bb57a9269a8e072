"""The flight log: MCAP writer and reader, violation checks, the HTML report.

SPEC.md "Flight log" and "Check report" are the contract; docs/interfaces.md the seams.
Names are imported on first use (:mod:`scenarios.lazy`): ``fitl check`` reads and checks a log
without loading the report's plotting library.
"""

from __future__ import annotations

from scenarios.lazy import lazy_exports

_EXPORTS = {
    ".checks": ("check_log",),
    ".violations": ("CheckReport", "Violation", "ViolationKind"),
    ".errors": ("LogError",),
    ".foreign": ("ForeignLog", "LoadedFlight", "load_flight", "read_foreign_log"),
    ".layers": ("LayerKind", "map_layers"),
    ".reader": ("FlightLog", "read_log"),
    ".report": ("write_report_html",),
    ".schemas": ("EventLevel", "foxglove_layout_path"),
    ".writer": ("Compression", "FlightLogWriter", "Samples"),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _EXPORTS)
