"""``python -m fitl``: the same as the ``fitl`` command."""

import sys

from fitl.cli import main

sys.exit(main())
