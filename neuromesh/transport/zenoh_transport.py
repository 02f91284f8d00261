"""The zenoh transport: actors on other workers are reached with one envelope per (worker, step).

Sending (event-loop thread). ``send(dst, packet)`` to an actor of this worker goes straight into its
inbox, as in one process. Packets for another worker are held until every local actor that talks to
that worker has sent its packet of the step, then go out as one envelope on
``neuromesh/<run>/spikes/<dst>/<me>`` (BLOCK, REAL_TIME, express: the envelope is a barrier token
and must be neither dropped nor batched behind others). Holding them costs nothing in steps: a
receiver needs every packet of step t anyway before it may start t + 1.

Tokens to the input source (a gateway on a worker of its own) go out only every ACK_EVERY steps and
at the link's last step: the source needs nothing from the mesh but flow control, and leads it by
``Plan.lead`` steps (> ACK_EVERY), so each such envelope stands for the steps since the one before.
The other way, the source's worker holds its envelopes and sends them in bundles of up to
envelope.BUNDLE while it is more than BUNDLE_AHEAD steps ahead of a receiver's last token: that
receiver has enough to step on meanwhile, so a bundle adds no wait, and the source's zenoh messages
no longer cost one per step and receiver. Closer, each envelope goes at once, and always from a source
paced by the clock (``send_at_once``): its receivers wait for it, and over a slow link its tokens
would make it look far ahead when it is not.

Receiving (the event-loop thread). Envelopes queue in a zenoh FIFO channel; the worker's loop
(``pump.PumpLoop``) takes them whenever it would otherwise sleep, blocking on the channel itself
when there is nothing else to do, so no Python callback thread and no loop wake-up sit between a
socket and an inbox (pump.py has the measurements). Each envelope is decoded and checked against the
plan, and a *completed* step (all workers that send here have delivered it) is filed into inboxes.
Checks, in order (docs/wire.md has the table):

  rejected, counted, logged once per sender, the run goes on (a legitimate envelope still arrives):
    ``sender``     key or payload names a worker that does not send here
    ``garbage``    not msgpack;  ``format``: not an envelope, or a bundle of < 2 or > BUNDLE;  ``version``:
                   unknown schema version (each envelope of a bundle is checked as if it came alone)
    ``run``        the payload's run id is not this run's
    ``step``       the step is outside the window [next, next + 2] (+ the source's lead on links to or
                   from its worker; or nothing is due from the sender at that step, or it is a token
                   to the source off the ACK_EVERY grid); steps older than ``HISTORY`` land here too
    ``packet`` / ``content``  a malformed packet, an actor pair that is not an edge of the plan, a
                   missing or repeated pair, an unknown core or an axon id beyond the core's axons
    ``duplicate``  a byte-identical copy of an envelope already accepted (a replay: harmless)

  abort the run (``MeshAbort``):
    a second, *different*, well-formed envelope for a (sender, step) already accepted: two parties
    publish under the run's keys and there is no telling which one is genuine; the results may
    already be affected, so the run stops rather than continue on doubtful data (use the secured
    config to keep third parties out).

Nothing reaches an inbox (or core state) before all of an envelope has passed.
"""

from __future__ import annotations

import asyncio
import bisect
import logging
from collections import Counter, deque
from collections.abc import Callable

import msgpack
import numpy as np
import zenoh

from ..core import kernel as K
from ..packet import Packet, PacketError
from ..runtime.inbox import WINDOW, Inbox
from ..runtime.plan import Plan
from . import keys
from .envelope import BUNDLE, EnvelopeError, bundle, decode, encode, unbundle

log = logging.getLogger(__name__)

HISTORY = 512  # steps for which accepted envelopes are remembered, to tell replays from forgeries
FIFO = 4096  # envelopes the channel holds before zenoh's receiving task waits (no peer is > window steps ahead)
ACK_EVERY = 16  # steps between the envelopes of tokens to a leading source (each stands for those since the last)
BUNDLE_AHEAD = 64  # steps a leading source must be ahead of a receiver's last token to hold its envelopes
DRAIN = 256  # samples handled before the loop gets to run its actors again
WAKE = "wake"  # the key chunk of the session-local samples that interrupt a blocked wait (pump.py)


