"""One process at a time compiles this machine's numba kernels.

numba writes a cache entry as an index file and data files. Processes that compile the same kernels at
once (four mesh workers starting on a fresh install, the report's pool) can leave an index naming another
process's data file, and a later run then loads the wrong machine code and crashes (numba issue #4807).
Whoever first calls the kernels does it under this lock, so the others wait and then load what it wrote.
"""

from __future__ import annotations

import fcntl
import hashlib
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def lock_path() -> Path:
    """The lock file of this installation (one per package directory, so checkouts do not wait on each other)."""
    here = str(Path(__file__).resolve().parent.parent)
    return Path(tempfile.gettempdir()) / f"neuromesh-numba-{hashlib.sha1(here.encode()).hexdigest()[:12]}.lock"


@contextmanager
def compile_lock() -> Iterator[None]:
    with open(lock_path(), "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)
