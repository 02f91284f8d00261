"""Compartments that rest in one step are not visited to return to rest (CoreBatch.lazym): the kernel only
counts that update (every step, for a biased one), and a parent clears what such a child pushed. Spikes,
state and counters must be those of visiting them, which is what the kernel does with the predicate
switched off."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from neuromesh.core import batch as batch_module
from neuromesh.core.batch import CoreBatch
from neuromesh.flat import P, flatten
from neuromesh.inputs import SpikeSchedule
from neuromesh.mapping import map_network
from neuromesh.model.compartment import Compartment, Noise
from neuromesh.model.dendrite import AND, Join, Neuron
from neuromesh.network import Network
from neuromesh.refsim import simulate
from neuromesh.runtime.local import run_local
from tests.netgen import probe_everything, random_network
from tests.test_engine_vs_reference import assert_matches_reference

FORGETS = dict(du=4096, dv=4096)


def _run_both(net, steps, sched, **kw):
    lazy = run_local(net, steps, schedule=sched, **kw)
    with pytest.MonkeyPatch.context() as mp:  # every compartment visited until it is at rest
        mp.setattr(batch_module, "rests_in_one_step", lambda prm: np.zeros(prm.shape[1], bool))
        eager = run_local(net, steps, schedule=sched, **kw)
    return lazy, eager


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), batching=st.sampled_from(["core", "worker"]))
def test_forgetful_networks_match_reference_and_visited_counters(seed, batching):
    """(Batches cut into parts: tests/test_engine_parts.py, with ``forget`` as well.)"""
    net, sched, steps = random_network(seed, forget=0.6)
    probe_everything(net)
    lazy, eager = _run_both(net, steps, sched, batching=batching)
    assert_matches_reference(net, sched, steps, lazy)  # u and v of a resting compartment read as its rest
    np.testing.assert_array_equal(lazy.counters, eager.counters)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6))
def test_unobserved_coincidence_leaves_step_as_the_reference(seed):
    """With only spikes probed, no u or v is observed (CoreBatch.observe), and a coincidence leaf whose input
    did not pass stores nothing: the spikes must still be the reference simulator's, the counters those of
    visiting everything (which stores every update), in one part and in three."""
    net, sched, steps = random_network(seed, forget=0.6)
    for g in net.groups.values():
        if not g.is_input:
            net.probe(g.name, "spikes")
    ref = simulate(flatten(net), steps, sched.gids_by_step(net, steps))
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(batch_module, "MIN_PART_CX", 16)
        lazy, eager = _run_both(net, steps, sched)
        three = run_local(net, steps, schedule=sched, threads=3)
    for g in (g for g in net.groups.values() if not g.is_input):
        st_, ids = np.nonzero(ref.spikes[:, g.gids()])
        for run in (lazy, eager, three):
            np.testing.assert_array_equal(run[f"{g.name}:spikes"].spike_steps, st_ + 1, err_msg=g.name)
            np.testing.assert_array_equal(run[f"{g.name}:spikes"].spike_ids, ids, err_msg=g.name)
    np.testing.assert_array_equal(lazy.counters, eager.counters)
    np.testing.assert_array_equal(three.counters, eager.counters)


def _coincidence_trees(seed: int):
    """40 neurons of 4 coincidence leaves (PASS, forget in one step, pass only both inputs together) under
    an ADD tree, as SLAM's likelihood and border cells; two inputs of 8 axons spiking at random."""
    rng = np.random.default_rng(seed)
    net = Network(seed=seed)
    net.input("a", 8)
    net.input("b", 8)
    leaf = Compartment(vth=int(40 * 1.5), thr_mode="pass_v", **FORGETS)
    node = Compartment(vth=0, thr_mode="pass_v", **FORGETS)
    comps = {f"l{k}": leaf for k in range(4)} | {"s0": node, "s1": node, "soma": Compartment(vth=40, dv=2048)}
    joins = {"s0": Join("ADD", "l0", "l1"), "s1": Join("ADD", "l2", "l3"), "soma": Join("ADD", "s0", "s1")}
    net.group("g", 40, Neuron(comps, joins))
    for k in range(4):
        for src in ("a", "b"):
            pre = rng.integers(0, 8, 40)
            net.connect(src, ("g", f"l{k}"), w=40, kind="edges", pre=pre, post=np.arange(40), name=f"{src}->l{k}")
    steps = 60
    sched = SpikeSchedule()
    for src in ("a", "b"):
        t, i = np.nonzero(rng.random((steps, 8)) < 0.3)
        sched.add(net, src, t + 1, i)
    return net, sched, steps


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_coincidence_trees_step_as_the_reference(seed):
    """Most leaves see one input, which an unobserved leaf does not store (CoreBatch.observe), and some two,
    which they pass up. Spikes as the reference simulator's and counters as visiting everything, in one part
    and in three; then every u and v probed (observed: the general path) as the reference's."""
    net, sched, steps = _coincidence_trees(seed)
    net.probe("g", "spikes")
    ref = simulate(flatten(net), steps, sched.gids_by_step(net, steps))
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(batch_module, "MIN_PART_CX", 16)
        lazy, eager = _run_both(net, steps, sched)
        three = run_local(net, steps, schedule=sched, threads=3)
    st_, ids = np.nonzero(ref.spikes[:, net.groups["g"].gids()])
    assert 20 < len(st_) < steps * 40 / 2  # coincidences happen, and not always
    for run in (lazy, eager, three):
        np.testing.assert_array_equal(run["g:spikes"].spike_steps, st_ + 1)
        np.testing.assert_array_equal(run["g:spikes"].spike_ids, ids)
    np.testing.assert_array_equal(lazy.counters, eager.counters)
    np.testing.assert_array_equal(three.counters, eager.counters)
    net, sched, steps = _coincidence_trees(seed)
    probe_everything(net)
    assert_matches_reference(net, sched, steps, run_local(net, steps, schedule=sched))


