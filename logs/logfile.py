"""Opening a flight log: what needs no decoding (the file is there, readable, and MCAP).

Standard library only, so that a command refuses a missing or non-MCAP file before it loads
the reader's numpy and pandas (``fitl check GARBAGE`` answers at once); the reader and the
foreign-log adapter open their files through it, so the messages are the same.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import BinaryIO

from .errors import LogError

MCAP_MAGIC = b"\x89MCAP0\r\n"


def open_mcap(path: str | Path, label: str | None = None) -> BinaryIO:
    """``path`` opened for reading at its start; :class:`LogError` ``LABEL: what is wrong``
    (``label`` defaults to the path) if it is missing, unreadable or not MCAP."""
    label = str(path) if label is None else label
    try:
        # before it is opened: opening a FIFO waits for a writer, and the reader seeks
        mode = os.stat(path).st_mode
        if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
            raise LogError(
                f"{label}: is not a regular file (a pipe or a device): give the log's own path"
            )
        stream = open(path, "rb")  # noqa: SIM115 (the caller closes it)
    except FileNotFoundError:
        raise LogError(f"{label}: file not found") from None
    except IsADirectoryError:
        raise LogError(f"{label}: is a directory, not a flight log") from None
    except OSError as e:
        raise LogError(f"{label}: cannot read: {e.strerror}") from None
    head = stream.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        stream.close()
        if not head:  # a flight killed before its first chunk, or a file truncated to nothing
            raise LogError(f"{label}: the file is empty (0 bytes): nothing was logged")
        from .logformat import unrecognized  # standard library only, as this module

        why = unrecognized(path)  # a tlog too short to tell, a cut file, a misnamed one
        raise LogError(f"{label}: {why or 'not an MCAP file (bad magic bytes)'}")
    stream.seek(0)
    return stream