class MeshAbort(RuntimeError):
    """An error that stops the run on this worker (a peer lost, conflicting envelopes, a stall)."""


class _Piecewise:
    """A value that changes only at a few steps: actors send from their first step to their last, so
    who sends what to whom changes only at the break points (first steps 0 / 1, last steps T - 1 / T)."""

    def __init__(self, cuts: list[int], values: list, before):
        self.cuts, self.values, self.before = cuts, values, before
        self._lo, self._hi, self._v = 0, -1, before  # the piece of the last lookup (none yet)

    def at(self, step: int):
        if self._lo <= step < self._hi:  # the piece of the last lookup: all but a few times per run
            return self._v
        i = bisect.bisect_right(self.cuts, step) - 1
        self._lo = self.cuts[i] if i >= 0 else -1
        self._hi = self.cuts[i + 1] if i + 1 < len(self.cuts) else 1 << 62
        self._v = self.values[i] if i >= 0 else self.before
        return self._v

    def next_cut(self, step: int) -> int | None:
        i = bisect.bisect_right(self.cuts, step)
        return self.cuts[i] if i < len(self.cuts) else None


def _pairs_by_step(pairs: list[tuple[int, int]], span: dict[int, tuple[int, int]]) -> _Piecewise:
    """The (sending actor, receiving actor) pairs active at each step."""
    cuts = sorted({span[a][0] for a, _ in pairs} | {span[a][1] + 1 for a, _ in pairs})
    values = [frozenset((a, b) for a, b in pairs if span[a][0] <= lo <= span[a][1]) for lo in cuts]
    return _Piecewise(cuts, values, frozenset())


def _count(pairs: _Piecewise) -> _Piecewise:
    return _Piecewise(pairs.cuts, [len(v) for v in pairs.values], 0)


