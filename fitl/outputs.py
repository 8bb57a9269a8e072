"""Where commands write: output paths checked before any work, files that appear whole.

An output is written to a temporary name beside it and renamed onto its final name only when
complete, so a reader never sees half a file. No output may be one of the command's inputs.
A default run folder is new for every run (created atomically, a suffix when two runs start in
the same second); a folder given with ``-o`` is locked while a run writes there, so a second
run into it refuses at once instead of mixing its files with the first one's.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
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
    except OSError as e:
        if e.filename is None:  # a failed write() names no file: say which output it was
            raise OSError(e.errno, e.strerror, str(path)) from None
        raise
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
    """Where a command writes its one file; refused up front, before any work, if unusable.

    A file given with ``-o`` must be in an existing folder, as ``cp`` and ``curl -o`` want it:
    a typo in a folder name is an error, not a new folder. (The default lies beside an input:
    if its folder is missing, so is the input, and reading it says so.)"""
    path = arg or default
    if path.is_dir():
        raise UsageError(f"{flag}: {path} is a directory; give a file name")
    if arg is not None and not path.parent.exists():
        raise UsageError(f"{flag}: folder not found: {path.parent}")
    _check_parents(path, flag)
    return path


def _check_parents(path: Path, flag: str) -> None:
    """The nearest existing folder above ``path`` is a folder this process may write in."""
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise UsageError(f"{flag}: {parent} is a file, not a folder")
            if not os.access(parent, os.W_OK):
                raise UsageError(f"{flag}: cannot write in {parent}")
            break


def refuse_inputs(
    outputs: list[Path], inputs: dict[str, Path], flag: str = "-o", *, given: bool = True
) -> None:
    """Refuse, before any work, an output that is one of the inputs (``{what: path}``), or a
    folder the command writes in that holds one: a command must never write over what it
    reads. Paths are compared resolved (symlinks, ``..``) and, for existing files, by identity
    (hard links). ``given``: the outputs are ``flag``'s (else its default, which the message
    says, and that the flag is then needed)."""
    where = f"{flag}: " if given else f"{flag} is needed here: the default output "
    for out in outputs:
        for what, path in inputs.items():
            if _same_file(out, path):
                raise UsageError(f"{where}{out} is the {what}; writing there would overwrite it")
            if out.resolve() in path.resolve().parents:
                raise UsageError(
                    f"{where}{out}/ holds the {what} ({path}); writing there could overwrite it"
                )


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet)
        return a.resolve() == b.resolve()


def claim_dir(base: Path) -> Path:
    """Create and return a new folder ``base``, or ``base-2``, ``base-3``... if taken.

    mkdir is atomic: two runs started in the same second get two folders.
    """
    base.parent.mkdir(parents=True, exist_ok=True)
    for n in range(1, 10_000):
        path = base if n == 1 else base.with_name(f"{base.name}-{n}")
        try:
            path.mkdir()
        except FileExistsError:
            continue
        return path
    raise UsageError(f"{base.parent}: too many run folders named {base.name}-N")


LOCK_NAME = ".fitl.lock"


@contextmanager
def locked_dir(folder: Path, flag: str = "-o") -> Iterator[Path]:
    """Hold an exclusive lock on ``folder`` (flock on a lock file in it) while writing there;
    refuse at once if another fitl run holds it."""
    lock = folder / LOCK_NAME
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            os.close(fd)
            if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise
            raise UsageError(
                f"{flag}: {folder} is in use by another fitl run; wait for it to end or choose"
                " another folder"
            ) from None
        try:  # the holder before us may have removed the file after we opened it: retry
            if os.path.samestat(os.fstat(fd), os.stat(lock)):
                break
        except FileNotFoundError:
            pass
        os.close(fd)
    try:
        yield folder
    finally:
        lock.unlink(missing_ok=True)
        os.close(fd)


@contextmanager
def run_dir(arg: Path | None, scenario_name: str, flag: str = "-o") -> Iterator[Path]:
    """The folder a command writes into: ``arg`` (locked while in use) or a new
    runs/NAME-TIME/; a folder made here and left empty (the command failed) is removed."""
    if arg is None:
        path, made = claim_dir(default_run_dir(scenario_name)), True
    else:
        path = output_dir(arg, arg, flag)
        made = not path.exists()
        path.mkdir(parents=True, exist_ok=True)
    try:
        if arg is None:
            yield path
        else:
            with locked_dir(path, flag):
                yield path
    finally:
        if made:
            with contextlib.suppress(OSError):  # not empty: it holds outputs
                path.rmdir()


@contextmanager
def run_file(arg: Path | None, scenario_name: str, name: str, flag: str = "-o") -> Iterator[Path]:
    """The one file a command writes: ``arg``, or NAME in a new runs/NAME-TIME/ folder."""
    if arg is not None:
        yield output_file(arg, arg, flag)
        return
    with run_dir(None, scenario_name, flag) as folder:
        yield folder / name


def output_dir(arg: Path | None, default: Path, flag: str = "-o") -> Path:
    path = arg or default
    if path.exists() and not path.is_dir():
        raise UsageError(f"{flag}: {path} exists and is not a folder")
    _check_parents(path / "probe", flag)  # a folder is made with its parents, if missing
    return path
