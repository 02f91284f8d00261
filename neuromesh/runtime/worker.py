"""A worker: one OS process that hosts some of a run's actors and reaches the others over zenoh.

Life of a worker (keys in docs/wire.md):

1. open its zenoh session; subscribe to the run's control key and to the members' liveliness;
2. fetch the job from the launcher's queryable (retrying until the launcher is reachable, for at most
   ``startup_timeout_s``), declare its ``building`` token (the launcher now knows it arrived), rebuild
   the network from the shipped file, map it (the mapper is deterministic: every worker computes the
   launcher's mapping, and checks the core count), make the plan, build *its* actors with the
   engine's own ``build_actors`` and load their kernels (compile them, on a fresh install);
3. declare the spike subscriber (inside ``ZenohTransport``), then its liveliness token, then wait for
   every other member's token, for at most the job's ``barrier_timeout_s``: the start barrier;
4. step; stop early on the first failure: a member's token vanishing (crash, SIGSTOP, link down, with
   the worker, its cores and the last completed step in the message), a conflicting envelope, an
   abort from the launcher, no progress for ``step_timeout_s``;
5. put its result (probe records up to the last completed step, counters, statistics) and wait for
   the launcher's ``stop`` (or the launcher's token vanishing), however long the other workers take, so
   that nothing it sent is lost to an early close and no peer takes it for lost; then close the session
   (always: zenoh.md §1, the exit hang).
"""

from __future__ import annotations

import asyncio
import copy
import importlib
import logging
import os
import signal
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zenoh

from .. import netfile
from ..core import kernel as K
from ..flat import flatten
from ..mapping import Mapping, map_network
from ..packet import Packet
from ..report import core_ranges
from ..trace.probes import TraceOptions
from ..trace.run import WorkerTrace
from ..transport import keys
from ..transport.control import ControlError, Job, WorkerResult, parse_command
from ..transport.membership import Membership
from ..transport.pump import PumpLoop
from ..transport.session import session as zenoh_session
from ..transport.zenoh_config import DEFAULT_LEASE_MS, mesh_config
from ..transport.zenoh_transport import MeshAbort, ZenohTransport
from .compile_lock import compile_lock
from .local import build_actors
from .plan import make_plan
from .source import ScheduleSource, Source

log = logging.getLogger(__name__)

EXIT_OK, EXIT_FAILED, EXIT_NO_JOB = 0, 1, 2


@dataclass
class WorkerOptions:
    run: str
    worker: int
    listen: list[str] = field(default_factory=list)
    connect: list[str] = field(default_factory=list)
    lease_ms: int = DEFAULT_LEASE_MS
    gossip: bool = False
    config: str | None = None  # zenoh JSON5 file laid under the mesh settings (TLS, credentials, ACL)
    shm: bool = True
    startup_timeout_s: float = 60.0
    trace_dir: str | None = None  # overrides the job's (a worker on another host writes locally)
    threads: int = 1  # parts of each batch stepping at once (a host with cores to spare; CoreBatch.set_parts)


class _Silent:
    """The unit of the barrier-floor bench: no state, never spikes, so only the protocol is measured."""

    gids = np.zeros(0, np.int64)
    cores: list[int] = []

    def group_outputs(self, me: int, actor_of_core: np.ndarray) -> None:
        pass  # it never sends spikes

    def step(self, t: int, packets: list[Packet]) -> dict:
        return {}

    def caught_up(self) -> None:
        pass  # as the source it replaces: nothing to report


def resolve_source(spec: str):
    """``"package.module:factory"`` -> the factory (called with the mapping, returns a Source)."""
    mod, _, attr = spec.partition(":")
    if not mod or not attr:
        raise ValueError(f"source must be 'module:factory', got {spec!r}")
    return getattr(importlib.import_module(mod), attr)


def lost_message(who: int, placement: np.ndarray, done: int | None = None, last_env: int | None = None) -> str:
    """The error every member reports when worker ``who`` vanishes."""
    cores = np.nonzero(placement == who)[0].tolist()
    msg = f"worker {who} (cores {core_ranges(cores)}) lost: its liveliness token vanished (crashed, stopped or cut off)"
    if done is not None:
        msg += f"; last completed step here: {done}"
    if last_env is not None:
        msg += f"; its last envelope here was for step {last_env}"
    return msg


