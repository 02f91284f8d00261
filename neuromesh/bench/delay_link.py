"""A TCP link with a fixed one-way delay, on loopback: a robot's Wi-Fi between a gateway and the mesh.

No root and no ``tc netem`` needed: a forwarding proxy on 127.0.0.1 holds every chunk it reads for
``delay_s`` before writing it on, in each direction, in order (``back_s``, if given, for the replies: an
uplink slower than its downlink). A zenoh peer that connects to the proxy's port instead of a worker's
endpoint then sees a link with that latency (bandwidth is the host's).
"""

from __future__ import annotations

import asyncio
import threading
import time

from ..transport.zenoh_config import free_ports

CHUNK = 1 << 16


class DelayLink:
    """``with DelayLink(("127.0.0.1", port), 0.005) as link:`` connect to ``link.endpoint``."""

    def __init__(self, target: tuple[str, int], delay_s: float, back_s: float | None = None):
        back_s = delay_s if back_s is None else back_s
        for name, v in (("delay_s", delay_s), ("back_s", back_s)):
            if not v >= 0:
                raise ValueError(f"{name} must be >= 0, got {v}")
        self.target, self.delay_s, self.back_s = target, delay_s, back_s
        self.port = free_ports(1)[0]
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.bytes = 0  # forwarded, both directions
        self._loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name="delay-link", daemon=True)

    def __enter__(self) -> DelayLink:
        self._thread.start()
        if not self._ready.wait(10):
            raise RuntimeError(f"delay link to {self.target} did not start")
        return self

    def __exit__(self, *exc) -> None:
        asyncio.run_coroutine_threadsafe(self._shutdown(), self._loop).result(5)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(5)

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        self._server = self._loop.run_until_complete(asyncio.start_server(self._accept, "127.0.0.1", self.port))
        self._ready.set()
        try:
            self._loop.run_forever()
        finally:
            self._loop.close()

    async def _shutdown(self) -> None:
        """Close the port and every connection (the pipes' tasks end cancelled, quietly)."""
        self._server.close()
        tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)

    async def _accept(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            up_r, up_w = await asyncio.open_connection(*self.target)
        except OSError:  # the target is not listening (yet): the client retries, as it would a real link
            writer.close()
            return
        await asyncio.gather(self._pipe(reader, up_w, self.delay_s), self._pipe(up_r, writer, self.back_s),
                             return_exceptions=True)  # fmt: skip

    async def _pipe(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter, delay_s: float) -> None:
        """Read as it comes, write each chunk ``delay_s`` after it was read (a queue keeps the order)."""
        held: asyncio.Queue = asyncio.Queue()

        async def read() -> None:
            while data := await reader.read(CHUNK):
                held.put_nowait((time.monotonic() + delay_s, data))
            held.put_nowait((0.0, b""))

        async def write() -> None:
            while True:
                due, data = await held.get()
                if not data:
                    break
                if (wait := due - time.monotonic()) > 0:
                    await asyncio.sleep(wait)
                writer.write(data)
                self.bytes += len(data)
                await writer.drain()
            writer.close()

        await asyncio.gather(read(), write(), return_exceptions=True)