def test_state_reads_only_observed_compartments():
    """An unobserved coincidence leaf may hold a stale u and v (CoreBatch.observe), so ``state`` refuses to
    read any compartment it was not told to keep; the recorders tell it."""
    net = Network(seed=0)
    net.input("a", 1)
    comps = {"leaf": Compartment(vth=1, thr_mode="pass_v", **FORGETS), "soma": Compartment(vth=0)}
    net.group("g", 2, Neuron(comps, {"soma": Join("ADD", "leaf")}))
    net.connect("a", ("g", "leaf"), w=100, kind="dense", name="a->leaf")
    flat = flatten(net)
    mapping = map_network(flat)
    b = CoreBatch(flat, mapping, range(mapping.n_cores))
    leaves = b.lut[net.groups["g"].gids("leaf")]
    b.observe(leaves[:1])
    assert b.state("u", leaves[:1]).tolist() == [0]
    with pytest.raises(ValueError, match=f"compartments \\[{leaves[1]}\\] are not observed"):
        b.state("v", leaves)


def test_generated_networks_hold_resting_compartments():
    """Or the equivalence above would test nothing new: many rest at 0, some at their bias, and some of
    those above their threshold (AND joins, which only their children's spikes can open)."""
    prm = np.concatenate([flatten(random_network(seed, forget=0.6)[0]).params for seed in range(40)], 1)
    rests = batch_module.rests_in_one_step(prm)
    assert 0.3 < rests.mean() < 0.9
    biased = rests & (prm[P["bias"]] != 0)
    assert biased.sum() >= 20
    assert (biased & (prm[P["bias"]] > prm[P["vth"]]) & (prm[P["join_op"]] == AND)).sum() >= 5


def test_which_compartments_rest_in_one_step():
    net = Network(seed=0)
    cases = {
        "forgets": Compartment(vth=5, **FORGETS),
        "keeps_u": Compartment(du=4095, dv=4096),
        "keeps_v": Compartment(du=4096, dv=0),
        "biased_below_vth": Compartment(bias=1, vth=1, **FORGETS),  # rests at v = 1, not above vth (64)
        "biased_fires": Compartment(bias=100, bias_exp=7, vth=1, **FORGETS),  # fires every step
        "noisy": Compartment(noise=Noise(target="v", exp=4), **FORGETS),
        "refractory": Compartment(refract=2, **FORGETS),
    }
    gate = Compartment(vth=10, **FORGETS)
    trees = {
        "and_soma": Neuron(
            {"a": gate, "b": gate, "soma": Compartment(vth=0, bias=1, **FORGETS)}, {"soma": Join("AND", "a", "b")}
        ),  # quiet above vth: the AND needs both children
        "or_soma": Neuron(
            {"a": gate, "b": gate, "soma": Compartment(vth=0, bias=1, **FORGETS)}, {"soma": Join("OR", "a", "b")}
        ),  # fires at rest
        "pushes_bias": Neuron(
            {"a": Compartment(bias=1, vth=5, **FORGETS), "soma": Compartment(vth=1000, **FORGETS)},
            {"soma": Join("ADD", "a")},
        ),  # below vth, but pushes its v = bias every step
        "pushes_u": Neuron(
            {"a": Compartment(bias=1, vth=5, stack_out="u", **FORGETS), "soma": Compartment(vth=1000, **FORGETS)},
            {"soma": Join("ADD", "a")},
        ),  # u = 0
    }
    for name, cx in cases.items():
        net.group(name, 1, cx)
    for name, neuron in trees.items():
        net.group(name, 1, neuron)
    flat = flatten(net)
    got = batch_module.rests_in_one_step(flat.params)
    rest = [name for name in cases if got[net.groups[name].gids()[0]]]
    assert rest == ["forgets", "biased_below_vth"]
    assert [got[net.groups[n].gids(c)[0]] for n, c in [("and_soma", "soma"), ("and_soma", "a"), ("or_soma", "soma"),
            ("pushes_bias", "a"), ("pushes_u", "a")]] == [True, True, False, False, True]  # fmt: skip


