"""The key-expression layout of a run (docs/wire.md): everything lives under ``neuromesh/<run>/``.

    neuromesh/<run>/spikes/<dst>/<src>   spike envelope from worker <src> to worker <dst>, one per step
    neuromesh/<run>/spikes/<dst>/wake    session-local only: interrupts worker <dst>'s blocked wait
    neuromesh/<run>/building/<k>         liveliness token of worker k from the moment it has the job
    neuromesh/<run>/alive/<who>          liveliness token of worker <who> (an integer) or of the launcher
    neuromesh/<run>/job                  queryable (launcher): the network file and the run's settings
    neuromesh/<run>/result/<k>           worker k's result (probes, counters, statistics), put once
    neuromesh/<run>/control              launcher -> workers: {"cmd": "abort" | "stop", "reason": str}
    neuromesh/<run>/progress             worker 0 -> launcher: its last completed step, about twice a second

One prefix per run keeps concurrent runs apart and gives the ACL of the secured mesh a single rule
(``neuromesh/<run>/**``).
"""

from __future__ import annotations

import re

ROOT = "neuromesh"
LAUNCHER = "launcher"
_RUN_ID = re.compile(r"[A-Za-z0-9_-]{1,64}")


def check_run_id(run: str) -> str:
    """Run ids become one key chunk, so they may not contain ``/``, wildcards or ``$``."""
    if not isinstance(run, str) or not _RUN_ID.fullmatch(run):
        raise ValueError(f"run id must be 1-64 characters of [A-Za-z0-9_-], got {run!r}")
    return run


def run_prefix(run: str) -> str:
    return f"{ROOT}/{check_run_id(run)}"


def spikes(run: str, dst: int | str, src: int | str) -> str:
    return f"{run_prefix(run)}/spikes/{dst}/{src}"


def alive(run: str, who: int | str) -> str:
    return f"{run_prefix(run)}/alive/{who}"


def building(run: str, k: int | str) -> str:
    return f"{run_prefix(run)}/building/{k}"


def job(run: str) -> str:
    return f"{run_prefix(run)}/job"


def result(run: str, k: int | str) -> str:
    return f"{run_prefix(run)}/result/{k}"


def control(run: str) -> str:
    return f"{run_prefix(run)}/control"


def progress(run: str) -> str:
    return f"{run_prefix(run)}/progress"


def last_chunk(key: str) -> str:
    return key.rsplit("/", 1)[-1]