def _axon_luts(n_axons: dict[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """An actor's cores as the tables of kernel.translate_axons: (0 for a core of the actor, -1 for any
    other; the core's number of input axons), so that an envelope is checked by the same compiled pass
    as the batch that later translates it."""
    size = max(n_axons, default=-1) + 1
    base, nax = np.full(size, -1, np.int64), np.zeros(size, np.int64)
    for c, n in n_axons.items():
        base[c], nax[c] = 0, n
    return base, nax


class ZenohTransport:
    """The ``Transport`` of one worker. ``inboxes`` (actor -> Inbox) must be filled before the run."""

    def __init__(
        self,
        session: zenoh.Session,
        run: str,
        me: int,
        plan: Plan,
        steps: int,
        axons_of: dict[int, dict[int, int]],
        loop: asyncio.AbstractEventLoop,
        on_abort: Callable[[BaseException], None],
    ):
        self.session, self.run, self.me, self.plan = session, run, me, plan
        self.on_abort = on_abort
        self.inboxes: dict[int, Inbox] = {}
        self._luts = {a: _axon_luts(n) for a, n in axons_of.items()}  # local actor -> its cores' axon tables
        self.worker_of = list(plan.actor_worker)
        span = {a: (plan.first_step(a), plan.first_step(a) + steps - 1) for a in range(plan.n_actors)}
        local = set(plan.actors_of_worker(me))
        out: dict[int, list] = {}
        inc: dict[int, list] = {}
        for b in range(plan.n_actors):
            for a in plan.neighbours[b]:  # b receives from a
                wa, wb = self.worker_of[a], self.worker_of[b]
                if wa == wb:
                    continue
                if b in local:
                    inc.setdefault(wa, []).append((a, b))
                if a in local:
                    out.setdefault(wb, []).append((a, b))
        self._out_count = {w: _count(_pairs_by_step(p, span)) for w, p in out.items()}
        self._in_sched = {w: _pairs_by_step(p, span) for w, p in inc.items()}
        cuts = sorted({c for sc in self._in_sched.values() for c in sc.cuts})
        self._senders = _Piecewise(cuts, [frozenset(w for w, sc in self._in_sched.items() if sc.at(c)) for c in cuts],
                                   frozenset())  # fmt: skip
        self.senders = sorted(inc)  # workers that send here
        self.receivers = sorted(out)
        lead = 0 if plan.source is None else plan.lead(plan.source)
        src_w = None if plan.source is None else self.worker_of[plan.source]
        self._window = {x: WINDOW + (lead if src_w in (x, me) else 0) for x in inc}  # steps past next, per sender
        # the source's lead must exceed the acks' spacing (or it would wait for an ack not yet due) and its
        # bundles' reach, and fit in the replay history
        assert lead == 0 or max(ACK_EVERY, BUNDLE + BUNDLE_AHEAD) < lead < HISTORY - WINDOW, (lead, HISTORY)

        def of_source(links: dict[int, list], side: int) -> dict[int, int]:
            """Links on which the leading source is the sender (``side`` 0) or the receiver (1) of every pair
            -> the last step they carry."""
            return {w: max(span[a][1] for a, _ in p) for w, p in links.items()
                    if lead and all(pair[side] == plan.source for pair in p)}  # fmt: skip

        # tokens to the source are spaced only where it is alone on its worker: a step is filed here only once
        # every sender has delivered it, so cores beside the source would wait up to ACK_EVERY steps for
        # tokens they do not need, and the sender of those tokens for the cores
        alone = plan.source is not None and plan.actors_of_worker(src_w) == [plan.source]
        self._acks_out, self._acks_in = (of_source(out, 1), of_source(inc, 1)) if alone else ({}, {})
        self._bundle_to = of_source(out, 0)  # the source's packets, bundled
        self._held: dict[int, list[bytes]] = {w: [] for w in self._bundle_to}
        self.last_step = steps  # cores' last step
        # send side (loop thread)
        self._out: dict[tuple[int, int], list] = {}
        self._packer = msgpack.Packer(use_bin_type=True)
        self._pubs = {
            w: session.declare_publisher(
                keys.spikes(run, w, me),
                congestion_control=zenoh.CongestionControl.BLOCK,
                priority=zenoh.Priority.REAL_TIME,
                express=True,
            )
            for w in self.receivers
        }
        # receive side (loop thread)
        self._next = self._first_due(0)
        self._pending: dict[int, dict[int, list]] = {}
        self._seen: dict[tuple[int, int], bytes] = {}  # accepted envelopes of the last HISTORY steps
        self._seen_order: deque = deque()
        self._last_from: dict[int, int] = {}
        self._closed = False
        self._aborted = False
        self._logged: set[str] = set()
        self._src_of_key: dict[str, int] = {}
        self.rejected: Counter = Counter()
        self.rejected_by_sender: Counter = Counter()
        self.envelopes_sent = self.messages_sent = self.bytes_sent = self.envelopes_received = self.bytes_received = 0
        self._wake_key = keys.spikes(run, me, WAKE)
        self._wake = session.declare_publisher(self._wake_key, allowed_destination=zenoh.Locality.SESSION_LOCAL)
        self._sub = session.declare_subscriber(keys.spikes(run, me, "*"), zenoh.handlers.FifoChannel(FIFO))
        self._pump = getattr(loop, "pump", None)
        if self._pump is None:
            raise TypeError("ZenohTransport needs the loop of pump.PumpLoop (it receives on the loop thread)")
        self._pump.attach(self)

    # ------------------------------------------------------------------ sending (loop thread)
    def send(self, dst: int, packet: Packet) -> None:
        w = self.worker_of[dst]
        if w == self.me:
            self.inboxes[dst].put(packet)
            return
        k = (w, packet.step)
        buf = self._out.get(k)
        if buf is None:
            buf = self._out[k] = []
        buf.append((dst, packet))
        if len(buf) == self._out_count[w].at(packet.step):
            del self._out[k]
            last = self._acks_out.get(w)
            if last is not None and packet.step % ACK_EVERY and packet.step != last:
                return  # tokens to a leading source: the next envelope on the grid stands for these too
            data = encode(self.run, self.me, packet.step, buf, self._packer)
            self.envelopes_sent += 1
            held = self._held.get(w)
            if held is not None:
                held.append(data)
                s = packet.step
                if len(held) < BUNDLE and s != self._bundle_to[w] and s - self._last_from.get(w, -1) > BUNDLE_AHEAD:
                    return
                data = bundle(held, self._packer)
                held.clear()
            self._pubs[w].put(data)
            self.messages_sent += 1
            self.bytes_sent += len(data)

    def send_at_once(self) -> None:
        """Never hold an envelope for a bundle (the worker's source is paced by the clock)."""
        self._held = {}

    # ------------------------------------------------------------------ receiving (loop thread, pump.Source)
    def _first_due(self, step: int) -> int:
        """The first step >= ``step`` at which some worker sends here (past the end: last step + 1)."""
        while step <= self.last_step and not self._senders.at(step):
            nxt = self._senders.next_cut(step)
            step = self.last_step + 1 if nxt is None else nxt
        return min(step, self.last_step + 1)

    def drain(self) -> int:
        """At most DRAIN samples, so that a flood (a fuzzer, a rogue peer) cannot starve the actors."""
        n = 0
        while n < DRAIN and (sample := self._sub.try_recv()) is not None:
            self._on_sample(sample)
            n += 1
        return n

    def wait(self) -> None:
        self._on_sample(self._sub.recv())
        self.drain()

    def wake(self) -> None:
        if not self._closed:
            try:
                self._wake.put(b"")
            except zenoh.ZError:  # the session is closing: nothing is waiting any more
                pass

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        if self._closed or key == self._wake_key:
            return
        try:
            envelopes = unbundle(sample.payload.to_bytes())
        except EnvelopeError as e:
            self._reject(keys.last_chunk(key), e)
            return
        for data in envelopes:  # each checked as if it had come alone
            try:
                self._accept(key, data)
            except EnvelopeError as e:
                self._reject(keys.last_chunk(key), e)
            except MeshAbort as e:
                self._abort(e)
                return
            except Exception as e:  # a bug: stop the run cleanly rather than take the event loop down with it
                log.exception("worker %d: failed to handle an envelope on %s", self.me, key)
                self._abort(MeshAbort(f"worker {self.me}: failed to handle an envelope on {key}: {e!r}"))
                return

    def _accept(self, key: str, data: bytes) -> None:
        x = self._src_of_key.get(key)
        if x is None:
            chunk = keys.last_chunk(key)
            x = int(chunk) if chunk.isdecimal() and len(chunk) < 10 else None
            if x not in self._in_sched:
                raise EnvelopeError("sender", f"key {key!r:.120}: no worker {chunk!r:.20} sends to worker {self.me}")
            self._src_of_key[key] = x  # only keys of real senders: a fuzzer cannot grow this
        run, src, s, items = decode(data)
        if run != self.run:
            raise EnvelopeError("run", f"envelope for run {run!r:.70} arrived in run {self.run!r}")
        if src != x:
            raise EnvelopeError("sender", f"envelope says it is from worker {src} but came on {key!r:.120}")
        prev = self._seen.get((x, s))
        if prev is not None and prev == data:
            raise EnvelopeError("duplicate", f"a copy of worker {x}'s envelope for step {s}")
        lo, hi = self._next, self._next + self._window[x]
        if prev is None and not lo <= s <= hi:
            raise EnvelopeError("step", f"envelope from worker {x} for step {s} is outside the window {lo}..{hi}")
        due = self._in_sched[x].at(s)
        if not due:
            raise EnvelopeError("step", f"worker {x} sends nothing to worker {self.me} at step {s}")
        acks_to = self._acks_in.get(x)
        if acks_to is not None and prev is None and (s % ACK_EVERY and s != acks_to or s <= self._last_from.get(x, -1)):
            raise EnvelopeError("step", f"worker {x} sends the source's tokens at every {ACK_EVERY}th step and at "
                                        f"{acks_to}, each once: not for step {s}")  # fmt: skip
        self._check_items(x, s, items, due)
        if prev is not None:
            raise MeshAbort(
                f"two different envelopes for worker {x}, step {s} on {key}: someone else publishes under the "
                "run's keys (results cannot be trusted; use the secured config, docs/deploy.md)"
            )
        if acks_to is not None:
            self._tokens_since(x, s)
        self._pending.setdefault(s, {})[x] = items
        self._seen[(x, s)] = data
        self._seen_order.append((x, s))
        self._last_from[x] = max(s, self._last_from.get(x, -1))
        self.envelopes_received += 1
        self.bytes_received += len(data)
        self._advance()

    def _check_items(self, x: int, s: int, items, due: frozenset) -> None:
        got = set()
        for dst, p in items:
            pair = (p.src, dst)
            if pair not in due:
                raise EnvelopeError(
                    "content", f"envelope from worker {x}, step {s}: actor {p.src} -> {dst} is not an edge due then"
                )
            if pair in got:
                raise EnvelopeError("content", f"envelope from worker {x}, step {s}: two packets {p.src} -> {dst}")
            if p.step != s:
                raise EnvelopeError("content", f"envelope from worker {x}, step {s} holds a packet of step {p.step}")
            if len(p.cores):
                base, n_axons = self._luts[dst]
                bad = K.translate_axons(p.cores, p.counts, p.axons, base, n_axons, np.empty(len(p.axons), np.int64))
                if bad >= 0:
                    core, axons = p.entries()[bad // 2]
                    if bad % 2 == 0:
                        raise EnvelopeError(
                            "content", f"envelope from worker {x}, step {s}: core {core} is not on actor {dst}"
                        )
                    wrong = int(axons.astype(np.int64).max())
                    raise EnvelopeError(
                        "content",
                        f"envelope from worker {x}, step {s}: axon {wrong} unknown at core {core} "
                        f"(it has {n_axons[core]} input axons)",
                    )
            got.add(pair)
        if len(got) != len(due):
            raise EnvelopeError(
                "content", f"envelope from worker {x}, step {s} lacks packets for {sorted(due - got)[:4]}"
            )

    def _tokens_since(self, x: int, s: int) -> None:
        """File the tokens that worker ``x``'s envelope for step ``s`` stands for: one per pair due at each
        step since its envelope before (the packets it did not send, all empty)."""
        for t in range(self._last_from.get(x, -1) + 1, s):
            due = self._in_sched[x].at(t)
            if due:
                self._pending.setdefault(t, {})[x] = tuple((b, Packet(t, a)) for a, b in sorted(due))

    def _advance(self) -> None:
        """File every step that is now complete into the inboxes (whose waiting actors the loop then runs)."""
        done = []
        while self._next <= self.last_step:
            got = self._pending.get(self._next)
            if got is None or len(got) < len(self._senders.at(self._next)):
                break
            self._pending.pop(self._next, None)
            done.extend(it for w in sorted(got) for it in got[w])
            self._next = self._first_due(self._next + 1)
        if not done:
            return
        old, order = self._next - HISTORY, self._seen_order
        while order and order[0][1] < old:
            del self._seen[order.popleft()]
        try:
            for dst, p in done:
                self.inboxes[dst].put(p)
        except PacketError as e:  # the envelope checks let through what an inbox refuses: a bug, stop
            self.on_abort(MeshAbort(f"worker {self.me}: an accepted envelope was refused by an inbox: {e}"))

    def _reject(self, sender: str, e: EnvelopeError) -> None:
        self.rejected[e.reason] += 1
        self.rejected_by_sender[sender[:40]] += 1
        if sender not in self._logged and len(self._logged) < 64:
            self._logged.add(sender)
            log.warning(
                "worker %d: rejected an envelope from sender %r (%s): %s; further rejections from it are only counted",
                self.me, sender[:40], e.reason, e,
            )  # fmt: skip

    def _abort(self, e: MeshAbort) -> None:
        if not self._aborted:
            self._aborted = True
            self.on_abort(e)

    def waiting_for(self) -> tuple[int, list[int]]:
        """(the next step to complete, the workers whose envelope for it is still missing)."""
        got = self._pending.get(self._next, {})
        return self._next, sorted(self._senders.at(self._next) - set(got))

    def last_from(self, w: int) -> int | None:
        """The last step for which an envelope of worker ``w`` was accepted."""
        return self._last_from.get(w)

    def stats(self) -> dict:
        return {
            "envelopes_sent": self.envelopes_sent,
            "messages_sent": self.messages_sent,  # fewer than envelopes where bundled
            "bytes_sent": self.bytes_sent,
            "envelopes_received": self.envelopes_received,
            "bytes_received": self.bytes_received,
            "rejected": dict(self.rejected),
            "rejected_by_sender": dict(self.rejected_by_sender),
        }

    def close(self) -> None:
        """Stop receiving (before the session closes and before the loop goes away)."""
        self._closed = True
        self._pump.detach()
        self._sub.undeclare()
        self._wake.undeclare()
        for p in self._pubs.values():
            p.undeclare()