def test_a_biased_and_soma_counts_by_hand():
    """The transition neurons' soma: AND of two gates, bias 1 above vth 0. It rests at v = 1 and is active
    every step; it fires only at the step both gates spike (step 1), and its v is probed at rest too. At
    step 3 its own inputs cancel: still an active update (the bias), though the kernel skips it."""
    net = Network(seed=0)
    net.input("in", 4)
    gate = Compartment(vth=10, **FORGETS)
    neuron = Neuron(
        {"a": gate, "b": gate, "soma": Compartment(vth=0, bias=1, **FORGETS)}, {"soma": Join("AND", "a", "b")}
    )
    net.group("n", 1, neuron)
    net.connect("in", ("n", "a"), w=64, kind="edges", pre=[0], post=[0])
    net.connect("in", ("n", "b"), w=64, kind="edges", pre=[1], post=[0])
    net.connect("in", ("n", "soma"), w=[10, -10], kind="edges", pre=[2, 3], post=[0, 0], sign_mode="mixed")
    net.probe("n", "spikes")
    net.probe("n", "v", compartment="soma")
    sched = SpikeSchedule()
    sched.add(net, "in", [1, 1, 3, 3, 4], [0, 1, 2, 3, 0])  # both gates at step 1, gate a alone at step 4
    r = run_local(net, 6, schedule=sched)
    assert r["n:spikes"].spike_steps.tolist() == [1]
    assert r["n.soma:v"].values[:, 0].tolist() == [0, 1, 1, 1, 1, 1]  # reset at the spike, then rest again
    spikes, syn, active, inactive = r.counters[0, :4]
    # active: the soma 6 times; gate a at 1 (fed) and 2 (returns), gate b at 1 and 2, gate a at 4 and 5
    assert (spikes, syn, active, inactive) == (1, 5, 6 + 6, 6 * 3 - 12)


def test_a_forgetful_tree_counts_by_hand():
    """Two forgetful leaves under a forgetful ADD soma that never fires. Step 1: leaf a is fed and pushes its
    u, the soma takes it (2 active updates). Step 2: both return to rest, unvisited, and are counted (2).
    Step 3: leaf a is fed again: the soma must see only this step's push, not step 1's. Step 4: rest (2)."""
    net = Network(seed=0)
    net.input("in", 1)
    leaf = Compartment(**FORGETS)
    neuron = Neuron({"soma": Compartment(vth=1000, **FORGETS), "a": leaf, "b": leaf}, {"soma": Join("ADD", "a", "b")})
    net.group("n", 1, neuron)
    net.connect("in", ("n", "a"), w=10)
    net.probe("n", "u", compartment="soma")
    net.probe("n", "u", compartment="a")
    sched = SpikeSchedule()
    sched.add(net, "in", [1, 3], [0, 0])
    r = run_local(net, 5, schedule=sched)
    a = r["n.a:u"].values[:, 0]
    assert a.tolist() == [640, 0, 640, 0, 0]  # w 10 << 6: stored stale, read as 0 when not updated
    assert r["n.soma:u"].values[:, 0].tolist() == a.tolist()  # pushed once per input, never twice
    spikes, syn, active, inactive = r.counters[0, :4]
    assert (spikes, syn, active, inactive) == (0, 2, 8, 5 * 3 - 8)


def test_inputs_that_cancel_count_only_a_return_to_rest():
    """A forgetful leaf whose inputs sum to 0: an active update only if it held state from the last step.
    Step 1: a is fed (+10) and pushes, the soma takes it (2). Step 2: +10 and -10 reach a: a and the soma
    return to rest (2). Step 4: +10 and -10 again, nothing held: an identity update, inactive."""
    net = Network(seed=0)
    net.input("in", 2)
    leaf = Compartment(**FORGETS)
    neuron = Neuron({"soma": Compartment(vth=1000, **FORGETS), "a": leaf, "b": leaf}, {"soma": Join("ADD", "a", "b")})
    net.group("n", 1, neuron)
    net.connect("in", ("n", "a"), w=np.array([[10], [-10]]), sign_mode="mixed")
    net.probe("n", "u", compartment="a")
    sched = SpikeSchedule()
    sched.add(net, "in", [1, 2, 2, 4, 4], [0, 0, 1, 0, 1])
    r = run_local(net, 5, schedule=sched)
    assert r["n.a:u"].values[:, 0].tolist() == [640, 0, 0, 0, 0]
    spikes, syn, active, inactive = r.counters[0, :4]
    assert (spikes, syn, active, inactive) == (0, 5, 4, 5 * 3 - 4)
