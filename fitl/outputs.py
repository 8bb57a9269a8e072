"""Where commands write: output paths checked before any work, files that appear whole.

An output is written to a temporary name beside it and renamed onto its final name only when
complete, so a reader never sees half a file.
"""

from __future__ import annotations

import json
import os
import re
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from .errors import UsageError


@contextmanager
def atomic_output(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success.

    The temporary name is unique per process; it is created by the caller's ordinary open(),
    so the file gets the user's umask, unlike tempfile's private 0600 files.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)


def write_json(path: Path, data: Any) -> None:
    with atomic_output(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")


def default_run_dir(scenario_name: str, now: time.struct_time | None = None) -> Path:
    """runs/NAME-YYYYmmdd-HHMMSS/ under the current directory (SPEC.md).

    NAME is the scenario's name made safe for one folder name: a name such as "../x" must not
    put outputs outside runs/.
    """
    stamp = time.strftime("%Y%m%d-%H%M%S", now or time.localtime())
    safe = re.sub(r"[^A-Za-z0-9._-]+", "-", scenario_name).strip(".-") or "scenario"
    return Path("runs") / f"{safe}-{stamp}"


def output_file(arg: Path | None, default: Path, flag: str = "-o") -> Path:
    """Where a command writes its one file; refused up front, before any work, if unusable."""
    path = arg or default
    if path.is_dir():
        raise UsageError(f"{flag}: {path} is a directory; give a file name")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise UsageError(f"{flag}: {parent} is a file, not a folder")
            if not os.access(parent, os.W_OK):
                raise UsageError(f"{flag}: cannot write in {parent}")
            break
    return path


def output_dir(arg: Path | None, default: Path, flag: str = "-o") -> Path:
    path = arg or default
    if path.exists() and not path.is_dir():
        raise UsageError(f"{flag}: {path} exists and is not a folder")
    output_file(path / "probe", path / "probe", flag)  # the same checks on its parents
    return path
