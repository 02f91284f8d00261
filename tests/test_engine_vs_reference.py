"""The actor mesh against the plain reference simulator, bit for bit, on random networks."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from neuromesh.flat import flatten
from neuromesh.inputs import SpikeSchedule
from neuromesh.mapping import CoreLimits
from neuromesh.model.compartment import Compartment
from neuromesh.network import Learning, Network, Trace
from neuromesh.refsim import simulate
from neuromesh.runtime.local import run_local
from tests.netgen import probe_everything, random_network


def assert_matches_reference(net, sched, steps, result):
    ref = simulate(flatten(net), steps, sched.gids_by_step(net, steps))
    for g in net.groups.values():
        if g.is_input:
            continue
        for c in g.neuron.compartments:
            gids = g.gids(c)
            for var in ("u", "v"):
                got = result[f"{g.name}.{c}:{var}"].values
                np.testing.assert_array_equal(got, getattr(ref, var)[:, gids], err_msg=f"{g.name}.{c} {var}")
        st_, ids = np.nonzero(ref.spikes[:, g.gids()])
        d = result[f"{g.name}:spikes"]
        np.testing.assert_array_equal(d.spike_steps, st_ + 1, err_msg=f"{g.name} spike steps")
        np.testing.assert_array_equal(d.spike_ids, ids, err_msg=f"{g.name} spike ids")
    for c in net.connections.values():
        if c.learning is not None:
            np.testing.assert_array_equal(result[f"{c.name}:w"].values, ref.w[:, c.syn_base : c.syn_base + len(c.pre)])
    return ref


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 10**6),
    max_cx=st.sampled_from([1, 2, 3, 5, 1024]),
    batching=st.sampled_from(["core", "worker"]),
    n_workers=st.integers(1, 3),
)
def test_random_networks_match_reference(seed, max_cx, batching, n_workers):
    net, sched, steps = random_network(seed)
    probe_everything(net)
    limits = CoreLimits(max_cx=max(max_cx, max(g.cx_per_neuron for g in net.groups.values())))
    from neuromesh.flat import flatten as fl
    from neuromesh.mapping import map_network

    n_cores = map_network(fl(net), limits).n_cores
    worker_of_core = np.random.default_rng(seed).integers(0, n_workers, n_cores)
    result = run_local(net, steps, schedule=sched, limits=limits, batching=batching, worker_of_core=worker_of_core)
    assert_matches_reference(net, sched, steps, result)


def test_reference_is_not_trivially_quiet():
    """The generator must produce activity, or the equivalence above would be vacuous."""
    total = 0
    learned = 0
    for seed in range(30):
        net, sched, steps = random_network(seed)
        ref = simulate(flatten(net), steps, sched.gids_by_step(net, steps))
        total += ref.spikes.sum()
        learned += int((ref.w[-1] != flatten(net).w).sum())
    assert total > 200
    assert learned > 10


@pytest.mark.parametrize("seed", [3, 17])
def test_probe_names_cover_root(seed):
    net, sched, steps = random_network(seed)
    probe_everything(net)
    r = run_local(net, steps, schedule=sched)
    assert_matches_reference(net, sched, steps, r)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), every=st.sampled_from([1, 3, 7, 1000]))
def test_fused_blocks_match_reference(seed, every):
    """One batch fed by its source steps whole blocks in one compiled call; spikes, and weights sampled
    every few steps (blocks end where a sample is due), must still match the reference exactly."""
    from neuromesh.runtime import actor as actor_mod

    calls = []
    original = actor_mod.Actor.run_fused

    async def counting(self, n):
        calls.append(n)
        return await original(self, n)

    actor_mod.Actor.run_fused = counting
    try:
        net, sched, steps = random_network(seed)
        for g in net.groups.values():
            net.probe(g.name, "spikes")
        for c in net.connections.values():
            if c.learning is not None:
                net.probe(c.name, "w", every=every)
        result = run_local(net, steps, schedule=sched)
    finally:
        actor_mod.Actor.run_fused = original
    assert calls, "the single-batch run did not take the fused path"
    ref = simulate(flatten(net), steps, sched.gids_by_step(net, steps))
    for g in net.groups.values():
        if g.is_input:
            continue
        st_, ids = np.nonzero(ref.spikes[:, g.gids()])
        d = result[f"{g.name}:spikes"]
        np.testing.assert_array_equal(d.spike_steps, st_ + 1)
        np.testing.assert_array_equal(d.spike_ids, ids)
    for c in net.connections.values():
        if c.learning is not None:
            d = result[f"{c.name}:w"]
            np.testing.assert_array_equal(d.values, ref.w[d.steps - 1, c.syn_base : c.syn_base + len(c.pre)])
    d = result["in:spikes"]
    exp = sorted((int(t), int(i)) for t, i in zip(*sched.spikes["in"], strict=True) if t <= steps)
    assert sorted(set(exp)) == list(zip(d.spike_steps.tolist(), d.spike_ids.tolist(), strict=True))


def test_fused_blocks_cut_short_for_room_resume_and_grow_the_buffer(monkeypatch):
    """A fused actor's spike buffer holds a block's fired somas; a block stops early while the buffer could
    not hold another step's worth, the rest of its inputs are stepped next, and the buffer doubles up to
    actor.SPIKE_ROOM. 300 neurons, each firing every step (a bias above threshold), and ~50 steps' worth of
    room to start with (BLOCK x 16 entries): blocks are cut, less as the buffer grows; the spikes equal the
    reference."""
    from neuromesh.core.batch import CoreBatch
    from neuromesh.model.compartment import Compartment
    from neuromesh.network import Network
    from neuromesh.runtime import actor as actor_mod

    n, steps = 300, 3000
    monkeypatch.setattr(actor_mod, "BLOCK", 1024)
    monkeypatch.setattr(actor_mod, "SPIKE_ROOM", 1024 * n)
    calls = []
    block = CoreBatch.run_block

    def logged(b, t0, k, in_ptr, in_src, spk_ptr, spk_out):
        done = block(b, t0, k, in_ptr, in_src, spk_ptr, spk_out)
        calls.append((k, done, len(spk_out)))
        return done

    monkeypatch.setattr(CoreBatch, "run_block", logged)
    net = Network(seed=3)
    net.input("in", 4)
    net.group("g", n, Compartment(vth=10, bias=1000, refract=1, du=4096))  # 1000 > 640: fires every step
    net.connect("in", "g", w=-255, kind="dense", sign_mode="inh", name="in->g")  # silences them a while
    net.probe("g", "spikes")
    sched = SpikeSchedule()
    sched.add(net, "in", np.arange(1, steps, 50), np.arange(1, steps, 50) % 4)
    result = run_local(net, steps, schedule=sched)
    ref = simulate(flatten(net), steps, sched.gids_by_step(net, steps))
    st_, ids = np.nonzero(ref.spikes[:, net.groups["g"].gids()])
    d = result["g:spikes"]
    np.testing.assert_array_equal(d.spike_steps, st_ + 1)
    np.testing.assert_array_equal(d.spike_ids, ids)
    assert len(st_) > n * steps // 3  # they do fire most steps
    cut = [(k, done, room) for k, done, room in calls if done < k]
    rooms = [room for *_, room in calls]
    assert cut and rooms[-1] > rooms[0] and rooms == sorted(rooms) and max(rooms) <= 1024 * n
    assert sum(done for _, done, _ in calls) == steps


@pytest.mark.parametrize("t_epoch", [1, 2, 4])
@pytest.mark.parametrize("rounding", ["floor", "stochastic"])
def test_terms_that_a_factor_zeroes_match_the_reference(t_epoch, rounding):
    """Rule terms with x0, y0 or u_k as a factor as well as a dependency (a factor that is 0 zeroes its term)
    and a weight decay under u_3, whose epochs reach every synapse, between which only those whose pre or
    post neuron fired are. Pre and post neurons fire at unrelated random steps over many epochs, so every
    combination of x0, y0 and u_k occurs."""
    from neuromesh.inputs import SpikeSchedule
    from neuromesh.model.compartment import Compartment
    from neuromesh.network import Learning, Network, Trace

    rng = np.random.default_rng(t_epoch)
    net = Network(seed=t_epoch)
    net.input("pre", 5)
    net.input("drive", 4)
    net.group("post", 4, Compartment(du=4096, dv=4096, vth=10))
    net.connect("drive", "post", w=100, kind="one_to_one")
    rule = "dw = 2^-5*x1*y0*u1 + 2^-4*x2*y0*x0 - 2^-4*u2*y1*x0 - 2^-8*u3*w"
    lrn = Learning(dw=rule, t_epoch=t_epoch, x1=Trace(40, 0, 4.0), x2=Trace(60, 50, 8.0), y1=Trace(50, 20, 6.0),
                   rounding="stochastic")  # fmt: skip
    net.connect("pre", "post", w=rng.integers(0, 200, (5, 4)), kind="dense", learning=lrn, name="plastic")
    probe_everything(net)
    steps = 400
    sched = SpikeSchedule()
    for group, n, rate in (("pre", 5, 0.08), ("drive", 4, 0.05)):
        t, i = np.nonzero(rng.random((steps, n)) < rate)
        sched.add(net, group, t + 1, i)
    r = run_local(net, steps, schedule=sched)
    w = r["plastic:w"].values
    assert len(np.unique(w[-1])) > 5 and (w[-1] != w[0]).any()  # the weights did learn
    assert_matches_reference(net, sched, steps, r)


def test_a_weight_clipped_off_its_step_is_requantized_every_epoch():
    """3-bit weights step by 32 up to 255, which is off the step. The post neuron fires for the first 8
    steps only, pushing the weights to 255; after that no trace of theirs is set, yet every epoch must still
    requantize them (the kernel skips a synapse that no term reaches only once its weight is settled):
    stochastically rounded, 255 becomes 224 at some epoch (floor rounding never reaches 255). Weights
    against the reference simulator."""
    net = Network(seed=3)
    net.input("pre", 4)
    net.input("drive", 1)
    net.group("post", 4, Compartment(vth=1, du=4096, dv=4096))
    net.connect("drive", "post", w=200, kind="dense", name="drive")
    lrn = Learning(dw="dw = 2^2*x1*y0", t_epoch=2, x1=Trace(60, 0, 20.0), x2=Trace(0, 0, 2.0),
                   y1=Trace(0, 0, 2.0), y2=Trace(0, 0, 2.0), rounding="stochastic")  # fmt: skip
    net.connect("pre", "post", w=np.full((4, 4), 96), kind="dense", num_weight_bits=3, learning=lrn, name="plastic")
    net.probe("plastic", "w")
    steps = 60
    sched = SpikeSchedule()
    sched.add(net, "pre", np.repeat([1, 2, 3], 4), np.tile(np.arange(4), 3))
    sched.add(net, "drive", np.arange(1, 9), np.zeros(8, np.int64))
    ref = simulate(flatten(net), steps, sched.gids_by_step(net, steps))
    got = run_local(net, steps, schedule=sched)["plastic:w"].values
    want = ref.w[:, net.connections["plastic"].syn_base : net.connections["plastic"].syn_base + 16]
    assert (want[8] == 255).all() and (want[-1] < 255).any()  # clipped off the step, requantized after
    np.testing.assert_array_equal(got, want)


def test_two_epoch_lengths_in_one_batch():
    """Loihi-1 has one epoch length a core, but a batch of several cores may hold plastic synapses of
    epochs 2 and 3: the x0 and y0 set within one spec's epoch must stay set through the other's epoch ends
    until their own. Weights, spikes and state against the reference simulator."""
    rng = np.random.default_rng(5)
    net = Network(seed=5)
    net.input("pre", 6)
    for g, t_epoch in (("a", 2), ("b", 3)):
        net.group(g, 6, Compartment(vth=2, du=2048, dv=1024))
        tr = Trace(40, 20, 5.0)
        lrn = Learning(dw="dw = 2^-1*x1*y0 - 2^-2*y1*x0", t_epoch=t_epoch, x1=tr, x2=Trace(0, 0, 2.0), y1=tr,
                       y2=Trace(0, 0, 2.0), rounding="stochastic")  # fmt: skip
        net.connect("pre", g, w=rng.integers(0, 200, (6, 6)), kind="dense", learning=lrn, name=f"pre->{g}")
    probe_everything(net)
    steps = 80
    sched = SpikeSchedule()
    t, i = np.nonzero(rng.random((steps, 6)) < 0.3)
    sched.add(net, "pre", t + 1, i)
    r = run_local(net, steps, schedule=sched)
    assert len(r.mapping.cores_gids) >= 2 and len(r.plan.actor_cores[0]) >= 2  # one batch, two cores
    assert_matches_reference(net, sched, steps, r)
