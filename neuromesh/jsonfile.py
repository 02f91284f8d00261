"""Result files (metrics, benchmarks, reports) as JSON that every reader takes: NaN and infinities as null.

Python's ``json`` writes NaN, Infinity and -Infinity unless told not to, and that is not JSON
(RFC 8259): jq, JavaScript's ``JSON.parse`` and most other readers refuse the whole file. A figure that
could not be measured (no Bayesian spikes to compare, no ground truth to score against) is NaN in
memory and null on disk. numpy scalars and arrays become plain numbers and lists.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np


def plain(x):
    """``x`` with only what JSON holds: dicts (keys as strings), lists, finite numbers or None, strings."""
    if isinstance(x, dict):
        return {str(k): plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return plain(x.tolist())
    if isinstance(x, np.generic):
        return plain(x.item())
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, int | str | bool) or x is None:
        return x
    return str(x)  # a path, an enum: its text


def write_json(path: str | Path, doc, indent: int = 2) -> None:
    Path(path).write_text(json.dumps(plain(doc), indent=indent, allow_nan=False))