class Worker:
    def __init__(self, opts: WorkerOptions):
        keys.check_run_id(opts.run)
        self.o = opts
        self.job: Job | None = None
        self.transport: ZenohTransport | None = None
        self.actors: list = []
        self.state = "starting"  # starting -> running -> reported
        self._closed = False  # set when the session is closing: zenoh's threads then post nothing more
        self._building = None  # the building token, declared once the job is here

    # ------------------------------------------------------------------ events (loop thread)
    def _fail(self, exc: BaseException) -> None:
        if not self._failure.done():
            self._failure.set_result(exc)

    def _on_member(self, who: str, present: bool) -> None:
        if present:
            return
        if who == keys.LAUNCHER:
            # logged even when another failure came first: the launcher's token and a peer's (a peer that saw
            # the launcher go and left) vanish over different links, in either order
            log.warning("worker %d: the launcher is gone (its liveliness token vanished)", self.o.worker)
            self._fail(MeshAbort("the launcher is gone (its liveliness token vanished)"))
            self._stopped.set()
        elif self.state == "running" and self.job is not None and who.isdecimal() and int(who) < self.job.n_workers:
            w = int(who)
            self._fail(MeshAbort(lost_message(w, self.placement, self.done_step(), self.transport.last_from(w))))

    def _on_command(self, data: bytes) -> None:
        try:
            cmd, reason = parse_command(data)
        except ControlError as e:
            log.warning("worker %d: ignored a bad control message: %s", self.o.worker, e)
            return
        if cmd == "abort" or self.state != "reported":
            why = f": {reason}" if reason else ""
            self._fail(MeshAbort(f"stopped by the launcher{why}; last completed step here: {self.done_step()}"))
        if cmd == "stop":
            self._stopped.set()

    def done_step(self) -> int:
        """The last step every local actor completed."""
        return min((a.last_step for a in self.actors), default=0)

    # ------------------------------------------------------------------ the run
    def run(self) -> int:
        with asyncio.Runner(loop_factory=PumpLoop) as runner:  # the transport receives on this loop's thread
            return runner.run(self._main())

    async def _main(self) -> int:
        loop = asyncio.get_running_loop()
        self._failure = loop.create_future()
        self._stopped = asyncio.Event()
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, self._fail, MeshAbort(f"worker {self.o.worker} got signal {sig.name}"))
        o = self.o
        cfg = mesh_config(listen=o.listen, connect=o.connect, lease_ms=o.lease_ms, gossip=o.gossip, base=o.config,
                          shm=o.shm)  # fmt: skip
        with zenoh_session(cfg) as session:
            ctl = session.declare_subscriber(
                keys.control(o.run), lambda s: self._call(loop, self._on_command, s.payload.to_bytes())
            )
            members = Membership(session, o.run, lambda who, p: self._call(loop, self._on_member, who, p))
            try:
                return await self._serve(session, members)
            finally:
                self._closed = True
                if self.transport is not None:
                    self.transport.close()
                if self._building is not None:
                    self._building.undeclare()
                members.close()
                ctl.undeclare()

    def _call(self, loop, fn, *args) -> None:
        """From a zenoh thread onto the loop (dropped once the worker is closing)."""
        if not self._closed:
            try:
                loop.call_soon_threadsafe(fn, *args)
            except RuntimeError:
                pass

    async def _fetch_job(self, session: zenoh.Session) -> Job:
        deadline = time.monotonic() + self.o.startup_timeout_s
        while True:
            for reply in session.get(keys.job(self.o.run), timeout=2.0):
                if reply.ok is not None:
                    return Job.decode(reply.ok.payload.to_bytes())
            if time.monotonic() > deadline:
                raise MeshAbort(f"no launcher answered on {keys.job(self.o.run)} within {self.o.startup_timeout_s} s")
            if self._failure.done():
                raise self._failure.result()
            await asyncio.sleep(0.05)

    async def _serve(self, session: zenoh.Session, members: Membership) -> int:
        o, me = self.o, self.o.worker
        try:
            self.job = job = await self._fetch_job(session)
        except (MeshAbort, ControlError) as e:
            log.error("worker %d: %s", me, e)
            return EXIT_NO_JOB
        self._building = session.liveliness().declare_token(keys.building(o.run, me))
        t_job = time.perf_counter()
        log.info("worker %d: job for run %s (%d workers, %d steps)", me, o.run, job.n_workers, job.steps)
        loop = asyncio.get_running_loop()
        net = netfile.from_bytes(job.network, "the job's network")
        if job.barrier_only:
            net.probes = []
        flat = flatten(net)
        mapping = map_network(flat, job.core_limits())
        if mapping.n_cores != len(job.placement):
            log.error("worker %d: the mapping has %d cores, the launcher placed %d", me, mapping.n_cores,
                      len(job.placement))  # fmt: skip
            return EXIT_NO_JOB
        self.placement = np.asarray(job.placement, np.int64)
        plan = make_plan(mapping, self.placement, job.batching, job.source_worker)
        mine = plan.actors_of_worker(me)
        axons_of = {a: _axons(mapping, plan.actor_cores[a]) for a in mine}
        self.transport = tr = ZenohTransport(session, o.run, me, plan, job.steps, axons_of, loop, self._fail)
        trace = None
        trace_dir = o.trace_dir or job.trace_dir
        if trace_dir is not None and job.manifest is not None and not job.barrier_only:
            Path(trace_dir).mkdir(parents=True, exist_ok=True)
            trace = WorkerTrace.open(trace_dir, me, job.manifest, TraceOptions(run_id=o.run))
        tap = None
        if job.tap and not job.barrier_only:
            from ..trace.tap import TapPublisher

            tap = TapPublisher(session, o.run)
        source = None
        if job.source is not None:
            source = resolve_source(job.source)
        elif job.inputs is not None:
            source = lambda m: ScheduleSource(m, flat.n, job.inputs)  # noqa: E731
        built = build_actors(net, flat, mapping, plan, tr, job.steps, actor_ids=mine, source=source,
                             unit_factory=(lambda a: _Silent()) if job.barrier_only else None, trace=trace,
                             tap=tap, threads=o.threads)  # fmt: skip
        self.actors = built.actors
        tr.inboxes = {a.id: a.inbox for a in built.actors}
        if any(getattr(a.unit, "paced", False) for a in built.actors):
            tr.send_at_once()
        _warm_up([a.unit for a in built.actors])

        members.join(me)
        parts = {a: b.n_parts for a, b in built.batches.items()}
        log.info("worker %d: built actors %s (parts per batch %s) in %.1f s; waiting for the other members", me,
                 mine, parts, time.perf_counter() - t_job)  # fmt: skip
        want = {str(w) for w in range(job.n_workers)} | {keys.LAUNCHER}
        missing = await self._wait_members(members, want, job.barrier_timeout_s)
        error: BaseException | None = None
        wall = cpu = 0.0
        if self._failure.done():  # the launcher's abort (it names who was late) or a peer lost
            error = self._failure.result()
        elif missing:
            error = MeshAbort(f"members {sorted(missing)} were not ready within {job.barrier_timeout_s} s")
        else:
            self.state = "running"
            log.info("worker %d: every member is here; stepping", me)
            t0, c0 = time.perf_counter(), time.process_time()
            report = None
            if me == 0:  # the workers step within one step of each other: one of them speaks for the mesh
                report = lambda t: session.put(keys.progress(o.run), str(t).encode())  # noqa: E731
            error = await self._step(job, report)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        self.state = "reported"
        last = self.done_step()
        for r in built.recorders:
            r.finish()
        if tap is not None:
            tap.close()
        if trace is not None:
            trace.close(last)
        if error is not None:
            log.error("worker %d: %s", me, error)
        else:
            log.info("worker %d: %d steps in %.3f s (%.3f s CPU)", me, job.steps, wall, cpu)
        res = WorkerResult(
            me, error is None, None if error is None else str(error), last, [r.part for r in built.recorders],
            built.counters(mapping), built.synapse_bytes,
            {"wall_s": wall, "cpu_s": cpu, "barrier_wait_s": sum(a.barrier_wait_s for a in self.actors),
             "actors": mine, "parts": [parts.get(a, 1) for a in mine],
             "cores": np.nonzero(self.placement == me)[0].tolist(), "pid": os.getpid(), "host": socket.gethostname(),
             "source": {k: v for a in self.actors if isinstance(a.unit, Source) for k, v in a.unit.stats().items()},
             **tr.stats()},
        )  # fmt: skip
        session.put(keys.result(o.run, me), res.encode(), congestion_control=zenoh.CongestionControl.BLOCK)
        # Stay, token and all, until the launcher says stop (or its own token vanishes: _on_member). A worker
        # whose cores finished long before the others' (a part of the network not linked to theirs) used to
        # leave after 60 s, and the others, still stepping, took its vanished token for a crash.
        await self._stopped.wait()
        return EXIT_OK if error is None else EXIT_FAILED

    async def _wait_members(self, members: Membership, want: set[str], timeout_s: float) -> set[str]:
        """The start barrier: every member's token seen (returns those missing at the deadline)."""
        deadline = time.monotonic() + timeout_s
        while not want <= members.present and time.monotonic() < deadline and not self._failure.done():
            await asyncio.sleep(0.005)
        return want - members.present

    async def _step(self, job: Job, report: Callable[[int], None] | None = None) -> BaseException | None:
        """Run the actors until they finish or the first failure; returns the failure (None: all steps done).
        ``report`` is told the last completed step as the watchdog checks it (the launcher's progress)."""
        tasks = [asyncio.ensure_future(a.run(job.steps)) for a in self.actors]
        everything = asyncio.gather(*tasks)
        watchdog = asyncio.ensure_future(self._watch(job.step_timeout_s, report))
        try:
            await asyncio.wait([everything, self._failure], return_when=asyncio.FIRST_COMPLETED)
        finally:
            watchdog.cancel()
        if everything.done() and everything.exception() is None:
            return None
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        if not everything.cancelled():
            everything.exception()  # retrieved, so asyncio does not log it
        if self._failure.done():
            return self._failure.result()
        return everything.exception()

    async def _watch(self, timeout_s: float, report: Callable[[int], None] | None) -> None:
        """No step anywhere in this worker for ``timeout_s``: say which envelope is missing and stop. A worker
        that holds only the leading input source never stops for this: it waits on nothing but its receivers'
        tokens, which come every ACK_EVERY of their steps and not at all while it ends ahead of them; a
        stalled mesh is seen by the workers that wait on its data, and the launcher then aborts the run."""
        only_leads = all(a.lead for a in self.actors)
        seen, since = -1, time.monotonic()
        while True:
            await asyncio.sleep(min(0.5, timeout_s / 4))
            progress = sum(a.last_step for a in self.actors)
            if progress != seen:
                seen, since = progress, time.monotonic()
                if report is not None:
                    report(self.done_step())
            elif not only_leads and time.monotonic() - since > timeout_s:
                step, waiting = self.transport.waiting_for()
                self._fail(MeshAbort(f"no progress for {timeout_s} s after step {self.done_step()}: step {step} "
                                     f"still waits for envelopes from workers {waiting}"))  # fmt: skip
                return


def _warm_up(units: list) -> None:
    """Step a throw-away copy of each unit once, before the start barrier: the first call of a numba
    kernel in a process loads it from the cache (~1 s CPU on this machine), which would otherwise
    land in the first step and in every timing. The packet check is loaded for both kinds of array it
    sees: the wire's (read-only, np.frombuffer) and the engine's own."""
    with compile_lock():  # the other workers starting now wait, then load what this one compiled
        lut = np.zeros(1, np.int64)
        for a in (np.frombuffer(bytes(4), np.uint32), np.zeros(1, np.uint32)):
            K.translate_axons(a, a, a, lut, lut, np.empty(1, np.int64))
        for u in units:
            try:
                copy.deepcopy(u).step(1, [])
            except Exception as e:  # a user source that cannot be copied or stepped early: it warms up live
                log.debug("warm-up of %s skipped: %s", type(u).__name__, e)


def _axons(mapping: Mapping, cores: list[int]) -> dict[int, int]:
    """Input axons of each chip core of an actor (input ports have none: nothing may be sent to them)."""
    return {c: len(mapping.in_axons[c]) for c in cores if c < mapping.n_cores}


def run_worker(opts: WorkerOptions) -> int:
    return Worker(opts).run()
