"""Exit codes of every ``fitl`` command (SPEC.md): 0 success or clean, 1 a finding (no
feasible route, violations), 2 bad input, 130 interrupted."""

EXIT_OK = 0
EXIT_FINDING = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
