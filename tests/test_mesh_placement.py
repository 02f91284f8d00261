"""Placement of cores on workers (automatic and from a file) and the resource report."""

import json

import numpy as np
import pytest

from nets.slam.net.build import build_slam_network
from neuromesh.bench.workloads import build
from neuromesh.flat import flatten
from neuromesh.mapping import CoreLimits, map_network
from neuromesh.model.compartment import Compartment
from neuromesh.network import Network
from neuromesh.placement import (
    SLACK,
    PlacementError,
    _balanced_runs,
    auto_placement,
    core_graph,
    core_load,
    envelopes,
    load_placement,
    save_placement,
)
from neuromesh.report import format_report, resource_report
from neuromesh.runtime.plan import make_plan
from tests.netgen import random_network


@pytest.fixture(scope="module")
def b1():
    net, _, _ = build("B1", 10)
    return net, map_network(flatten(net), CoreLimits(max_cx=1000))


@pytest.mark.parametrize("n", [1, 2, 3, 4, 7])
def test_where_every_core_talks_to_every_other_the_placement_is_balanced_contiguous_runs(b1, n):
    """B1's random synapses link every pair of cores, so no placement has fewer pairs than the runs."""
    net, m = b1
    w = auto_placement(m, n)
    assert w.shape == (m.n_cores,) and set(w.tolist()) == set(range(n))
    assert np.all(np.diff(w) >= 0)  # contiguous runs in mapping order
    load = np.bincount(w, weights=core_load(m), minlength=n)
    biggest_core = core_load(m).max()
    assert load.max() - load.min() <= 2 * biggest_core + 1e-9  # as even as whole cores allow
    np.testing.assert_array_equal(w, auto_placement(m, n))


def pairs_in_contact(net: Network, m, worker_of_core: np.ndarray, source_worker: int = 0) -> set:
    """Worker pairs that spikes flow between, read from the network's synapses (not from the placement
    module's core graph): the input source is on ``source_worker``."""
    flat = flatten(net)
    w = np.append(worker_of_core, source_worker)
    core = np.where(flat.is_input, m.n_cores, m.core_of)  # every input neuron: the source
    a, b = w[core[flat.pre]], w[core[flat.post]]
    return {(min(x, y), max(x, y)) for x, y in zip(a.tolist(), b.tolist(), strict=True) if x != y}


def test_interleaved_independent_clusters_are_placed_one_per_worker():
    """Two rings of three one-core groups, declared in turns (a1 b1 a2 b2 a3 b3), so the mapper's order
    mixes them and balanced runs put both rings on both workers. Only ring a takes input. The search
    swaps a core and leaves no pair of workers in contact: ring a with the source on worker 0."""
    net = Network(name="rings", seed=1)
    net.input("in", 4)
    for i in range(3):
        for ring in "ab":
            net.group(f"{ring}{i}", 4, Compartment(vth=10, bias=1 if ring == "b" else 0))
    for ring in "ab":
        for i in range(3):
            net.connect(f"{ring}{i}", f"{ring}{(i + 1) % 3}", w=20, kind="dense")
    net.connect("in", "a0", w=20, kind="dense")
    m = map_network(flatten(net), CoreLimits(max_cx=4))
    assert m.n_cores == 6 and [g[0] for g in m.core_groups[:6]] == ["a0", "b0", "a1", "b1", "a2", "b2"]
    runs = _balanced_runs(m, 2)
    assert pairs_in_contact(net, m, runs) == {(0, 1)}
    w = auto_placement(m, 2)
    assert pairs_in_contact(net, m, w) == set()
    assert [sorted(m.core_groups[c][0] for c in np.nonzero(w == k)[0]) for k in (0, 1)] == [
        ["a0", "a1", "a2"], ["b0", "b1", "b2"]]  # fmt: skip


@pytest.mark.parametrize("n", [4, 5])
def test_slam_on_workers_has_fewer_pairs_in_contact_within_the_load_slack(n):
    net = build_slam_network()
    m = map_network(flatten(net))
    runs, w = _balanced_runs(m, n), auto_placement(m, n)
    before, after = pairs_in_contact(net, m, runs), pairs_in_contact(net, m, w)
    assert len(after) < len(before) == n * (n - 1) // 2  # every pair talks in the runs
    load = np.bincount(w, core_load(m), minlength=n)
    assert load.min() > 0 and load.max() <= (1 + SLACK) * load.mean() + 1e-9
    np.testing.assert_array_equal(w, auto_placement(m, n))  # deterministic
    gw = auto_placement(m, n, source_worker=n)  # the gateway in a process of its own
    assert set(gw.tolist()) == set(range(n))
    assert len(pairs_in_contact(net, m, gw, source_worker=n)) <= len(pairs_in_contact(net, m, runs, source_worker=n))


def envelopes_of_plan(m, worker_of_core: np.ndarray, n: int, source_worker: int) -> int:
    """Worker pairs (from, to) with an envelope every step, read off make_plan's waits as the transport
    groups them: all packets of a step between two workers in one envelope; tokens to a source alone on
    its worker only every ACK_EVERY steps, so a link of nothing else is not counted."""
    plan = make_plan(m, worker_of_core, "worker", source_worker)
    w = plan.actor_worker
    alone = plan.actors_of_worker(w[plan.source]) == [plan.source]
    links: dict[tuple[int, int], set] = {}
    for b in range(plan.n_actors):
        for a in plan.neighbours[b]:
            if w[a] != w[b]:
                links.setdefault((w[a], w[b]), set()).add(b)
    return sum(not (alone and to == {plan.source}) for to in links.values())


