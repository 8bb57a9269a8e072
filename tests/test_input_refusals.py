"""Inputs the commands refuse in one line with exit 2, found by an independent review."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from fitl.cli import main


@pytest.mark.parametrize("command", ["check", "report"])
def test_a_log_that_is_a_pipe_fifo_or_device_is_refused_before_it_is_opened(
    command: str, tmp_path: Path, capsys
) -> None:
    fifo = tmp_path / "log.mcap"
    os.mkfifo(fifo)  # opening it for reading would wait for a writer forever
    read_end, write_end = os.pipe()
    try:
        for path in (str(fifo), f"/dev/fd/{read_end}", os.devnull):
            assert main([command, path, "-o", str(tmp_path / "r.html")] if command == "report"
                        else [command, path]) == 2  # fmt: skip
            err = capsys.readouterr().err
            assert err.count("\n") == 1 and "is not a regular file" in err and path in err
    finally:
        os.close(read_end)
        os.close(write_end)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.mcap"]  # nothing written
