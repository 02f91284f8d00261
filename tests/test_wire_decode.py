"""The envelope decoder against an independent reading of docs/wire.md.

``decode`` accepts a well-formed envelope with one fast test and leaves the wording of errors to a
slower path. This test checks that the two agree with the schema on thousands of mutated envelopes:
the reason a mutant is rejected under (or that it is accepted) must be what a plain rule-by-rule
reading of the schema, written here, predicts.
"""

from __future__ import annotations

import copy

import msgpack
import numpy as np
import pytest

from neuromesh.packet import Packet, PacketError
from neuromesh.packet import decode as decode_packet
from neuromesh.transport.envelope import BUNDLE, EnvelopeError, bundle, decode, encode, unbundle


def _u32(xs) -> bytes:
    return np.asarray(xs, "<u4").tobytes()


def _valid() -> list:
    packets = [[0, [2, 17, 5, _u32([4, 9]), _u32([2, 1]), _u32([7, 8, 3])]], [1, [2, 17, 6, b"", b"", b""]]]
    return [2, "run-1", 3, 17, packets]


def _nat(x) -> bool:
    return type(x) is int and x >= 0


def _packet_ok(p) -> bool:
    if type(p) is not list or len(p) != 6 or p[0] != 2 or not _nat(p[1]) or not _nat(p[2]):
        return False
    cores, counts, axons = p[3:]
    if not all(type(b) is bytes and len(b) % 4 == 0 for b in (cores, counts, axons)) or len(cores) != len(counts):
        return False
    return sum(np.frombuffer(counts, "<u4").tolist()) == len(axons) // 4


def expected_reason(obj) -> str | None:
    """The counter docs/wire.md files ``obj`` under, or None for a well-formed envelope."""
    if type(obj) is not list or not obj:
        return "format"
    if obj[0] != 2:
        return "version"
    if len(obj) != 5:
        return "format"
    _, run, src, step, items = obj
    if type(run) is not str or not _nat(src) or not _nat(step) or type(items) is not list:
        return "format"
    for it in items:
        if type(it) is not list or len(it) != 2 or not _nat(it[0]):
            return "format"
        p = it[1]
        if type(p) is list and p and p[0] != 2:
            return "version"
        if not _packet_ok(p):
            return "packet"
    return None


ODD = [None, True, False, -1, 0, 1, 2, 2**33, 1.5, "x", "", b"", b"\x01", b"\x01\x00\x00\x00", [], [2], {}, {"a": 1}]


def _mutate(obj, rng: np.random.Generator) -> None:
    """Replace, drop or add one element somewhere in the nested lists of ``obj`` (in place)."""
    lists = []

    def walk(x):
        if type(x) is list:
            lists.append(x)
            for y in x:
                walk(y)

    walk(obj)
    lst = lists[rng.integers(len(lists))]
    kind = rng.integers(3)
    if kind == 0 and lst:
        lst[rng.integers(len(lst))] = copy.deepcopy(ODD[rng.integers(len(ODD))])
    elif kind == 1 and lst:
        del lst[rng.integers(len(lst))]
    else:
        lst.insert(int(rng.integers(len(lst) + 1)), copy.deepcopy(ODD[rng.integers(len(ODD))]))


def test_decode_files_every_mutant_under_the_reason_the_schema_gives():
    rng = np.random.default_rng(7)
    seen = {}
    for _ in range(4000):
        obj = _valid()
        for _ in range(rng.integers(1, 3)):
            _mutate(obj, rng)
        want = expected_reason(obj)
        data = msgpack.packb(obj, use_bin_type=True)
        try:
            env = decode(data)
            got = None
        except EnvelopeError as e:
            got = e.reason
            assert str(e)  # every rejection says something
        assert got == want, (obj, got, want)
        seen[want] = seen.get(want, 0) + 1
        if got is None:  # accepted: the fields are the mutant's own
            assert (env.run, env.src, env.step) == tuple(obj[1:4])
            assert [d for d, _ in env.items] == [d for d, _ in obj[4]]
    assert set(seen) == {None, "format", "version", "packet"}, seen  # the mutants reach every branch


def test_encode_decode_roundtrip_and_garbage():
    items = [(0, Packet.of(17, 5, [(4, [7, 8]), (9, [3])])), (1, Packet(17, 6))]
    for packer in (None, msgpack.Packer(use_bin_type=True)):
        env = decode(encode("run-1", 3, 17, items, packer))
        assert (env.run, env.src, env.step) == ("run-1", 3, 17)
        for (d0, p0), (d1, p1) in zip(items, env.items, strict=True):
            assert d0 == d1 and p0.entries().__repr__() == p1.entries().__repr__()
    with pytest.raises(EnvelopeError) as e:
        decode(b"\xc1\xff")
    assert e.value.reason == "garbage"


def test_a_bundle_carries_each_envelope_as_its_own_bytes():
    packer = msgpack.Packer(use_bin_type=True)
    envs = [encode("run-1", 3, t, [(0, Packet(t, 5))], packer) for t in range(BUNDLE)]
    assert bundle(envs[:1], packer) == envs[0]  # one envelope goes as itself
    for n in (2, BUNDLE):
        data = bundle(envs[:n], packer)
        assert msgpack.unpackb(data) == ["bundle", envs[:n]]  # the schema of docs/wire.md
        assert unbundle(data) == envs[:n]
        assert [decode(e).step for e in unbundle(data)] == list(range(n))
    assert unbundle(envs[0]) == [envs[0]]


@pytest.mark.parametrize("obj", [["bundle", []], ["bundle", [b"x"]], ["bundle", [b"x"] * (BUNDLE + 1)]])
def test_a_bundle_of_fewer_than_2_or_more_than_bundle_envelopes_is_refused(obj):
    with pytest.raises(EnvelopeError, match=rf"a bundle holds 2 to {BUNDLE} envelopes, got {len(obj[1])}") as e:
        unbundle(msgpack.packb(obj))
    assert e.value.reason == "format"


@pytest.mark.parametrize("obj", [["bundel", [b"x", b"y"]], ["bundle", [b"x", 5]], ["bundle", "xy"], [1, 2]])
def test_what_is_not_a_bundle_is_one_envelope_that_decode_refuses(obj):
    data = msgpack.packb(obj, use_bin_type=True)
    assert unbundle(data) == [data]
    with pytest.raises(EnvelopeError) as e:
        decode(data)
    assert e.value.reason in {"format", "version"}  # an array of 2 whose first item is not the version 2
    assert unbundle(b"\x92\xc1") == [b"\x92\xc1"]  # an array of 2 that is not msgpack: garbage for decode


@pytest.mark.parametrize(
    "obj",
    [[2, 1, 2, _u32([1]), _u32([1]), _u32([5, 6])], [2, 1, True, b"", b"", b""], [2, 1, 2, b"\x01", b"", b""],
     [2, 1, 2, _u32([1, 2]), _u32([1]), _u32([5])], (2, 1, 2, b"", b""), "abcdef"],
)  # fmt: skip
def test_standalone_packet_errors_name_the_field(obj):
    with pytest.raises(PacketError, match="packet"):
        decode_packet(msgpack.packb(obj, use_bin_type=True))
