"""The launcher: one network, N worker processes, one zenoh mesh, one result.

``run_processes(net, steps, workers=N, ...)`` (and ``neuromesh run``) maps the network, places the
cores on workers, opens the launcher's zenoh session (peer, multicast scouting off, listening on an
explicit ``tcp/127.0.0.1:<free port>``), serves the job on ``neuromesh/<run>/job``, starts the
workers it is to spawn as subprocesses (each listening on its own free port and connecting to the
launcher and to the workers started before it: a full mesh without gossip), and then only listens:
for liveliness tokens, for results, for worker 0's progress (``on_step``), for worker processes that
exit. It never steps anything itself.

The network travels in the job (a zenoh query), not as a file path: a worker on another host
needs only an endpoint, and the file's sha256 is checked on arrival.

Endings: all results in -> ``stop`` -> every process exits. A failure (a result with an error, a
token that vanishes before its result, a process that dies, a worker that never joins, SIGINT or
SIGTERM at the launcher: Ctrl-C, ``kill``; a second one ends it at once) -> ``abort``
to everyone, the survivors report what they have (up to their last completed step), ``stop``, and
whatever has not exited a few seconds later is SIGKILLed and reaped: no process outlives the launcher's
return. The caller gets a ``MeshResult`` or a ``MeshError`` that carries the partial one.
"""

from __future__ import annotations

import json
import logging
import os
import queue
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zenoh

from .. import netfile
from ..core.kernel import N_COUNTERS
from ..flat import flatten
from ..inputs import SpikeSchedule
from ..mapping import CoreLimits, map_network
from ..network import Network
from ..placement import auto_placement, check_placement
from ..trace.manifest import NETWORK_FILE, build_manifest, finish_manifest, new_run_id, write_manifest
from ..trace.probes import TraceOptions, probe_ids
from ..trace.records import merge_parts
from ..trace.run import check_new_run_dir
from ..trace.writer import TraceWriter, worker_file
from ..transport import control, keys
from ..transport.control import ControlError, Job, WorkerResult
from ..transport.membership import Membership
from ..transport.session import session as zenoh_session
from ..transport.zenoh_config import DEFAULT_LEASE_MS, free_ports, mesh_config, read_config
from .local import RunResult
from .plan import make_plan
from .signals import event_queue, handling, once_then_interrupt
from .worker import lost_message

log = logging.getLogger(__name__)

MESH_FILE = "mesh.json"


@dataclass
class MeshResult(RunResult):
    """A ``RunResult`` plus what the mesh adds: run id, placement, per-worker statistics, errors.
    ``steps`` is the last step completed everywhere (the requested count when ``ok``)."""

    run_id: str = ""
    placement: np.ndarray | None = None
    workers: list[dict] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    endpoints: dict = field(default_factory=dict)
    # the launcher was interrupted (Ctrl-C, SIGTERM) and every worker still reported: the probes are whole up
    # to ``steps``, so a caller may keep the run as stopped early (each worker's counters are up to its own
    # last step, at most a step or two past ``steps``)
    interrupted: bool = False

    @property
    def ok(self) -> bool:
        return not self.errors

    @property
    def cpu_s(self) -> float:
        """CPU seconds of all workers while stepping (zenoh's threads included)."""
        return sum(w.get("cpu_s", 0.0) for w in self.workers)


class MeshError(RuntimeError):
    """The run failed; ``result`` holds what was gathered (probes up to the last completed step)."""

    def __init__(self, message: str, result: MeshResult):
        super().__init__(message)
        self.result = result


@dataclass
class MeshInfo:
    """What ``on_ready`` is told once the workers are started (tests and tools attach to the mesh)."""

    run_id: str
    launcher: str  # the launcher's endpoint
    workers: dict[int, str]  # spawned worker -> its endpoint
    pids: dict[int, int]
    out_dir: Path | None


def _endpoint(protocol: str, host: str, port: int) -> str:
    return f"{protocol}/{host}:{port}"


