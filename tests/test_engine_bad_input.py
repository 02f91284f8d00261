"""Bad input gets a clear error that names the thing and the value, and changes nothing."""

import msgpack
import numpy as np
import pytest

from neuromesh.core.batch import CoreBatch
from neuromesh.flat import flatten
from neuromesh.inputs import SpikeSchedule
from neuromesh.mapping import CoreLimits, MappingError, map_network
from neuromesh.model.compartment import Compartment, Noise
from neuromesh.model.dendrite import Join, Neuron
from neuromesh.network import Learning, Network, Trace
from neuromesh.packet import Packet, PacketError, decode, encode
from neuromesh.runtime.inbox import Inbox
from neuromesh.runtime.local import run_local


@pytest.mark.parametrize(
    "kw, msg",
    [
        (dict(du=4097), r"group 'g'.*du=4097 is outside \[0, 4096\]"),
        (dict(vth=-1), r"vth=-1 is outside"),
        (dict(bias=5000), r"bias=5000"),
        (dict(refract=0), r"refract=0"),
        (dict(bias_exp=8), r"bias_exp=8"),
        (dict(du=1.5), r"du must be an integer"),
        (dict(thr_mode="fire"), r"thr_mode must be one of"),
        (dict(noise=Noise(target="w")), r"noise target"),
    ],
)
def test_invalid_compartment_parameters(kw, msg):
    with pytest.raises(ValueError, match=msg):
        Network().group("g", 3, Compartment(**kw))


def test_invalid_trees():
    cx = Compartment()
    with pytest.raises(ValueError, match=r"PASS needs two children"):
        Network().group("g", 1, Neuron({"soma": cx, "a": cx}, {"soma": Join("PASS", "a")}))
    with pytest.raises(ValueError, match=r"no compartment named 'zz'"):
        Network().group("g", 1, Neuron({"soma": cx, "a": cx}, {"soma": Join("ADD", "zz")}))
    with pytest.raises(ValueError, match=r"roots found"):
        Network().group("g", 1, Neuron({"soma": cx, "a": cx}))
    with pytest.raises(ValueError, match=r"thr_mode must be 'spike'"):
        Network().group("g", 1, Neuron({"soma": Compartment(thr_mode="pass_v")}))
    with pytest.raises(ValueError, match=r"op must be one of"):
        Network().group("g", 1, Neuron({"soma": cx, "a": cx}, {"soma": Join("XOR", "a")}))


def _net():
    net = Network()
    net.input("in", 2)
    net.group("a", 3, Compartment())
    return net


@pytest.mark.parametrize(
    "kw, msg",
    [
        (dict(src="nope", dst="a", w=1), r"src group 'nope' does not exist"),
        (dict(src="a", dst="in", w=1), r"dst 'in' is an input group"),
        (dict(src="in", dst=("a", "dend"), w=1), r"no compartment 'dend'"),
        (dict(src="in", dst="a", w=np.ones((3, 3))), r"w must have shape \(n_src, n_dst\) = \(2, 3\)"),
        (dict(src="in", dst="a", w=300), r"w must be in \[0, 255\] for sign_mode 'exc', got 300"),
        (dict(src="in", dst="a", w=-3, sign_mode="exc"), r"got -3"),
        (dict(src="in", dst="a", w=1, delay=63), r"delay must be in \[0, 62\].*63"),
        (dict(src="in", dst="a", w=0.5), r"w must hold integers, got 0.5"),
        (dict(src="in", dst="a", w=1, delay=np.nan), r"delay must hold integers, got nan"),
        (dict(src="in", dst="a", w=1, kind="edges", pre=[0, 5], post=[0, 1]), r"pre must be in \[0, 1\].*5"),
        (dict(src="in", dst="a", w=1, weight_exp=9), r"weight_exp must be an integer in \[-8, 7\]"),
        (dict(src="in", dst="a", w=1, sign_mode="both"), r"sign_mode must be one of"),
    ],
)
def test_invalid_connections(kw, msg):
    src, dst = kw.pop("src"), kw.pop("dst")
    with pytest.raises(ValueError, match=msg):
        _net().connect(src, dst, **kw)


def test_rule_syntax_errors_name_the_connection_and_position():
    with pytest.raises(ValueError, match=r"connection 'in->a'.*column 13") as e:
        _net().connect("in", "a", w=1, learning=Learning(dw="dw = 2^-2*x1*q9"))
    assert "^" in str(e.value)
    with pytest.raises(ValueError, match=r"t_epoch must be an integer in \[1, 63\]"):
        _net().connect("in", "a", w=1, learning=Learning(dw="dw = x1*y0", t_epoch=0))
    with pytest.raises(ValueError, match=r"trace x1: impulse must be"):
        _net().connect("in", "a", w=1, learning=Learning(dw="dw = x1*y0", x1=Trace(impulse=200)))


