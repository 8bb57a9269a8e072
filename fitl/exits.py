"""Exit codes of every ``fitl`` command (SPEC.md): 0 success or clean, 1 a finding (no
feasible route, violations), 2 bad input, 128 + N stopped by signal N (130 Ctrl-C, 143 SIGTERM,
129 SIGHUP)."""

EXIT_OK = 0
EXIT_FINDING = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


def exit_for_signal(signum: int) -> int:
    """The shell's convention for a process ended by signal ``signum``: 128 + N."""
    return 128 + int(signum)
