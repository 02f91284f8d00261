"""The pump loop (neuromesh/transport/pump.py): a loop blocked on a zenoh channel still sees samples,
timers, other threads' callbacks and signals. Each test fails by hanging (bounded by ``wait_for``)
if the mechanism it checks is missing."""

from __future__ import annotations

import asyncio
import os
import signal
import threading
import time
import uuid

import zenoh

from neuromesh.transport import pump
from neuromesh.transport.pump import PumpLoop
from neuromesh.transport.session import session as zenoh_session
from neuromesh.transport.zenoh_config import free_ports, mesh_config

LIMIT_S = 5.0  # generous: what is checked is that it happens at all, not how fast
ENDPOINT = ""  # where the session of the running test listens
CAPACITY = 64  # samples the test channel holds; a put into a full channel waits for room


class ChannelSource:
    """The smallest pump source: a FIFO subscriber whose samples are appended to ``got``."""

    def __init__(self, session: zenoh.Session, prefix: str, capacity: int = CAPACITY):
        self.key_wake = f"{prefix}/wake"
        self.sub = session.declare_subscriber(f"{prefix}/*", zenoh.handlers.FifoChannel(capacity))
        self.pub = session.declare_publisher(self.key_wake, allowed_destination=zenoh.Locality.SESSION_LOCAL)
        self.got: list[bytes] = []
        self.wakes = 0
        self.on_data = None

    def _handle(self, s: zenoh.Sample) -> None:
        if str(s.key_expr) == self.key_wake:
            self.wakes += 1
        else:
            self.got.append(s.payload.to_bytes())
            if self.on_data is not None:
                self.on_data()

    def drain(self) -> int:
        n = 0
        while (s := self.sub.try_recv()) is not None:
            self._handle(s)
            n += 1
        return n

    def wait(self) -> None:
        self._handle(self.sub.recv())
        self.drain()

    def wake(self) -> None:
        self.pub.put(b"")


def _run(coro_fn):
    """Run ``coro_fn(session, source, key prefix, loop)`` on an armed pump loop."""
    global ENDPOINT
    port = free_ports(1)[0]
    ENDPOINT = f"tcp/127.0.0.1:{port}"
    prefix = f"pumptest/{uuid.uuid4().hex[:8]}"
    with zenoh_session(mesh_config(listen=[ENDPOINT], connect=[])) as s:
        with asyncio.Runner(loop_factory=PumpLoop) as runner:
            src = ChannelSource(s, prefix)
            loop = runner.get_loop()
            loop.pump.attach(src)
            # if the mechanism under test is broken the loop never leaves its wait (and no timer of its
            # own can fire): a data sample after LIMIT_S ends the wait, and the test fails on the flag
            fired = threading.Event()

            def rescue() -> None:
                fired.set()
                while src.sub.try_recv() is not None:  # room, in case a put waits on a full channel
                    pass
                s.put(f"{prefix}/guard", b"guard")

            guard = threading.Timer(LIMIT_S, rescue)
            guard.start()
            try:
                result = runner.run(coro_fn(s, src, prefix, loop))
            finally:
                guard.cancel()
                loop.pump.detach()
            assert not fired.is_set(), f"the loop stayed blocked for {LIMIT_S} s"
            return result


def test_samples_from_another_session_resolve_a_waiting_future():
    async def main(s, src, prefix, loop):
        done = loop.create_future()
        src.on_data = lambda: done.done() or done.set_result(list(src.got))
        port = free_ports(1)[0]
        other_cfg = mesh_config(listen=[f"tcp/127.0.0.1:{port}"], connect=[ENDPOINT])
        with zenoh_session(other_cfg) as other:
            stop = threading.Event()

            def put_until_heard() -> None:  # until the subscription has reached the other session
                while not stop.wait(0.1):
                    other.put(f"{prefix}/1", b"hello")

            threading.Thread(target=put_until_heard, daemon=True).start()
            try:
                return (await done)[:1]
            finally:
                stop.set()

    assert _run(main) == [b"hello"]


def test_work_made_by_queued_samples_runs_without_waiting_for_more(monkeypatch):
    """A sample queued while the loop was busy resolves a future when the loop drains it; the loop
    must then run that future's callbacks rather than block for a next sample that never comes."""
    monkeypatch.setattr(pump, "TICK_S", 3600.0)

    async def main(s, src, prefix, loop):
        done = loop.create_future()
        src.on_data = lambda: done.done() or done.set_result(list(src.got))
        s.put(f"{prefix}/1", b"local")  # session-local delivery: in the channel before the loop idles
        return await done

    assert _run(main) == [b"local"]


def test_a_post_from_the_loop_thread_does_not_put_into_its_own_full_channel():
    """The loop thread is not blocked while it posts, so it must not wake itself: with its channel full
    that put would wait for room only the loop thread itself can make."""

    async def main(s, src, prefix, loop):
        for _ in range(CAPACITY):  # fill the channel (session-local delivery is immediate)
            s.put(f"{prefix}/1", b"x")
        fut = loop.create_future()
        loop.call_soon_threadsafe(fut.set_result, "ran")
        return await fut, len(src.got)

    assert _run(main) == ("ran", CAPACITY)


def test_a_timer_fires_while_the_loop_is_blocked_on_the_channel():
    async def main(s, src, prefix, loop):
        t0 = time.monotonic()
        await asyncio.sleep(0.3)  # nothing arrives: only the timer thread's wake ends the wait
        return time.monotonic() - t0, src.wakes

    took, wakes = _run(main)
    assert took >= 0.3 and wakes >= 1


def test_call_soon_threadsafe_from_another_thread_wakes_the_loop(monkeypatch):
    monkeypatch.setattr(pump, "TICK_S", 3600.0)  # only the post itself can end the wait

    async def main(s, src, prefix, loop):
        fut = loop.create_future()
        threading.Timer(0.2, lambda: loop.call_soon_threadsafe(fut.set_result, "posted")).start()
        return await fut

    assert _run(main) == "posted"


def test_a_signal_handler_runs_while_the_loop_is_blocked():
    async def main(s, src, prefix, loop):
        fut = loop.create_future()
        loop.add_signal_handler(signal.SIGUSR1, lambda: fut.done() or fut.set_result("signalled"))
        try:
            threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGUSR1)).start()
            return await fut
        finally:
            loop.remove_signal_handler(signal.SIGUSR1)

    assert _run(main) == "signalled"


def test_detached_the_loop_waits_in_epoll_again():
    async def main(s, src, prefix, loop):
        loop.pump.detach()
        s.put(f"{prefix}/1", b"queued")  # session-local: queued in the channel, but nobody drains it now
        await asyncio.sleep(0.05)
        return list(src.got)

    assert _run(main) == []
