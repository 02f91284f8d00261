"""The one-line progress display of the long-running commands (slam, gateway, run)."""

from __future__ import annotations

import sys
import time


class Progress:
    """A one-line progress display on stderr, updated a few times a second."""

    def __init__(self, total: int, enabled: bool = True):
        self.total, self.enabled = total, enabled
        self.last = time.perf_counter()
        self.base: tuple[int, float] | None = None  # the first report: the rate counts from there, after set-up
        self._next = 500  # the first step worth a look (one process calls this every step: it must be cheap)
        self._shown = False

    def __call__(self, t: int) -> None:
        """After step t: every step in one process, about twice a second from a mesh's worker 0."""
        if not self.enabled or (t < self._next and t != self.total):
            return
        self._next = t + 500
        now = time.perf_counter()
        if self.base is not None and now - self.last < 0.5 and t != self.total:
            return
        self.last = now
        if self.base is None:
            self.base = (t, now)
        t0, s0 = self.base
        rate = (t - t0) / (now - s0) if t > t0 else 0.0
        speed = f", {rate:.0f} steps/s, eta {(self.total - t) / rate:.0f} s " if rate else " "
        print(f"\r  step {t}/{self.total} ({100 * t / self.total:.0f}%){speed}", end="", file=sys.stderr,
              flush=True)  # fmt: skip
        self._shown = True

    def done(self) -> None:
        """End the progress line (if one was shown), so that what follows starts a line of its own."""
        if self._shown:
            print(file=sys.stderr)
            self._shown = False


def lag_line(gateway_counters: dict) -> str:
    """How a run paced by the wall clock kept up: a lag that ends above 0.1 s means the mesh was slower
    than real time (a few ms from start-up stay constant)."""
    end, worst = gateway_counters["realtime_lag_end_ms"], gateway_counters["realtime_lag_max_ms"]
    if end > 100:
        return f"behind real time: the last step ran {end / 1000:.2f} s after its time (at most {worst / 1000:.2f} s)"
    return f"kept real time (largest lag {worst} ms)"