def test_unknown_ids_in_probes_and_groups():
    net = _net()
    with pytest.raises(ValueError, match=r"ids must be in \[0, 3\), got \[7\]"):
        net.probe("a", "v", ids=[1, 7])
    with pytest.raises(ValueError, match=r"target group 'b' does not exist"):
        net.probe("b")
    with pytest.raises(ValueError, match=r"group 'a' already exists"):
        net.group("a", 1, Compartment())
    with pytest.raises(ValueError, match=r"n must be a positive integer, got 0"):
        net.group("z", 0, Compartment())


@pytest.mark.parametrize("seed", [-1, 2**63, 1.5, "3", True, None])
def test_a_seed_that_is_not_a_non_negative_int64_is_refused(seed):
    """Every draw is keyed by the seed; -1 ran (as 2^64 - 1), 2^64 - 1 and "3" failed inside the run."""
    with pytest.raises(ValueError, match=r"network 'n': seed must be an integer in \[0, 2\^63\), got "):
        Network(name="n", seed=seed)
    assert Network(seed=np.int64(2**63 - 1)).seed == 2**63 - 1


@pytest.mark.parametrize("name", [None, "", "a/b", "a.b", 3])
def test_a_network_name_that_is_not_a_name_is_refused(name):
    with pytest.raises(ValueError, match=r"network name must match"):
        Network(name=name)


def test_fractional_or_nan_ids_and_steps_are_refused_not_truncated():
    """np.asarray(x, int64) would turn 1.5 into 1: a schedule or probe quietly about another step or neuron."""
    net = _net()
    with pytest.raises(ValueError, match=r"spike schedule for 'in': steps must hold integers, got 1.5"):
        SpikeSchedule().add(net, "in", [1.5], [0])
    with pytest.raises(ValueError, match=r"spike schedule for 'in': ids must hold integers, got nan"):
        SpikeSchedule().add(net, "in", [1], [np.nan])
    with pytest.raises(ValueError, match=r"probe on 'a': ids must hold integers, got 0.5"):
        net.probe("a", "v", ids=[0.5])
    with pytest.raises(ValueError, match=r"group 'a': neuron ids must hold integers, got 2.5"):
        net.groups["a"].gids(None, [2.5])
    with pytest.raises(ValueError, match=r"group 'a': no compartment named 'zz'"):
        net.probe("a", "v", compartment="zz")
    for threads in (0, -2, 1.5, True):  # 0 used to run on one part without a word
        with pytest.raises(ValueError, match=rf"threads must be a positive integer .*, got {threads!r}"):
            run_local(net, 3, threads=threads)
    s = SpikeSchedule()
    s.add(net, "in", np.array([1.0, 3.0]), [0, 1])  # integral floats are integers
    np.testing.assert_array_equal(s.spikes["in"][0], [1, 3])


def test_mapping_fails_clearly_when_a_neuron_cannot_fit():
    net = Network()
    net.group("big", 1, Neuron({"soma": Compartment(), "a": Compartment()}, {"soma": Join("ADD", "a")}))
    with pytest.raises(MappingError, match=r"group 'big': neuron 0 .* 2 compartments per neuron > max_cx 1"):
        map_network(flatten(net), CoreLimits(max_cx=1))
    net = Network()
    net.input("in", 50)
    net.group("a", 1, Compartment())
    net.connect("in", "a", w=1)
    with pytest.raises(MappingError, match=r"50 input axons > max_in_axons 10"):
        map_network(flatten(net), CoreLimits(max_in_axons=10))


def _batch():
    net = _net()
    net.connect("in", "a", w=100)
    flat = flatten(net)
    m = map_network(flat)
    return CoreBatch(flat, m, [0]), m


def _state(b):
    return [a.copy() for a in (b.u, b.v, b.ref, b.Q)]


