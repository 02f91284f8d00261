"""The mesh gives the reference's spikes, u, v and weights bit for bit, whatever the split into processes."""

import numpy as np
import pytest

import neuromesh.trace
from neuromesh.flat import flatten
from neuromesh.inputs import SpikeSchedule
from neuromesh.mapping import CoreLimits, map_network
from neuromesh.model.compartment import Compartment
from neuromesh.network import Network
from neuromesh.runtime.launcher import run_processes
from neuromesh.runtime.local import run_local
from neuromesh.transport.zenoh_transport import ACK_EVERY
from tests.meshutil import processes_of
from tests.netgen import probe_everything, random_network
from tests.test_engine_vs_reference import assert_matches_reference

# (seed, workers, batching, placement): seeds whose networks spread over many cores with the smallest
# legal max_cx, with learning (4: three plastic connections, 20: three) and noise
CASES = [
    (4, 1, "worker", "auto"),
    (4, 2, "core", "auto"),
    (4, 4, "worker", "auto"),
    (7, 4, "core", "random"),
    (20, 2, "worker", "random"),
    (20, 3, "core", "auto"),
]


def _setup(seed):
    net, sched, steps = random_network(seed)
    probe_everything(net)
    limits = CoreLimits(max_cx=max(g.cx_per_neuron for g in net.groups.values()))
    return net, sched, steps, limits


@pytest.mark.parametrize("seed, workers, batching, placement", CASES)
def test_mesh_matches_reference(seed, workers, batching, placement, tmp_path):
    net, sched, steps, limits = _setup(seed)
    n_cores = map_network(flatten(net), limits).n_cores
    assert n_cores >= workers
    place = None
    if placement == "random":  # any placement, not only the balanced contiguous one; every worker gets a core
        rng = np.random.default_rng(seed)
        place = np.concatenate([np.arange(workers), rng.integers(0, workers, n_cores - workers)])
        rng.shuffle(place)
    r = run_processes(net, steps, workers=workers, schedule=sched, limits=limits, batching=batching,
                      placement=place, out_dir=tmp_path / "run")  # fmt: skip
    assert r.ok and r.steps == steps
    assert len({w["pid"] for w in r.workers}) == workers  # really separate processes
    if workers > 1:
        assert sum(w["envelopes_received"] for w in r.workers) > 0
    assert all(not w["rejected"] for w in r.workers)
    assert_matches_reference(net, sched, steps, r)
    local = run_local(net, steps, schedule=sched, limits=limits)
    np.testing.assert_array_equal(r.counters, local.counters)
    assert processes_of(r.run_id) == []
    tr = neuromesh.trace.open(tmp_path / "run")  # the workers' own trace files say the same
    assert tr.complete
    for name, d in r.probes.items():
        got = tr.probe(name)
        np.testing.assert_array_equal(got.spike_steps, d.spike_steps, err_msg=name)
        np.testing.assert_array_equal(got.spike_ids, d.spike_ids, err_msg=name)
        if d.values is not None:
            np.testing.assert_array_equal(got.values, d.values, err_msg=name)


def test_an_input_source_given_by_import_path(tmp_path):
    """``source="module:factory"``: the worker hosting the input source builds it itself (a gateway)."""
    net, sched, steps, limits = _setup(4)
    r = run_processes(net, steps, workers=2, source="tests.meshutil:seed4_source", limits=limits)
    assert r.ok
    assert_matches_reference(net, sched, steps, r)


