"""The spike envelope: everything one worker sends another for one step, in one zenoh message.

Wire schema, version 2 (msgpack; docs/wire.md):

    [2, run, src_worker, step, [[dst_actor, packet], ...]]

    run         str  the run id (also in the key; both must agree)
    src_worker  int  the sending worker (also the key's last chunk)
    step        int  the step all the packets were emitted in
    dst_actor   int  the receiving actor (a core batch or the input source) on the destination worker
    packet      the spike packet of ``neuromesh.packet`` (schema ``[2, step, src_actor, cores, counts, axons]``)

The envelope holds one packet for every (sending actor, receiving actor) pair between the two
workers, empty ones included: the packets are the barrier tokens, so an envelope is complete or it is
wrong. ``decode`` checks only the structure; what depends on the run (sender, window, actors, cores,
axons) is checked by the receiver, which knows the plan.

A zenoh message carries one envelope, or a *bundle* of 2 to BUNDLE of them, each as its own bytes:

    ["bundle", [envelope, envelope, ...]]

A leading input source far enough ahead of its receivers sends bundles (zenoh_transport), so that its
zenoh messages do not cost a step each. The receiver checks each envelope of a bundle as if it had come
alone.
"""

from __future__ import annotations

from typing import NamedTuple, NoReturn

import msgpack

from ..packet import SCHEMA_VERSION, Packet, PacketError, from_wire, to_wire

ENVELOPE_VERSION = 2  # 2: packets of schema 2 (flat entries)
BUNDLE = 16  # envelopes a bundle holds at most
_BUNDLE_TAG = "bundle"


class EnvelopeError(PacketError):
    """An envelope that is rejected; ``reason`` is the counter it is filed under."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


class Envelope(NamedTuple):
    run: str
    src: int
    step: int
    items: tuple[tuple[int, Packet], ...]


def encode(run: str, src: int, step: int, items: list[tuple[int, Packet]],
           packer: msgpack.Packer | None = None) -> bytes:  # fmt: skip
    """``packer``: a ``msgpack.Packer(use_bin_type=True)`` that the caller keeps (a packer is not
    thread-safe, and making one per envelope costs as much as the packing)."""
    obj = [ENVELOPE_VERSION, run, src, step, [[dst, to_wire(p)] for dst, p in items]]
    return msgpack.packb(obj, use_bin_type=True) if packer is None else packer.pack(obj)


def bundle(envelopes: list[bytes], packer: msgpack.Packer) -> bytes:
    """One message for ``envelopes`` (1 to BUNDLE encoded envelopes): the envelope itself if it is one."""
    return envelopes[0] if len(envelopes) == 1 else packer.pack([_BUNDLE_TAG, envelopes])


def unbundle(data: bytes) -> list[bytes]:
    """The envelopes a message carries. What is not a bundle is one envelope (``decode`` then says what is
    wrong with it, if anything): a bundle is an array of 2, an envelope one of 5 (msgpack 0x92, 0x95)."""
    if data[:1] != b"\x92":
        return [data]
    try:
        tag, envelopes = msgpack.unpackb(data, raw=False, use_list=False)
    except Exception:
        return [data]
    if tag != _BUNDLE_TAG or type(envelopes) is not tuple or not all(type(e) is bytes for e in envelopes):
        return [data]
    if not 1 < len(envelopes) <= BUNDLE:
        raise EnvelopeError("format", f"a bundle holds 2 to {BUNDLE} envelopes, got {len(envelopes)}")
    return list(envelopes)


def _bad_int(x, what: str) -> EnvelopeError:
    return EnvelopeError("format", f"envelope {what} must be a non-negative integer, got {x!r:.40}")


def decode(data: bytes) -> Envelope:
    """Structure only (the receiver checks the rest against the plan). Every envelope of a run passes
    here on the worker's event-loop thread, so a well-formed one is accepted by a few type tests and
    anything else goes to ``_reject``, which says which rule it breaks."""
    try:
        obj = msgpack.unpackb(data, raw=False, use_list=False, strict_map_key=True)  # arrays as tuples: faster
    except Exception as e:  # msgpack raises several unrelated types for garbage
        raise EnvelopeError("garbage", f"envelope is not valid msgpack ({type(e).__name__}: {e})") from None
    try:
        version, run, src, step, items = obj
    except (TypeError, ValueError):
        _reject(obj)
    if not (version == ENVELOPE_VERSION and type(run) is str and type(src) is int and type(step) is int
            and src >= 0 and step >= 0 and type(items) is tuple):  # fmt: skip
        _reject(obj)
    out = []
    for i, it in enumerate(items):
        if type(it) is not tuple or len(it) != 2 or type(it[0]) is not int or it[0] < 0:
            _reject_item(i, it)
        dst, pw = it
        if type(pw) is tuple and pw and pw[0] != SCHEMA_VERSION:
            raise EnvelopeError("version", f"envelope item {i}: packet schema version {pw[0]!r:.20} is not supported")
        try:
            out.append((dst, from_wire(pw)))
        except PacketError as e:
            raise EnvelopeError("packet", f"envelope item {i}: {e}") from None
    return Envelope(run, src, step, tuple(out))


def _reject(obj) -> NoReturn:
    """Raise the EnvelopeError that says why ``obj`` (decoded msgpack) is not an envelope."""
    if type(obj) is not tuple or not obj:
        raise EnvelopeError("format", f"envelope must be an array [version, run, src, step, items], got {obj!r:.60}")
    if obj[0] != ENVELOPE_VERSION:
        raise EnvelopeError(
            "version", f"envelope schema version {obj[0]!r:.20} is not supported (this build speaks {ENVELOPE_VERSION})"
        )
    if len(obj) != 5:
        raise EnvelopeError("format", f"envelope version {ENVELOPE_VERSION} has 5 fields, got {len(obj)}")
    _, run, src, step, items = obj
    if type(run) is not str:
        raise EnvelopeError("format", f"envelope run id must be a string, got {run!r:.40}")
    if type(src) is not int or src < 0:
        raise _bad_int(src, "src")
    if type(step) is not int or step < 0:
        raise _bad_int(step, "step")
    if type(items) is not tuple:
        raise EnvelopeError("format", f"envelope items must be an array, got {type(items).__name__}")
    raise AssertionError(f"decode refused an envelope that _reject finds well-formed: {obj!r:.200}")


def _reject_item(i: int, it) -> NoReturn:
    if type(it) is not tuple or len(it) != 2:
        raise EnvelopeError("format", f"envelope item {i} must be [dst_actor, packet], got {it!r:.60}")
    raise _bad_int(it[0], f"item {i} dst_actor")