@pytest.mark.parametrize(
    "packet, msg",
    [
        (Packet.of(3, 1, ((0, np.array([0], np.uint32)),)), r"carries step 3, but step 2 needs step 1"),
        (Packet.of(1, 1, ((5, np.array([0], np.uint32)),)), r"names core 5, not in \[0\]"),
        (Packet.of(1, 1, ((0, np.array([1, 9], np.uint32)),)), r"axon 9 unknown at core 0 \(it has 2 input axons\)"),
        # ids are uint32: -1 is the largest, refused after a good entry of the same packet
        (Packet.of(1, 1, ((0, np.array([1])), (0, np.array([0, -1])))), r"axon 4294967295 unknown at core 0"),
    ],
)
def test_bad_packets_leave_the_core_untouched(packet, msg):
    b, _ = _batch()
    b.step(1, [Packet.of(0, 1, ((0, np.array([0], np.uint32)),))])
    before = _state(b)
    with pytest.raises(PacketError, match=msg):
        b.step(2, [Packet.of(1, 1, ((0, np.array([1], np.uint32)),)), packet])
    for x, y in zip(before, _state(b), strict=True):
        np.testing.assert_array_equal(x, y)
    b.step(2, [Packet.of(1, 1, ((0, np.array([1], np.uint32)),))])  # and it carries on normally
    assert b.u[0] == 6400


def _wire(*fields) -> bytes:
    return msgpack.packb(list(fields), use_bin_type=True)


U32 = np.array([3], "<u4").tobytes()


@pytest.mark.parametrize(
    "data, msg",
    [
        (b"\xc1\xc1", r"not valid msgpack"),
        (encode(Packet(1, 2))[:-1], r"not valid msgpack"),
        (_wire(1, 1, 2, []), r"schema version 1 is not supported \(this build speaks 2\)"),
        (_wire(2, 1, 2, b"", b""), r"version 2 has 6 fields, got 5"),
        (_wire(2, "x", 2, b"", b"", b""), r"step must be an integer"),
        (_wire(2, 1, 2, b"", b"", b"abc"), r"axons: length 3 bytes is not a multiple of 4"),
        (_wire(2, 1, 2, U32, b"", b""), r"1 cores but 0 counts"),
        (_wire(2, 1, 2, U32, U32, U32 + U32), r"counts add up to 3 axon ids, but it carries 2"),
        (_wire(2, 1, 2, [3], U32, U32), r"cores must be uint32 bytes, got list"),
    ],
)
def test_malformed_packets(data, msg):
    with pytest.raises(PacketError, match=msg):
        decode(data)


def test_packet_roundtrip():
    p = Packet.of(7, 3, ((1, np.array([4, 2**32 - 1], np.uint32)), (9, np.zeros(0, np.uint32)), (2, np.array([5]))))
    q = decode(encode(p))
    assert (q.step, q.src) == (7, 3)
    assert [c for c, _ in q.entries()] == [1, 9, 2]
    np.testing.assert_array_equal(q.entries()[0][1], [4, 2**32 - 1])
    assert len(q.entries()[1][1]) == 0
    np.testing.assert_array_equal(q.entries()[2][1], [5])
    assert q.n_spikes == 3
    e = decode(encode(Packet(4, 1)))
    assert (e.step, e.src, e.n_spikes, e.entries()) == (4, 1, 0, [])
    # a third-party reader following docs/wire.md gets the same entries
    _, step, src, cores, counts, axons = msgpack.unpackb(encode(p))
    ids = np.split(np.frombuffer(axons, "<u4"), np.cumsum(np.frombuffer(counts, "<u4"))[:-1])
    assert [int(c) for c in np.frombuffer(cores, "<u4")] == [1, 9, 2]
    assert [x.tolist() for x in ids] == [[4, 2**32 - 1], [], [5]]


def test_inbox_rejects_strangers_duplicates_and_steps_outside_the_window():
    ib = Inbox(0, {1: 1, 2: 0})
    ib.put(Packet(0, 2))
    with pytest.raises(PacketError, match="duplicate packet from actor 2 for step 0"):
        ib.put(Packet(0, 2))
    with pytest.raises(PacketError, match="not a neighbour"):
        ib.put(Packet(1, 7))
    with pytest.raises(PacketError, match=r"actor 1 cannot send step 0"):
        ib.put(Packet(0, 1))
    with pytest.raises(PacketError, match=r"step 9 is outside the barrier window \(0..2\)"):
        ib.put(Packet(9, 1))
    assert ib.ready(0) and not ib.ready(1)
    assert ib.missing(1) == [1, 2]


def test_a_network_keeps_copies_of_the_callers_arrays():
    """Changing an array after handing it over must not change the network (as_int copies)."""
    net = _net()
    w, d = np.full((2, 3), 4), np.ones((2, 3), np.int64)
    net.connect("in", "a", w=w, delay=d)
    steps, ids = np.array([1, 2]), np.array([0, 1])
    s = SpikeSchedule()
    s.add(net, "in", steps, ids)
    w[:] = 100
    d[:] = 9
    steps[:] = 5
    f = flatten(net)
    assert f.w.tolist() == [4] * 6 and f.delay.tolist() == [1] * 6
    assert s.spikes["in"][0].tolist() == [1, 2]
