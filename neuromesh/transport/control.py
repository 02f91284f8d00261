"""Control-plane messages of a run (msgpack maps; docs/wire.md): the job, the results, the commands.

* ``Job`` (reply of the launcher's queryable ``neuromesh/<run>/job``): the network file itself and
  the run's settings. The network travels through zenoh rather than as a file path so that a worker
  on another host needs nothing but an endpoint; its sha256 is checked on arrival.
* ``WorkerResult`` (``neuromesh/<run>/result/<k>``): the worker's probe records (the trace's own
  chunk frames, so a run read from memory and one read from trace files merge through one code path),
  its core counters and statistics, and how it ended.
* commands (``neuromesh/<run>/control``): ``abort`` (stop stepping, report what you have) and ``stop``
  (results are in: leave).

Every decoder checks what it reads and raises ``ControlError`` naming the field.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field

import msgpack
import numpy as np

from ..mapping import CoreLimits
from ..trace.frames import pack_array, unpack_array
from ..trace.records import Chunk, Part

JOB_VERSION = 2
RESULT_VERSION = 1
COMMANDS = ("abort", "stop")


class ControlError(ValueError):
    pass


def _unpack(data: bytes, what: str) -> dict:
    try:
        doc = msgpack.unpackb(data, raw=False, strict_map_key=False)
    except Exception as e:
        raise ControlError(f"{what}: not msgpack ({type(e).__name__}: {e})") from None
    if not isinstance(doc, dict):
        raise ControlError(f"{what}: not a map")
    return doc


# the types a job's fields may hold on arrival (None: the field may be null). A job crosses the network,
# so a worker refuses a malformed one here, by field, instead of failing somewhere inside the run.
_JOB_TYPES: dict[str, tuple] = {
    "run": (str,), "n_workers": (int,), "steps": (int,), "network": (bytes,), "network_hash": (str,),
    "placement": (list,), "batching": (str,), "limits": (dict,), "inputs": (list, None), "source": (str, None),
    "source_worker": (int,), "barrier_only": (bool,), "step_timeout_s": (int, float), "trace_dir": (str, None),
    "manifest": (dict, None), "tap": (bool,), "barrier_timeout_s": (int, float),
}  # fmt: skip


# the same for a worker's result (its parts and counters are checked as they are unpacked)
_RESULT_TYPES: dict[str, tuple] = {
    "version": (int,), "worker": (int,), "ok": (bool,), "error": (str, None), "last_step": (int,), "parts": (list,),
    "counters": (dict,), "synapse_bytes": (int,), "stats": (dict,),
}  # fmt: skip


# the numbers of a result's stats that the launcher adds up or compares (run summaries, the mesh bench)
_STAT_NUMBERS = ("wall_s", "cpu_s", "barrier_wait_s", "envelopes_sent", "bytes_sent", "envelopes_received",
                 "bytes_received")  # fmt: skip


def _check_stats(what: str, stats: dict) -> None:
    """A result's stats hold numbers where the launcher computes with them, and only what mesh.json can
    hold (no bytes): otherwise the run would end in a TypeError after every worker reported."""
    for name in _STAT_NUMBERS:
        v = stats.get(name, 0)
        if not isinstance(v, int | float) or isinstance(v, bool):
            raise ControlError(f"{what}: stats {name} must be a number, got {type(v).__name__}")
    try:
        json.dumps(stats)
    except (TypeError, ValueError) as e:
        raise ControlError(f"{what}: stats cannot be written to mesh.json ({e})") from None


def _check_types(what: str, d: dict, table: dict[str, tuple]) -> None:
    """Each field of ``d`` is one of the types ``table`` lists for it (bool is not taken for int)."""
    for name, v in d.items():
        kinds = table.get(name)
        if kinds is None:
            raise ControlError(f"{what}: unknown field {name!r:.40}")
        types = tuple(k for k in kinds if k is not None)
        if not ((v is None and None in kinds) or (isinstance(v, types) and (bool in types or type(v) is not bool))):
            want = " or ".join("null" if k is None else k.__name__ for k in kinds)
            raise ControlError(f"{what}: {name} must be {want}, got {type(v).__name__} {v!r:.40}")


def _check_job(d: dict) -> None:
    _check_types("job", d, _JOB_TYPES)
    n = d.get("n_workers", 1)
    if n < 1 or d.get("steps", 0) < 0 or not 0 <= d.get("source_worker", 0) < n:
        raise ControlError(f"job: n_workers {n}, steps {d.get('steps')!r}, source_worker {d.get('source_worker')!r} "
                           "are out of range")  # fmt: skip
    if not all(type(w) is int and 0 <= w < n for w in d.get("placement", [])):
        raise ControlError(f"job: placement must list a worker in [0, {n}) for each core")
    for name in ("step_timeout_s", "barrier_timeout_s"):
        if not 0 < d.get(name, 1.0) < float("inf"):
            raise ControlError(f"job: {name} must be a positive number, got {d[name]!r}")
    try:
        CoreLimits(**d.get("limits", {}))
    except (TypeError, ValueError) as e:
        raise ControlError(f"job: limits: {e}") from None


@dataclass
class Job:
    run: str
    n_workers: int
    steps: int
    network: bytes  # netfile bytes
    network_hash: str
    placement: list[int]  # worker of each chip core
    batching: str = "worker"
    limits: dict = field(default_factory=dict)  # CoreLimits fields
    inputs: list[np.ndarray] | None = None  # per step 0..steps: input gids (the schedule), or None
    source: str | None = None  # "module:factory" building the input source in the worker hosting it
    source_worker: int = 0  # the worker hosting the input source (n_workers - 1 for a gateway of its own)
    barrier_only: bool = False  # every unit emits nothing: the pure barrier floor
    step_timeout_s: float = 30.0
    trace_dir: str | None = None  # the run directory (shared file system) where workers write trace files
    manifest: dict | None = None
    tap: bool = False
    # how long a worker waits at the start barrier for the others by itself: the launcher's whole start
    # budget (startup + ready timeouts, counted from before any worker had the job), so the launcher,
    # which names the worker that is late, always judges first
    barrier_timeout_s: float = 660.0

    def core_limits(self) -> CoreLimits:
        return CoreLimits(**self.limits)

    def encode(self) -> bytes:
        d = asdict(self)
        d["version"] = JOB_VERSION
        if self.inputs is not None:
            lens = np.array([len(g) for g in self.inputs], np.int64)
            flat = np.concatenate(self.inputs).astype(np.int64) if len(self.inputs) else np.zeros(0, np.int64)
            d["inputs"] = [pack_array(lens), pack_array(flat)]
        return msgpack.packb(d, use_bin_type=True)

    @classmethod
    def decode(cls, data: bytes) -> Job:
        d = _unpack(data, "job")
        if type(d.get("version")) is not int or d.pop("version") != JOB_VERSION:
            raise ControlError(f"job: version must be {JOB_VERSION}")
        _check_job(d)
        try:
            if d.get("inputs") is not None:
                lens, flat = (unpack_array(a, "job inputs") for a in d["inputs"])
                d["inputs"] = np.split(flat.astype(np.int64), np.cumsum(lens)[:-1]) if len(lens) else []
            job = cls(**d)
        except (TypeError, ValueError) as e:
            raise ControlError(f"job: {e}") from None
        if hashlib.sha256(job.network).hexdigest() != job.network_hash:
            raise ControlError("job: the network file does not match its sha256 (corrupted in transit?)")
        return job


def part_to_wire(part: Part) -> dict:
    return {
        "actor": part.actor,
        "cores": part.cores,
        "columns": [[pi, pack_array(c)] for pi, c in part.columns.items()],
        "chunks": [c.to_frame(part.actor) for c in part.chunks],
    }


def part_from_wire(d: dict, where: str) -> Part:
    try:
        cols = {int(pi): unpack_array(a, where).astype(np.int64) for pi, a in d["columns"]}
        return Part(int(d["actor"]), [int(c) for c in d["cores"]], cols,
                    [Chunk.from_frame(f, where) for f in d["chunks"]])  # fmt: skip
    except (KeyError, TypeError, ValueError) as e:
        raise ControlError(f"{where}: malformed part ({type(e).__name__}: {e})") from None


@dataclass
class WorkerResult:
    worker: int
    ok: bool
    error: str | None
    last_step: int  # the last step every actor of this worker completed
    parts: list[Part]
    counters: np.ndarray  # (n_cores, N_COUNTERS); rows of other workers' cores are zero
    synapse_bytes: int = 0
    stats: dict = field(default_factory=dict)

    def encode(self) -> bytes:
        return msgpack.packb(
            {
                "version": RESULT_VERSION,
                "worker": self.worker,
                "ok": self.ok,
                "error": self.error,
                "last_step": self.last_step,
                "parts": [part_to_wire(p) for p in self.parts],
                "counters": pack_array(self.counters),
                "synapse_bytes": self.synapse_bytes,
                "stats": self.stats,
            },
            use_bin_type=True,
        )

    @classmethod
    def decode(cls, data: bytes) -> WorkerResult:
        d = _unpack(data, "result")
        if d.get("version") != RESULT_VERSION:
            raise ControlError(f"result: version must be {RESULT_VERSION}")
        where = f"result of worker {d.get('worker')!r:.20}"
        _check_types(where, d, _RESULT_TYPES)
        _check_stats(where, d.get("stats", {}))
        if d.get("worker", 0) < 0 or d.get("last_step", 0) < -1 or d.get("synapse_bytes", 0) < 0:
            # last_step -1: an input source (first step 0) that never stepped
            raise ControlError(f"{where}: worker and synapse_bytes must be >= 0, last_step >= -1")
        try:
            return cls(d["worker"], d["ok"], d["error"], d["last_step"], [part_from_wire(p, where) for p in d["parts"]],
                       unpack_array(d["counters"], where).astype(np.int64), d["synapse_bytes"], d["stats"])  # fmt: skip
        except (KeyError, TypeError, ValueError) as e:
            raise ControlError(f"{where}: {type(e).__name__}: {e}") from None


def command(cmd: str, reason: str = "") -> bytes:
    if cmd not in COMMANDS:
        raise ValueError(f"command must be one of {COMMANDS}")
    return msgpack.packb({"cmd": cmd, "reason": reason}, use_bin_type=True)


def parse_command(data: bytes) -> tuple[str, str]:
    d = _unpack(data, "command")
    if d.get("cmd") not in COMMANDS or not isinstance(d.get("reason", ""), str):
        raise ControlError(f"command: unknown {d.get('cmd')!r:.40}")
    return d["cmd"], d.get("reason", "")
