"""Reading a run directory back: every worker's file merged into global ids, as numpy arrays.

``open(run_dir)`` checks the manifest, scans every worker file (a torn final frame is counted and
ignored; see frames.py), and merges the parts of all actors up to ``end_step``, the last step that is
complete in every file. For a run that finished that is its last step; for a run whose worker was
killed it is where that worker's record stops, and ``Trace.ends()`` says, per file, where and why.
Nothing here needs more than numpy and msgpack.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .frames import TraceError, TraceFormatError, scan
from .manifest import probes_of, read_manifest
from .records import Chunk, Counters, Part, ProbeData, merge_counters, merge_parts
from .writer import FORMAT, VERSION

FIRST_STEP = 1  # cores integrate their first step at t = 1; inputs are recorded at the step they arrive


@dataclass
class FileInfo:
    """How one worker's file ends."""

    worker: int
    path: Path
    missing: bool = False
    size: int = 0
    frames: int = 0
    torn_bytes: int = 0  # an incomplete final frame, ignored
    closed: bool = False  # the writer wrote its end frame
    actors: list[int] = field(default_factory=list)
    last_step: int | None = None  # last step complete for every actor in the file (None: it holds no actor)

    def describe(self) -> str:
        if self.missing:
            return f"worker {self.worker}: {self.path.name} is missing (no step of this worker is known)"
        end = "holds no recorded actor" if self.last_step is None else f"complete through step {self.last_step}"
        how = "closed cleanly" if self.closed else "not closed (writer killed or still running)"
        torn = f", torn final frame of {self.torn_bytes} bytes ignored" if self.torn_bytes else ""
        return f"worker {self.worker}: {self.path.name} {end}, {self.frames} frames, {how}{torn}"


def _read_file(path: Path, worker: int, run_id: str, specs: list[dict]) -> tuple[FileInfo, list[Part]]:
    info = FileInfo(worker, path)
    if not path.exists():
        info.missing = True
        return info, []
    where = str(path)
    sc = scan(path.read_bytes(), where)
    info.size, info.torn_bytes, info.frames = sc.size, sc.torn_bytes, len(sc.frames)
    if not sc.frames:
        return info, []
    head = sc.frames[0]
    if head.get("kind") != "header" or head.get("format") != FORMAT:
        raise TraceFormatError(f"{where}: first frame is not a {FORMAT} header")
    if head.get("version") != VERSION:
        raise TraceFormatError(f"{where}: {FORMAT} version {head.get('version')!r}; this build reads version {VERSION}")
    if head.get("run_id") != run_id or head.get("worker") != worker:
        raise TraceFormatError(
            f"{where}: belongs to run {head.get('run_id')!r} worker {head.get('worker')!r}, "
            f"not to run {run_id!r} worker {worker}"
        )
    if head.get("probes") != specs:
        raise TraceFormatError(f"{where}: its probes differ from the manifest's")
    parts: dict[int, Part] = {}
    for i, f in enumerate(sc.frames[1:], 1):
        kind = f["kind"]
        if kind == "actor":
            cols = {int(pi): np.array(c, np.int64) for pi, c in f["columns"].items()}
            parts[int(f["actor"])] = Part(int(f["actor"]), [int(c) for c in f["cores"]], cols)
        elif kind == "chunk":
            if f.get("actor") not in parts:
                raise TraceFormatError(f"{where}: frame {i} holds data of undeclared actor {f.get('actor')!r}")
            parts[f["actor"]].chunks.append(Chunk.from_frame(f, f"{where}, frame {i}"))
        elif kind == "end":
            info.closed = True
        else:
            raise TraceFormatError(f"{where}: frame {i} has unknown kind {kind!r}")
    info.actors = sorted(parts)
    if parts:
        info.last_step = min(FIRST_STEP - 1 if p.last_step is None else p.last_step for p in parts.values())
    return info, list(parts.values())