class Launcher:
    def __init__(
        self,
        net: Network,
        steps: int,
        *,
        workers: int = 2,
        schedule: SpikeSchedule | None = None,
        source: str | None = None,
        gateway_worker: bool = False,
        placement=None,
        batching: str = "worker",
        limits: CoreLimits | None = None,
        out_dir: str | Path | None = None,
        run_id: str | None = None,
        lease_ms: int = DEFAULT_LEASE_MS,
        host: str = "127.0.0.1",
        protocol: str = "tcp",
        listen: str | None = None,
        connect: tuple[str, ...] = (),
        spawn: list[int] | None = None,
        gossip: bool = False,
        config: str | Path | None = None,
        shm: bool = True,
        barrier_only: bool = False,
        tap: bool = False,
        step_timeout_s: float = 30.0,
        startup_timeout_s: float = 60.0,
        ready_timeout_s: float = 600.0,
        env: dict[str, str] | None = None,
        on_ready: Callable[[MeshInfo], None] | None = None,
        on_step: Callable[[int], None] | None = None,
        threads: int = 1,
    ):
        if not isinstance(steps, int) or steps < 0:
            raise ValueError(f"steps must be a non-negative integer, got {steps!r}")
        if gateway_worker and workers < 1:
            raise ValueError("a gateway worker needs at least one worker for the cores")
        # with a gateway worker, worker ``workers`` (one more process) runs the input source alone
        self.net, self.steps, self.n = net, steps, workers + int(gateway_worker)
        self.interrupted = False  # by a signal at the launcher (MeshResult.interrupted)
        self.source_worker = workers if gateway_worker else 0
        self.run_id = keys.check_run_id(run_id or new_run_id())
        self.limits = limits or CoreLimits()
        self.flat = flatten(net)
        self.mapping = map_network(self.flat, self.limits)
        if placement is None:
            self.placement = auto_placement(self.mapping, workers, self.source_worker)
        else:
            self.placement = check_placement(placement, self.mapping, workers)
        self.plan = make_plan(self.mapping, self.placement, batching, self.source_worker)
        self.spawn = list(range(self.n)) if spawn is None else sorted(set(spawn))
        if any(not 0 <= k < self.n for k in self.spawn):
            raise ValueError(f"spawn must name workers in 0..{self.n - 1}, got {spawn}")
        self.schedule, self.source, self.batching = schedule, source, batching
        self.out_dir = None if out_dir is None else Path(out_dir)
        if self.out_dir is not None and not barrier_only:
            check_new_run_dir(self.out_dir)
        self.lease_ms, self.gossip, self.config, self.shm = lease_ms, gossip, config, shm
        if config is not None:
            read_config(config)  # a bad file is refused now, not once workers are starting
        self.barrier_only, self.tap = barrier_only, tap
        for name, v in (("step_timeout_s", step_timeout_s), ("startup_timeout_s", startup_timeout_s),
                        ("ready_timeout_s", ready_timeout_s)):  # fmt: skip
            if isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v < float("inf"):
                raise ValueError(f"{name} must be a positive number of seconds, got {v!r}")
        # startup: until each worker has the job (its building token); ready: then until its alive token
        self.step_timeout_s, self.startup_timeout_s = step_timeout_s, startup_timeout_s
        self.ready_timeout_s = ready_timeout_s
        self.env, self.on_ready, self.on_step, self.connect = env, on_ready, on_step, tuple(connect)
        if not isinstance(threads, int) or threads < 1:
            raise ValueError(f"threads must be a positive integer, got {threads!r}")
        self.threads = threads  # per spawned worker (neuromesh worker --threads)
        ports = free_ports(1 + len(self.spawn), host)
        self.endpoint = listen or _endpoint(protocol, host, ports[0])
        self.worker_endpoints = {k: _endpoint(protocol, host, p) for k, p in zip(self.spawn, ports[1:], strict=True)}
        self.manifest: dict | None = None

    # ------------------------------------------------------------------ pieces
    def _job(self) -> Job:
        inputs = None
        if self.source is None and self.plan.source is not None:
            inputs = (self.schedule or SpikeSchedule()).gids_by_step(self.net, self.steps + 1)
        lim = self.limits
        return Job(
            run=self.run_id, n_workers=self.n, steps=self.steps, network=netfile.to_bytes(self.net),
            network_hash=netfile.network_hash(self.net), placement=self.placement.tolist(), batching=self.batching,
            limits={"max_cx": lim.max_cx, "max_in_axons": lim.max_in_axons, "max_out_axons": lim.max_out_axons,
                    "max_syn_bits": lim.max_syn_bits},
            inputs=inputs, source=self.source, source_worker=self.source_worker, barrier_only=self.barrier_only,
            step_timeout_s=self.step_timeout_s, barrier_timeout_s=self.startup_timeout_s + self.ready_timeout_s,
            trace_dir=None if self.out_dir is None or self.barrier_only else str(self.out_dir.resolve()),
            manifest=self.manifest, tap=self.tap,
        )  # fmt: skip

    def _prepare_out_dir(self) -> None:
        if self.out_dir is None or self.barrier_only:
            return
        self.out_dir.mkdir(parents=True, exist_ok=True)
        digest = netfile.save(self.net, self.out_dir / NETWORK_FILE)
        opts = TraceOptions()  # what the workers' recorders use
        self.manifest = build_manifest(
            run_id=self.run_id, net=self.net, network_hash=digest, network_file=NETWORK_FILE, mapping=self.mapping,
            plan=self.plan, steps=self.steps, batching=self.batching, workers=list(range(self.n)),
            trace={"flush_steps": opts.flush_steps, "flush_s": opts.flush_s, "counter_every": opts.counter_every,
                   "fsync": opts.fsync},
            meta={"mesh": {"workers": self.n, "spawned": self.spawn, "lease_ms": self.lease_ms}},
        )  # fmt: skip
        write_manifest(self.out_dir, self.manifest)

    def _worker_cmd(self, k: int) -> list[str]:
        earlier = [self.worker_endpoints[q] for q in self.spawn if q < k]
        cmd = [sys.executable, "-m", "neuromesh.cli.worker", "--run", self.run_id, "--worker", str(k),
               "--listen", self.worker_endpoints[k], "--lease-ms", str(self.lease_ms),
               "--startup-timeout", str(self.startup_timeout_s)]  # fmt: skip
        for ep in [self.endpoint, *earlier]:
            cmd += ["--connect", ep]
        if self.gossip:
            cmd.append("--gossip")
        if self.config is not None:
            cmd += ["--config", str(self.config)]
        if not self.shm:
            cmd.append("--no-shm")
        if self.threads > 1:
            cmd += ["--threads", str(self.threads)]
        return cmd

    # ------------------------------------------------------------------ the run
    def run(self) -> MeshResult:
        self._prepare_out_dir()
        job = self._job().encode()
        events = event_queue()  # also fed by the signal handler below
        logs = self.out_dir if self.out_dir is not None else Path(tempfile.mkdtemp(prefix="neuromesh-logs-"))
        logs.mkdir(parents=True, exist_ok=True)
        cfg = mesh_config(listen=[self.endpoint], connect=self.connect, lease_ms=self.lease_ms, gossip=self.gossip,
                          base=self.config, shm=self.shm)  # fmt: skip
        procs: dict[int, subprocess.Popen] = {}
        results: dict[int, WorkerResult] = {}
        errors: list[str] = []
        t_start = time.monotonic()

        def on_query(q: zenoh.Query) -> None:
            with q:
                q.reply(q.key_expr, job)

        with zenoh_session(cfg) as session:
            rsub = session.declare_subscriber(keys.result(self.run_id, "*"),
                                              lambda s: events.put(("result", s.payload.to_bytes())))  # fmt: skip
            psub = session.declare_subscriber(keys.progress(self.run_id),
                                              lambda s: events.put(("progress", s.payload.to_bytes())))  # fmt: skip
            members = Membership(session, self.run_id, lambda who, p: events.put(("member", who, p)))
            building = Membership(session, self.run_id, lambda who, p: events.put(("building", who, p)),
                                  key=keys.building)  # fmt: skip
            qbl = session.declare_queryable(keys.job(self.run_id), on_query)
            members.join(keys.LAUNCHER)
            try:
                env = dict(os.environ, **(self.env or {}))
                for k in self.spawn:
                    with open(logs / f"worker-{k}.log", "wb") as f:
                        procs[k] = subprocess.Popen(self._worker_cmd(k), stdin=subprocess.DEVNULL, stdout=f,
                                                    stderr=subprocess.STDOUT, env=env)  # fmt: skip
                info = MeshInfo(self.run_id, self.endpoint, dict(self.worker_endpoints),
                                {k: p.pid for k, p in procs.items()}, self.out_dir)  # fmt: skip
                if self.out_dir is not None:
                    (self.out_dir / MESH_FILE).write_text(json.dumps({
                        "run_id": self.run_id, "launcher": self.endpoint,
                        "workers": {str(k): ep for k, ep in self.worker_endpoints.items()},
                        "pids": {str(k): p for k, p in info.pids.items()}}, indent=1))  # fmt: skip
                if self.on_ready is not None:
                    self.on_ready(info)
                # SIGINT and SIGTERM become an event of the watch loop (an abort: the workers report what they
                # have and the manifest says why), not an exception that would leave the record 'running'
                on_signal = once_then_interrupt(lambda s: events.put(("signal", signal.Signals(s).name)))
                with handling(on_signal, (signal.SIGINT, signal.SIGTERM)):
                    results, errors, gone = self._watch(session, events, procs, logs)
                session.put(keys.control(self.run_id), control.command("stop"),
                            congestion_control=zenoh.CongestionControl.BLOCK)  # fmt: skip
                for k in gone:  # lost or silent: a SIGSTOPped worker would never leave by itself
                    if k in procs and procs[k].poll() is None:
                        procs[k].kill()
                self._reap(procs, grace_s=5.0)
            finally:
                self._reap(procs, grace_s=0.0)
                qbl.undeclare()
                building.close()
                members.close()
                psub.undeclare()
                rsub.undeclare()
        try:
            return self._finish(results, errors, time.monotonic() - t_start)
        finally:
            if self.out_dir is None:  # the logs' tails of failed workers are in the errors already
                shutil.rmtree(logs, ignore_errors=True)

    def _watch(self, session, events: queue.SimpleQueue, procs: dict[int, subprocess.Popen], logs: Path):
        """Collect results until every worker has reported or is known gone; the first failure aborts all."""
        results: dict[int, WorkerResult] = {}
        gone: dict[int, str] = {}
        errors: list[str] = []
        arrived: set[int] = set()  # have the job (building token): their startup is over
        joined: set[int] = set()  # built and subscribed (alive token)
        aborted_at: float | None = None
        start_deadline = time.monotonic() + self.startup_timeout_s
        ready_deadline = start_deadline + self.ready_timeout_s
        grace = 2 * self.lease_ms / 1000 + 5.0

        def fail(msg: str) -> None:
            nonlocal aborted_at
            errors.append(msg)
            log.error("run %s: %s", self.run_id, msg)
            if aborted_at is None:
                aborted_at = time.monotonic()
                session.put(keys.control(self.run_id), control.command("abort", msg),
                            congestion_control=zenoh.CongestionControl.BLOCK)  # fmt: skip

        def lose(w: int, msg: str) -> None:
            """Worker w is gone or given up on: the run fails, with where a spawned one was (its log)."""
            gone[w] = msg
            fail(msg + (self._stacks(procs[w], logs / f"worker-{w}.log") if w in procs else ""))

        while True:
            pending = [w for w in range(self.n) if w not in results and w not in gone]
            if not pending:
                break
            now = time.monotonic()
            if aborted_at is not None and now > aborted_at + grace:
                for w in pending:
                    gone[w] = f"worker {w}: no result within {grace:.0f} s of the abort"
                    errors.append(gone[w])
                break
            for w in pending:
                if now > start_deadline and w not in arrived | joined:
                    lose(w, f"worker {w} did not get the job of run {self.run_id} within {self.startup_timeout_s} s "
                            "(never reached the launcher)")  # fmt: skip
                elif now > ready_deadline and w not in joined:
                    lose(w, f"worker {w} got the job of run {self.run_id} but was not ready within "
                            f"{self.ready_timeout_s} s more (still building its actors)")  # fmt: skip
            try:
                ev = events.get(timeout=0.05)
            except queue.Empty:
                ev = None
            if ev is not None and ev[0] == "result":
                try:
                    r = WorkerResult.decode(ev[1])
                except ControlError as e:
                    log.warning("run %s: ignored a malformed result: %s", self.run_id, e)
                    continue
                if not 0 <= r.worker < self.n or r.worker in results:
                    continue
                results[r.worker] = r
                if not r.ok:
                    fail(f"worker {r.worker}: {r.error}")
            elif ev is not None and ev[0] == "progress":
                if self.on_step is not None and ev[1].isdigit() and len(ev[1]) < 20:  # anything else: ignored
                    self.on_step(min(int(ev[1]), self.steps))
            elif ev is not None and ev[0] == "signal":
                self.interrupted = True
                fail(f"interrupted by {ev[1]} at the launcher")
            elif ev is not None and ev[0] in ("member", "building"):
                who, present = ev[1], ev[2]
                if who.isdecimal() and int(who) < self.n:
                    w = int(who)
                    if present:
                        (joined if ev[0] == "member" else arrived).add(w)
                    elif w in results or w in gone:
                        pass
                    elif ev[0] == "member":
                        gone[w] = lost_message(w, self.placement)
                        fail(gone[w])
                    elif w not in joined:  # it vanished before it was ready
                        lose(w, f"worker {w} lost while building its actors (its building token vanished)")
            for k, p in procs.items() if ev is None else ():  # the tokens' events first: theirs say more
                if p.poll() is not None and k not in results and k not in gone:
                    lose(k, f"worker {k} (pid {p.pid}) exited with code {p.returncode} before reporting")
        return results, errors, gone

    @staticmethod
    def _stacks(proc: subprocess.Popen, log_file: Path) -> str:
        """The end of a spawned worker's log; a live one is first asked for its threads' stacks (SIGUSR1:
        faulthandler, cli/worker.py), so a worker that is late says where it is."""
        if proc.poll() is None:
            try:
                proc.send_signal(signal.SIGUSR1)
            except OSError:
                pass
            time.sleep(0.5)
            return _tail(log_file, 40)
        return _tail(log_file)

    def _reap(self, procs: dict[int, subprocess.Popen], grace_s: float) -> None:
        deadline = time.monotonic() + grace_s
        for p in procs.values():
            try:
                p.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()  # SIGKILL: also ends a SIGSTOPped worker
                p.wait()

    def _finish(self, results: dict[int, WorkerResult], errors: list[str], wall: float) -> MeshResult:
        ok = not errors and len(results) == self.n and all(r.ok for r in results.values())
        done = self.steps if ok else min((r.last_step for r in results.values()), default=0)
        probes = self.net.probes
        parts = [p for r in results.values() for p in r.parts]
        merged = merge_parts(probes, [probe_ids(self.net, p) for p in probes], parts, end=None if ok else done)
        counters = sum((r.counters for r in results.values()), np.zeros((self.mapping.n_cores, N_COUNTERS), np.int64))
        stats = [dict(r.stats, worker=w, ok=r.ok, error=r.error, last_step=r.last_step)
                 for w, r in sorted(results.items())]  # fmt: skip
        res = MeshResult(
            merged, counters, done, max((s.get("wall_s", 0.0) for s in stats), default=0.0), self.mapping, self.plan,
            sum(r.synapse_bytes for r in results.values()), run_id=self.run_id, placement=self.placement,
            workers=stats, errors=errors, endpoints={"launcher": self.endpoint, **self.worker_endpoints},
            interrupted=self.interrupted and len(results) == self.n,
        )  # fmt: skip
        if self.out_dir is not None and self.manifest is not None:
            self._write_remote_traces(results, done)
            finish_manifest(self.out_dir, self.manifest, "complete" if ok else "failed", done,
                            None if ok else errors[0])  # fmt: skip
        if self.out_dir is not None:
            doc = {"run_id": self.run_id, "ok": ok, "steps": done, "errors": errors, "launcher_wall_s": wall,
                   "endpoints": res.endpoints, "placement": self.placement.tolist(), "workers": stats}  # fmt: skip
            (self.out_dir / MESH_FILE).write_text(json.dumps(doc, indent=1))
        if not ok:
            raise MeshError(f"run {self.run_id} failed after step {done}: {errors[0] if errors else 'incomplete'}",
                            res)  # fmt: skip
        if self.on_step is not None:
            self.on_step(done)  # the last progress report came up to half a second before the end
        return res

    def _write_remote_traces(self, results: dict[int, WorkerResult], done: int) -> None:
        """Workers that did not write into the run directory (other hosts): their file, from their result."""
        for w, r in results.items():
            path = self.out_dir / worker_file(w)
            if w in self.spawn or path.exists():
                continue
            with TraceWriter(path, worker=w, run_id=self.run_id, probes=self.manifest["probes"]) as tw:
                for part in r.parts:
                    tw.declare(part)
                    for chunk in part.chunks:
                        tw.write_chunk(part.actor, chunk)
                tw.close(r.last_step)


def _tail(path: Path, n: int = 6) -> str:
    try:
        lines = path.read_text(errors="replace").strip().splitlines()[-n:]
    except OSError:
        return ""
    return ("; its log ends:\n    " + "\n    ".join(lines)) if lines else ""


def run_processes(net: Network, steps: int, *, workers: int = 2, **kw) -> MeshResult:
    """Run ``net`` for ``steps`` steps on ``workers`` worker processes over zenoh (keywords: ``Launcher``).
    Raises ``MeshError`` (with the partial result) when the run fails."""
    return Launcher(net, steps, workers=workers, **kw).run()
