"""The flight log: MCAP writer and reader, violation checks, the HTML report.

SPEC.md "Flight log" and "Check report" are the contract; docs/interfaces.md the seams.
"""

from .checks import CheckReport, Violation, ViolationKind, check_log
from .errors import LogError
from .layers import LayerKind, map_layers
from .reader import FlightLog, read_log
from .report import write_report_html
from .schemas import EventLevel, foxglove_layout_path
from .writer import Compression, FlightLogWriter

__all__ = [
    "CheckReport",
    "Compression",
    "EventLevel",
    "FlightLog",
    "FlightLogWriter",
    "LayerKind",
    "LogError",
    "Violation",
    "ViolationKind",
    "check_log",
    "foxglove_layout_path",
    "map_layers",
    "read_log",
    "write_report_html",
]