class Trace:
    """A run's trace, merged. Spike steps are the steps at which a spike arrives at its targets'
    integration (inputs) or at which the soma fired (compartments), as in ``RunResult``."""

    def __init__(self, run_dir: str | Path):
        self.run_dir = Path(run_dir)
        self.manifest = read_manifest(self.run_dir)
        m = self.manifest
        self.run_id: str = m["run_id"]
        self.status: str = m["status"]
        self.groups: dict[str, dict] = m["groups"]
        self.connections: dict[str, dict] = m.get("connections", {})
        self.files: list[FileInfo] = []
        parts: list[Part] = []
        for w in m["workers"]:
            info, ps = _read_file(self.run_dir / w["file"], int(w["worker"]), self.run_id, m["probes"])
            self.files.append(info)
            parts += ps
        ends = [FIRST_STEP - 1 if f.missing else f.last_step for f in self.files]
        ends = [e for e in ends if e is not None]
        self.end_step: int = min(ends) if ends else FIRST_STEP - 1
        probes, ids = probes_of(m["probes"])
        self.probes: dict[str, ProbeData] = merge_parts(probes, ids, parts, self.end_step)
        self.counters: Counters | None = merge_counters(parts, m["mapping"]["n_cores"], self.end_step)

    @property
    def first_step(self) -> int:
        return FIRST_STEP

    @property
    def complete(self) -> bool:
        """The run finished and every file was closed cleanly with nothing torn."""
        return self.status == "complete" and all(f.closed and not f.torn_bytes and not f.missing for f in self.files)

    def ends(self) -> list[str]:
        """One line per file: where it ends and how."""
        return [f.describe() for f in self.files]

    # ------------------------------------------------------------------ the network
    def network_bytes(self) -> bytes:
        """The network file the run kept beside its traces, checked against the manifest's sha256: a file
        changed after the run describes another network than the one these spikes came from."""
        import hashlib

        net = self.manifest.get("network", {})
        if not net.get("file"):
            raise TraceError(f"{self.run_dir}: run {self.run_id} did not keep its network file")
        path = self.run_dir / net["file"]
        try:
            data = path.read_bytes()
        except OSError as e:
            raise TraceError(f"{path}: cannot read the run's network file ({e.strerror})") from None
        got = hashlib.sha256(data).hexdigest()
        if got != net.get("hash"):
            raise TraceError(f"{path}: sha256 {got[:12]} is not the manifest's {str(net.get('hash'))[:12]}: the "
                             "network file was changed or corrupted after the run")  # fmt: skip
        return data

    def network(self):
        """The run's ``Network`` (to run it again, or to look up what a gid is). Unlike the rest of the reader
        this needs the engine (``neuromesh.netfile``)."""
        from .. import netfile

        data = self.network_bytes()
        try:
            return netfile.from_bytes(data, str(self.run_dir / self.manifest["network"]["file"]))
        except netfile.NetFileError as e:
            raise TraceError(str(e)) from None

    # ------------------------------------------------------------------ lookups
    def group(self, name: str) -> dict:
        if name not in self.groups:
            raise TraceError(f"no group {name!r} in run {self.run_id}; groups: {', '.join(sorted(self.groups))}")
        return self.groups[name]

    def probe(self, name: str) -> ProbeData:
        if name not in self.probes:
            raise TraceError(f"no probe {name!r} in run {self.run_id}; probes: {', '.join(self.probes) or 'none'}")
        return self.probes[name]

    def _probe_of(self, target: str, var: str, compartment: str | None) -> ProbeData:
        """The probe of ``var`` on a target; the root compartment answers to its name and to None."""
        cxs = self.groups[target]["compartments"] if target in self.groups else []
        root = cxs[-1] if cxs else None
        if compartment is None or compartment == root:
            names = [f"{target}:{var}"] + ([f"{target}.{root}:{var}"] if root else [])
        else:
            names = [f"{target}.{compartment}:{var}"]
        for name in names:
            if name in self.probes:
                return self.probes[name]
        have = [n for n, d in self.probes.items() if d.probe.target == target]
        raise TraceError(
            f"run {self.run_id} has no probe {names[0]!r}; probes on {target!r}: {', '.join(have) or 'none'}"
        )

    def spikes(self, group: str) -> tuple[np.ndarray, np.ndarray]:
        """(steps, neuron ids) of every recorded spike of ``group``, sorted by step then id."""
        self.group(group)
        d = self._probe_of(group, "spikes", None)
        return d.spike_steps, d.spike_ids

    def state(self, group: str, var: str, compartment: str | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(steps, neuron ids, values (steps x ids)) of ``var`` ('u' or 'v') of a compartment (default root)."""
        self.group(group)
        if var not in ("u", "v"):
            raise TraceError(f"state variable must be 'u' or 'v', got {var!r}")
        d = self._probe_of(group, var, compartment)
        return d.steps, d.ids, d.values

    def weights(self, connection: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(steps, synapse indices, weight mantissas (steps x synapses)) of a connection."""
        if connection not in self.connections:
            raise TraceError(
                f"no connection {connection!r} in run {self.run_id}; connections: {', '.join(self.connections)}"
            )
        d = self._probe_of(connection, "w", None)
        return d.steps, d.ids, d.values


def open(run_dir: str | Path) -> Trace:  # noqa: A001 - the reader's entry point is neuromesh.trace.open
    """Read a run directory (see ``Trace``)."""
    return Trace(run_dir)