def test_input_source_in_a_process_of_its_own(tmp_path):
    """gateway_worker: the input source runs alone in one more worker process and feeds the cores' workers
    over zenoh; the barrier keeps the mesh from running ahead of it; results are unchanged. It sends one
    envelope a step to each worker it feeds, and they send their tokens back only every ACK_EVERY steps
    and at their last step (the source leads by more than that: tests/test_source_lead.py)."""
    net, sched, steps, limits = _setup(20)
    r = run_processes(net, steps, workers=2, schedule=sched, limits=limits, gateway_worker=True)
    src = r.plan.source
    assert r.plan.actor_worker[src] == 2 and set(r.plan.actor_worker) == {0, 1, 2}
    assert r.plan.actor_cores[src] and all(c >= r.mapping.n_cores for c in r.plan.actor_cores[src])
    assert_matches_reference(net, sched, steps, r)
    fed = {r.plan.actor_worker[a] for a in r.plan.neighbours[src]}
    assert fed and steps % ACK_EVERY
    gw = r.workers[2]
    assert gw["envelopes_sent"] == steps * len(fed)  # the source's steps 0 .. steps - 1
    assert gw["envelopes_received"] == len(fed) * (steps // ACK_EVERY + 1)  # cores' steps 1 .. steps
    assert not gw["rejected"]


def test_cores_beside_the_source_do_not_wait_for_tokens_that_go_to_the_source_every_few_steps():
    """Three one-core groups, b on the source's worker 0, a on 1, c on 2: in -> a and b, b -> a -> c -> b.
    a's token back to b is bounded by a -> c -> b (plan.bounded_tokens), so worker 1 sends worker 0 nothing
    but its tokens to the source. Those go every step here: spaced ACK_EVERY apart, as they are to a source
    alone on its worker, they held worker 0's steps until worker 1's step 16, which needs b's step 15:
    before the fix the run stalled at step 3, every worker waiting."""
    net = Network(name="beside", seed=3)
    net.input("in", 3)
    for g in "bac":
        net.group(g, 3, Compartment(vth=30, du=1024, dv=512))
    for src, dst in (("in", "a"), ("in", "b"), ("b", "a"), ("a", "c"), ("c", "b")):
        net.connect(src, dst, w=40, kind="one_to_one")
    probe_everything(net)
    steps = 3 * ACK_EVERY + 5
    sched = SpikeSchedule()
    sched.add(net, "in", np.arange(1, steps, 3), np.arange(1, steps, 3) % 3)
    limits = CoreLimits(max_cx=3)
    m = map_network(flatten(net), limits)
    assert [g for (g,) in m.core_groups[: m.n_cores]] == ["b", "a", "c"]
    r = run_processes(net, steps, workers=3, schedule=sched, limits=limits, placement=np.array([0, 1, 2]))
    assert r.ok and r.steps == steps
    assert_matches_reference(net, sched, steps, r)
    assert r.plan.receivers(1) == [2, r.plan.source]  # a sends spikes to c, and only tokens to worker 0
    assert r.workers[1]["envelopes_sent"] == 2 * steps  # to workers 2 and 0, every step
    assert all(not w["rejected"] for w in r.workers)


def test_a_worker_sends_no_tokens_where_another_path_bounds_its_receiver():
    """Seed 20 on 4 workers: worker 1 sends no spikes to worker 2 and 2 none to 3, but each reaches the
    other through worker 0 in two steps (plan.bounded_tokens), so those links carry no envelopes at all.
    Each worker sends one envelope per step to each worker that waits for one of its actors."""
    net, sched, steps, limits = _setup(20)
    r = run_processes(net, steps, workers=4, schedule=sched, limits=limits)
    assert r.ok and r.steps == steps
    assert_matches_reference(net, sched, steps, r)
    plan, w_of = r.plan, r.plan.actor_worker
    to = {w: set() for w in range(4)}  # worker -> the workers it sends to
    for a in range(plan.n_actors):
        to[w_of[a]] |= {w_of[b] for b in plan.receivers(a)} - {w_of[a]}
    assert {(x, y) for x in to for y in to[x] if x not in to[y]} == {(2, 1), (3, 2)}  # spikes, no tokens back
    for w in range(4):  # a source sends at steps 0 .. steps - 1, cores at 1 .. steps
        sent = sum(len({t for a in plan.actors_of_worker(w) if x in {w_of[b] for b in plan.receivers(a)}
                        for t in range(plan.first_step(a), plan.first_step(a) + steps)}) for x in to[w])  # fmt: skip
        assert r.workers[w]["envelopes_sent"] == sent, w
    assert all(not w["rejected"] for w in r.workers)
