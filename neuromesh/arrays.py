"""Array helpers shared by the hot paths.

``unique``: numpy 2.4's plain ``np.unique`` (no returned indices or counts) takes a hash-table path that,
on integers with many distinct values, measured about 50x slower here than sorting: the 2.3M spike keys
of a 120 s SLAM input took 2.1 s against 0.04 s, and 3000 values 236 against 21 µs. The same call with
``return_counts`` or ``return_inverse`` sorts, so only the plain calls go through this one.
"""

from __future__ import annotations

import numpy as np


def unique(a) -> np.ndarray:
    """The sorted distinct values of an integer array (``np.unique(a)``, by sorting)."""
    s = np.sort(np.asarray(a).ravel())
    keep = np.ones(s.size, bool)
    np.not_equal(s[1:], s[:-1], out=keep[1:])
    return s[keep]
