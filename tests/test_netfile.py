import numpy as np
import pytest

from neuromesh import netfile
from neuromesh.flat import flatten
from neuromesh.mapping import CoreLimits, map_network
from neuromesh.model.compartment import Compartment
from neuromesh.network import Network
from neuromesh.refsim import simulate
from tests.netgen import probe_everything, random_network


@pytest.mark.parametrize("seed", range(8))
def test_roundtrip_gives_the_same_network(tmp_path, seed):
    net, sched, steps = random_network(seed)
    probe_everything(net)
    h = netfile.save(net, tmp_path / "n.nmnet")
    back = netfile.load(tmp_path / "n.nmnet")
    assert netfile.network_hash(back) == h
    a, b = flatten(net), flatten(back)
    for field in ("params", "pre", "post", "w", "w_act", "delay", "conn"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    assert back.probes == net.probes
    ra = simulate(a, steps, sched.gids_by_step(net, steps))
    rb = simulate(b, steps, sched.gids_by_step(back, steps))
    np.testing.assert_array_equal(ra.v, rb.v)
    np.testing.assert_array_equal(ra.w, rb.w)


def test_bad_files_say_what_is_wrong(tmp_path):
    net, _, _ = random_network(1)
    data = netfile.to_bytes(net)
    p = tmp_path / "x"
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(netfile.NetFileError, match="not a readable msgpack"):
        netfile.load(p)
    p.write_bytes(b"\x93\x01\x02\x03")
    with pytest.raises(netfile.NetFileError, match="not a neuromesh-network file"):
        netfile.load(p)
    with pytest.raises(netfile.NetFileError, match="cannot read"):
        netfile.load(tmp_path / "missing")
    import msgpack

    doc = msgpack.unpackb(data)
    doc["version"] = 99
    p.write_bytes(msgpack.packb(doc))
    with pytest.raises(netfile.NetFileError, match="version 99"):
        netfile.load(p)
    doc = msgpack.unpackb(data)
    doc["groups"][1]["neuron"]["compartments"]["soma"]["du"] = 5000
    p.write_bytes(msgpack.packb(doc))
    with pytest.raises(netfile.NetFileError, match=r"group 'g0'.*du=5000 is outside \[0, 4096\]"):
        netfile.load(p)
    doc = msgpack.unpackb(data)
    c = doc["connections"][0]
    c["delay"] = netfile._arr(np.full(len(np.frombuffer(c["delay"]["data"], c["delay"]["dtype"])), 70))
    p.write_bytes(msgpack.packb(doc))
    with pytest.raises(netfile.NetFileError, match=rf"connection '{c['name']}'.*delay must be in \[0, 62\].*70"):
        netfile.load(p)
    for field, value, msg in (
        ("name", None, r"network name must match .*got None"),
        ("version", True, r"version True; this build reads version 1"),
    ):
        doc = msgpack.unpackb(data)
        doc[field] = value
        p.write_bytes(msgpack.packb(doc))
        with pytest.raises(netfile.NetFileError, match=msg):
            netfile.load(p)
    doc = msgpack.unpackb(data)
    doc["groups"][1]["neuron"]["joins"] = 7  # found by fuzzing: an AttributeError escaped
    p.write_bytes(msgpack.packb(doc))
    with pytest.raises(netfile.NetFileError, match="missing or mistyped field"):
        netfile.load(p)
    doc = msgpack.unpackb(data)
    doc["seed"] = -4
    p.write_bytes(msgpack.packb(doc))
    with pytest.raises(netfile.NetFileError, match=r"seed must be an integer in \[0, 2\^63\), got -4"):
        netfile.load(p)
    doc = msgpack.unpackb(data)
    del doc["connections"][0]["sign_mode"]
    p.write_bytes(msgpack.packb(doc))
    with pytest.raises(netfile.NetFileError, match="missing or mistyped field"):
        netfile.load(p)


def test_a_group_that_starts_a_core_keeps_it_through_the_file(tmp_path):
    """new_core: the mapper opens a core for the group, in the launcher's network and in the file's."""
    net = Network(name="fresh", seed=0)
    for g, fresh in (("a", False), ("b", False), ("c", True), ("d", False)):
        net.group(g, 3, Compartment(vth=10), new_core=fresh)
    net.connect("a", "c", w=20, kind="one_to_one")
    limits = CoreLimits(max_cx=8)
    cores = lambda n: map_network(flatten(n), limits).core_groups  # noqa: E731
    assert cores(net) == [["a", "b"], ["c", "d"]]
    packed = Network(name="packed", seed=0)
    for g in "abcd":
        packed.group(g, 3, Compartment(vth=10))
    assert cores(packed) == [["a", "b", "c"], ["c", "d"]]  # c split across two cores
    netfile.save(net, tmp_path / "n.nmnet")
    back = netfile.load(tmp_path / "n.nmnet")
    assert [g.new_core for g in back.groups.values()] == [False, False, True, False]
    assert cores(back) == cores(net)
    with pytest.raises(ValueError, match="group 'e': new_core must be True or False, got 1"):
        net.group("e", 3, Compartment(vth=10), new_core=1)
    import msgpack

    doc = msgpack.unpackb(netfile.to_bytes(net))
    doc["groups"][0]["new_core"] = "yes"
    (tmp_path / "bad").write_bytes(msgpack.packb(doc))
    with pytest.raises(netfile.NetFileError, match="group 'a': new_core must be True or False, got 'yes'"):
        netfile.load(tmp_path / "bad")
