"""The trace side of a run: a run directory with its manifest and one trace file per worker.

``RunTrace`` is what ``run_local(trace_dir=...)`` uses; a multi-process launcher uses the same pieces
apart: it writes the manifest (``build_manifest`` / ``write_manifest``), and each worker opens its own
``TraceWriter(run_dir / worker_file(w), ...)`` and gives it to its recorders as their sink.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .. import netfile
from ..network import Network
from ..transport.keys import check_run_id
from .manifest import MANIFEST, NETWORK_FILE, build_manifest, finish_manifest, new_run_id, write_manifest
from .probes import TraceOptions
from .writer import TraceWriter, worker_file


def check_new_run_dir(run_dir: str | Path) -> None:
    """A run directory holds one run: one that has a manifest already is refused before anything is
    written, since the new run would overwrite the old one's manifest and orphan its trace files."""
    if (Path(run_dir) / MANIFEST).exists():
        raise FileExistsError(f"{run_dir}: already holds a run ({MANIFEST}); trace into a new directory")


class RunTrace:
    def __init__(self, run_dir: str | Path, net: Network, mapping, plan, steps: int, *, batching: str,
                 options: TraceOptions):  # fmt: skip
        self.run_dir, self.options, self.plan = Path(run_dir), options, plan
        check_new_run_dir(self.run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.run_id = check_run_id(options.run_id or new_run_id())
        if options.save_network:
            digest, net_file = netfile.save(net, self.run_dir / NETWORK_FILE), NETWORK_FILE
        else:
            digest, net_file = netfile.network_hash(net), None
        workers = sorted(set(int(w) for w in plan.actor_worker))
        trace = {"flush_steps": options.flush_steps, "flush_s": options.flush_s,
                 "counter_every": options.counter_every, "fsync": options.fsync}  # fmt: skip
        self.manifest = build_manifest(run_id=self.run_id, net=net, network_hash=digest, network_file=net_file,
                                       mapping=mapping, plan=plan, steps=steps, batching=batching, workers=workers,
                                       trace=trace, meta=options.meta)  # fmt: skip
        write_manifest(self.run_dir, self.manifest)
        self.writers = {
            w: TraceWriter(self.run_dir / worker_file(w), worker=w, run_id=self.run_id,
                           probes=self.manifest["probes"], fsync=options.fsync)
            for w in workers
        }  # fmt: skip

    def sink(self, actor: int) -> TraceWriter:
        """The writer of the worker that runs ``actor``."""
        return self.writers[int(self.plan.actor_worker[actor])]

    def close(self, last_step: int | None, error: BaseException | None = None, stopped: bool = False) -> None:
        """Close every file (an ``end`` frame each) and record in the manifest how the run ended (``stopped``:
        asked to end early, at ``last_step``)."""
        for w in self.writers.values():
            w.close(last_step)
        status = "failed" if error is not None else "stopped" if stopped else "complete"
        why = None if error is None else "interrupted (Ctrl-C)" if isinstance(error, KeyboardInterrupt) else repr(error)
        finish_manifest(self.run_dir, self.manifest, status, last_step, why)


@dataclass
class WorkerTrace:
    """One worker's side of a traced multi-process run: its own file in the shared run directory (the
    launcher wrote the manifest). Pass it as ``build_actors(..., trace=...)``; ``close`` when done."""

    writer: TraceWriter
    options: TraceOptions

    @classmethod
    def open(cls, run_dir: str | Path, worker: int, manifest: dict, options: TraceOptions) -> WorkerTrace:
        path = Path(run_dir) / worker_file(worker)
        return cls(TraceWriter(path, worker=worker, run_id=manifest["run_id"], probes=manifest["probes"],
                               fsync=options.fsync), options)  # fmt: skip

    def sink(self, actor: int) -> TraceWriter:
        return self.writer

    def close(self, last_step: int | None) -> None:
        self.writer.close(last_step)
