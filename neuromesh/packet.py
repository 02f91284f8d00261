"""Spike packets: what one actor sends another for one time step (the packet is also the barrier token).

Wire schema, version 2 (msgpack; documented in docs/wire.md for third-party clients):

    [2, step, src, cores, counts, axons]

    step    int  the step in which the spikes were emitted (a sender's first packet is step 0 for an
                 input source, step 1 for a core); the receiver integrates them at step + 1 (+ delay)
    src     int  the sending actor's id
    cores   bin  destination core ids (global), little-endian uint32, one per entry
    counts  bin  the number of input-axon ids of each entry, little-endian uint32
    axons   bin  the entries' input-axon ids one entry after the other, little-endian uint32

A packet with no entries is valid: it says "nothing from me for this step" and releases the barrier.
The entries are three flat arrays rather than a list of (core, ids) pairs (version 1) so that
building, encoding, decoding and checking a packet costs the same few array operations however many
cores it addresses: at 16 cores per packet the per-entry version spent most of a mesh step there.
Spike ids travel as raw bytes because msgpack lists of ints are ~100x slower (zenoh.md §4d).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple, NoReturn

import msgpack
import numpy as np

SCHEMA_VERSION = 2
_U32 = np.dtype("<u4")
NONE = np.zeros(0, _U32)
NONE.flags.writeable = False


class PacketError(ValueError):
    """A packet that cannot be accepted; nothing was changed by it."""


class Packet(NamedTuple):
    """One actor's spikes for another actor at one step: entry e sends ``axons[ptr[e]:ptr[e + 1]]``
    (ptr the running sum of ``counts``) to core ``cores[e]``; all three uint32, as on the wire, so that
    encoding and decoding convert nothing. A named tuple, not a dataclass, because every actor builds
    one per neighbour per step and a tuple is built several times faster."""

    step: int
    src: int
    cores: np.ndarray = NONE
    counts: np.ndarray = NONE
    axons: np.ndarray = NONE

    @classmethod
    def of(cls, step: int, src: int, entries: Iterable[tuple[int, np.ndarray]] = ()) -> Packet:
        """From (core, axon ids) pairs: for tests and clients that think per core."""
        entries = list(entries)
        if not entries:
            return cls(step, src)
        return cls(step, src, np.array([c for c, _ in entries], _U32), np.array([len(a) for _, a in entries], _U32),
                   np.concatenate([np.asarray(a, _U32) for _, a in entries]))  # fmt: skip

    @property
    def n_spikes(self) -> int:
        return len(self.axons)

    def entries(self) -> list[tuple[int, np.ndarray]]:
        """The (core, axon ids) pairs."""
        ends = np.cumsum(self.counts).tolist()
        counts = self.counts.tolist()
        return [(int(c), self.axons[e - n : e]) for c, n, e in zip(self.cores.tolist(), counts, ends, strict=True)]


def to_wire(p: Packet) -> list:
    """The msgpack-ready list (used standalone and inside transport envelopes)."""
    if not len(p.cores):
        return [SCHEMA_VERSION, p.step, p.src, b"", b"", b""]
    return [SCHEMA_VERSION, p.step, p.src, _bytes(p.cores), _bytes(p.counts), _bytes(p.axons)]


def _bytes(a: np.ndarray) -> bytes:
    return (a if a.dtype == _U32 else a.astype(_U32)).tobytes()


def encode(p: Packet) -> bytes:
    return msgpack.packb(to_wire(p), use_bin_type=True)


def _int(x, what: str) -> int:
    if isinstance(x, bool) or not isinstance(x, int):
        raise PacketError(f"packet {what} must be an integer, got {type(x).__name__} {x!r:.40}")
    return x


def _u32(b, what: str) -> np.ndarray:
    if not isinstance(b, bytes):
        raise PacketError(f"packet {what} must be uint32 bytes, got {type(b).__name__} {b!r:.40}")
    if len(b) % 4:
        raise PacketError(f"packet {what}: length {len(b)} bytes is not a multiple of 4")
    return np.frombuffer(b, dtype=_U32)


def from_wire(obj) -> Packet:
    """Every packet of a mesh run passes here on a worker's event-loop thread, so a well-formed packet
    is accepted by one expression of type and size tests; anything else goes to ``_reject``, which
    applies the same rules one by one to say which failed."""
    try:
        v, step, src, cores, counts, axons = obj
    except (TypeError, ValueError):
        _reject(obj)
    if not (v == SCHEMA_VERSION and type(step) is int and type(src) is int and step >= 0 and src >= 0
            and type(cores) is bytes and type(counts) is bytes and type(axons) is bytes):  # fmt: skip
        _reject(obj)
    if not cores and not counts and not axons:
        return Packet(step, src)
    if len(cores) != len(counts) or (len(cores) | len(axons)) & 3:
        _reject(obj)
    counts = np.frombuffer(counts, _U32)
    # a handful of counts is the rule: summing a list costs 0.6 us, numpy's reduction 3.5 us
    total = sum(counts.tolist()) if len(counts) <= 256 else int(counts.sum(dtype=np.int64))
    if total != len(axons) >> 2:
        raise PacketError(f"packet counts add up to {total} axon ids, but it carries {len(axons) >> 2}")
    return Packet(step, src, np.frombuffer(cores, _U32), counts, np.frombuffer(axons, _U32))


def _reject(obj) -> NoReturn:
    """Raise the PacketError that says why ``obj`` is not a packet (``from_wire`` found that it is not)."""
    if not isinstance(obj, list | tuple) or not obj:
        raise PacketError(f"packet must be an array [version, step, src, cores, counts, axons], got {obj!r:.60}")
    if obj[0] != SCHEMA_VERSION:
        raise PacketError(f"packet schema version {obj[0]!r:.20} is not supported (this build speaks {SCHEMA_VERSION})")
    if len(obj) != 6:
        raise PacketError(f"packet version {SCHEMA_VERSION} has 6 fields, got {len(obj)}")
    _, step, src, cores, counts, axons = obj
    step, src = _int(step, "step"), _int(src, "src")
    if step < 0 or src < 0:
        raise PacketError(f"packet step and src must be >= 0, got step={step} src={src}")
    cores, counts = _u32(cores, "cores"), _u32(counts, "counts")
    _u32(axons, "axons")
    if len(cores) != len(counts):
        raise PacketError(f"packet has {len(cores)} cores but {len(counts)} counts")
    raise AssertionError(f"from_wire refused a packet that _reject finds well-formed: {obj!r:.200}")


def decode(data: bytes) -> Packet:
    try:
        obj = msgpack.unpackb(data, raw=False, use_list=True, strict_map_key=True)
    except Exception as e:  # msgpack raises several unrelated types for garbage
        raise PacketError(f"packet is not valid msgpack ({type(e).__name__}: {e})") from None
    return from_wire(obj)
