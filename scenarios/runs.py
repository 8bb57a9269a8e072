"""Runs of True in a boolean mask: the stretches of samples where a condition holds.

The coverage holes along the centre path and every violation of a flown log are such runs.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def runs(mask: ArrayLike) -> list[tuple[int, int]]:
    """Contiguous runs of True in the 1-D ``mask`` as inclusive (first, last) index pairs."""
    # padding with False makes every run open with a rise and close with a fall
    m = np.concatenate([[False], np.asarray(mask, dtype=bool).reshape(-1), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]
