"""What this machine has, for refusing up front work that cannot fit it."""

from __future__ import annotations

import os


def physical_memory() -> float | None:
    """This machine's memory in bytes (None where the OS does not say)."""
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):
        return None