@pytest.mark.parametrize("seed", [4, 7, 20, 31])
def test_the_envelopes_the_search_counts_are_those_the_plan_makes(seed):
    """On random networks and placements, with the source beside cores and on a worker of its own."""
    net, _, _ = random_network(seed)
    m = map_network(flatten(net), CoreLimits(max_cx=max(g.cx_per_neuron for g in net.groups.values())))
    rng, g = np.random.default_rng(seed), core_graph(m)
    for n in (2, 3, 4):
        for _ in range(6):
            w = rng.permutation(np.arange(m.n_cores) % n)
            for sw in (0, n):
                assert envelopes(w, g, n, sw) == envelopes_of_plan(m, w, n, sw), (n, w.tolist(), sw)
        for sw in (0, n):  # the search never needs more than the runs it starts from
            assert envelopes(auto_placement(m, n, sw), g, n, sw) <= envelopes(_balanced_runs(m, n), g, n, sw)


def test_slam_on_4_workers_needs_6_envelopes_a_step():
    """The inverse-likelihood group starts a core (new_core), so its cores hold the headings of the
    likelihood cores, and the search can keep each heading's pair on one worker: 6 envelopes a step
    (worker 0, with the source, and each other worker both ways), where the runs need all 12."""
    net = build_slam_network()
    m = map_network(flatten(net))
    ol, iol = (m.core_of[net.groups[k].gids()] for k in ("ol", "iol"))
    np.testing.assert_array_equal(iol - iol[0], ol - ol[0])  # lined up, core for core
    w = auto_placement(m, 4)
    assert envelopes_of_plan(m, w, 4, 0) == 6 and envelopes_of_plan(m, _balanced_runs(m, 4), 4, 0) == 12
    load = np.bincount(w, core_load(m), minlength=4)
    assert load.max() <= (1 + SLACK) * load.mean() + 1e-9


def test_auto_placement_refuses_more_workers_than_cores(b1):
    _, m = b1
    with pytest.raises(PlacementError, match=f"cannot place {m.n_cores + 1} workers on {m.n_cores} cores"):
        auto_placement(m, m.n_cores + 1)


def test_placement_file_roundtrip_and_errors(tmp_path, b1):
    _, m = b1
    w = auto_placement(m, 3)
    save_placement(tmp_path / "p.json", w)
    np.testing.assert_array_equal(load_placement(tmp_path / "p.json", m), w)
    bad = {
        "twice": ({"workers": [[0, 1], [1, *range(2, m.n_cores)]]}, "core 1 is placed on workers 0 and 1"),
        "missing": ({"workers": [[0], list(range(1, m.n_cores - 1))]}, "are not placed on any worker"),
        "not a core": ({"workers": [[0, 999]]}, "999 is not a chip core"),
        "empty worker": ({"workers": [list(range(m.n_cores)), []]}, r"leaves workers \[1\] without cores"),
        "shape": ({"cores": [0]}, "expected"),
    }
    for name, (doc, msg) in bad.items():
        (tmp_path / f"{name}.json").write_text(json.dumps(doc))
        with pytest.raises(PlacementError, match=msg):
            load_placement(tmp_path / f"{name}.json", m)
    (tmp_path / "garbage.json").write_text("{not json")
    with pytest.raises(PlacementError, match="cannot read placement"):
        load_placement(tmp_path / "garbage.json", m)


def test_resource_report_counts_and_table(b1):
    net, m = b1
    w = auto_placement(m, 4)
    rep = resource_report(net, m, w)
    assert rep["cores"] == m.n_cores and rep["synapses"] == net.n_synapses
    assert rep["compartments"] == 15_000 and rep["input_neurons"] == 750
    assert sum(c["synapses"] for c in rep["per_core"]) == net.n_synapses
    for c in rep["per_core"]:
        assert 0 < c["util_pct"]["compartments"] <= 100
        assert c["util_pct"]["synapse_memory"] == round(100 * c["synapse_bits"] / m.limits.max_syn_bits, 1)
    assert [x["cores"] for x in rep["workers"]] == [np.nonzero(w == k)[0].tolist() for k in range(4)]
    assert rep["workers"][0]["input_source"] and not rep["workers"][1]["input_source"]
    assert rep["envelopes_per_step"] == envelopes_of_plan(m, w, 4, 0) == 12  # B1: every worker to every other
    text = format_report(rep)
    assert "12 envelopes a step between workers" in text
    assert "compartments" in text and "synapse memory" in text and "input ports" in text
    assert len(text.splitlines()) >= m.n_cores + 6
    json.dumps(rep)  # plain data


def test_report_of_a_tree_network_without_placement():
    net, _, _ = random_network(4)
    m = map_network(flatten(net), CoreLimits(max_cx=1))
    rep = resource_report(net, m)
    assert {c["worker"] for c in rep["per_core"]} == {0}
    assert rep["compartments"] == sum(len(m.cores_gids[c]) for c in range(m.n_cores))
