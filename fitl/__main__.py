"""``python -m fitl``: the same as the ``fitl`` command."""

import sys

from fitl.cli import main

if __name__ == "__main__":  # not when a spawned child imports it as its __mp_main__
    sys.exit(main())
