"""A batch cut into parts that step at once (CoreBatch.set_parts; kernel.step runs them on numba's
threads) against the reference simulator, bit for bit, whatever the cut: here the batches are re-cut at
random before every step and every (shortened) fused block."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nets.slam.run import GROUPS, run_slam
from neuromesh.core.batch import CoreBatch
from neuromesh.flat import P, flatten
from neuromesh.inputs import SpikeSchedule
from neuromesh.mapping import CoreLimits, map_network
from neuromesh.model.compartment import Compartment
from neuromesh.network import Network
from neuromesh.runtime.local import run_local
from tests.netgen import probe_everything, random_network
from tests.test_engine_vs_reference import assert_matches_reference


class RandomCuts:
    """Patches CoreBatch so each step, and each fused block (cut to at most 3 steps), runs on a fresh random
    cut of up to 5 parts; ``parts`` records how many each one had."""

    def __init__(self, monkeypatch, seed):
        self.rng = np.random.default_rng(seed)
        self.parts = []
        step, block = CoreBatch.step, CoreBatch.run_block

        def cut_step(b, t, packets=()):
            self.recut(b)
            return step(b, t, packets)

        def cut_block(b, t0, n, *args):
            self.recut(b)
            return block(b, t0, min(n, 3), *args)

        monkeypatch.setattr(CoreBatch, "step", cut_step)
        monkeypatch.setattr(CoreBatch, "run_block", cut_block)

    def recut(self, b):
        k = int(self.rng.integers(0, min(4, len(b._cuts)) + 1))
        cuts = np.sort(self.rng.choice(b._cuts, k, replace=False)) * 64
        b._apply_cut(np.concatenate([[0], cuts, [len(b.gids)]]).astype(np.int64))
        self.parts.append(b.n_parts)
        self.could_cut = getattr(self, "could_cut", False) or len(b._cuts) > 0


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture]
)
@given(
    seed=st.integers(0, 10**6),
    max_cx=st.sampled_from([64, 300, 1024]),
    batching=st.sampled_from(["core", "worker"]),
    n_workers=st.integers(1, 2),
    forget=st.sampled_from([0.0, 0.6]),  # and many compartments that forget in one step (CoreBatch.lazym)
)
def test_random_cuts_match_reference_and_counters(monkeypatch, seed, max_cx, batching, n_workers, forget):
    net, sched, steps = random_network(seed, neurons=120, forget=forget)
    probe_everything(net)
    limits = CoreLimits(max_cx=max(max_cx, max(g.cx_per_neuron for g in net.groups.values())))
    n_cores = map_network(flatten(net), limits).n_cores
    worker_of_core = np.random.default_rng(seed).integers(0, n_workers, n_cores)
    kw = dict(schedule=sched, limits=limits, batching=batching, worker_of_core=worker_of_core)
    whole = run_local(net, steps, threads=1, **kw)
    with monkeypatch.context() as m:
        cuts = RandomCuts(m, seed)
        result = run_local(net, steps, **kw)
    assert_matches_reference(net, sched, steps, result)
    np.testing.assert_array_equal(result.counters, whole.counters)
    if cuts.could_cut:  # a batch with no boundary free of trees runs whole (groups of 3- or 4-compartment
        assert max(cuts.parts) > 1, "no step ran on more than one part"  # neurons may align so)


@pytest.mark.parametrize("seed", [7, 12, 30])
def test_cuts_are_exactly_the_boundaries_no_tree_crosses(seed):
    """Each word boundary is an allowed cut if and only if every child and its parent are on one side
    (these networks have both kinds)."""
    net, _, _ = random_network(seed, neurons=120)
    flat = flatten(net)
    mapping = map_network(flat)
    b = CoreBatch(flat, mapping, range(mapping.n_cores))
    parent = np.full(len(b.gids), -1)
    for row in (P["child_a"], P["child_b"]):
        kid = flat.params[row, b.gids]
        parent[b.lut[kid[kid >= 0]]] = np.nonzero(kid >= 0)[0]
    child = np.nonzero(parent >= 0)[0]
    words = (len(b.gids) + 63) // 64
    crossed = [bool(((child < 64 * w) & (parent[child] >= 64 * w)).any()) for w in range(1, words)]
    assert any(crossed) and not all(crossed)
    assert b._cuts.tolist() == [w for w, c in zip(range(1, words), crossed, strict=True) if not c]


def test_slam_on_two_parts_equals_one(monkeypatch):
    """The flagship network (dendritic trees, learning, a fused source) gives the same spikes and counters
    on two parts (run_local's default here: numba's thread count) as on one."""
    from neuromesh.runtime import local

    parts = []
    apply = CoreBatch._apply_cut
    monkeypatch.setattr(CoreBatch, "_apply_cut", lambda b, lo: (parts.append(len(lo) - 1), apply(b, lo))[1])
    runs = []
    for threads in (1, 2):
        monkeypatch.setattr(local, "get_num_threads", lambda t=threads: t)
        runs.append(run_slam("2", 0, 1.5, record_all=True))
    assert parts == [1, 1, 2, 2]  # each run_slam: the 2-step warm-up, then the run
    one, two = runs
    for g in GROUPS:
        a, b = one.result[f"{g}:spikes"], two.result[f"{g}:spikes"]
        np.testing.assert_array_equal(a.spike_steps, b.spike_steps, err_msg=g)
        np.testing.assert_array_equal(a.spike_ids, b.spike_ids, err_msg=g)
    np.testing.assert_array_equal(one.result.counters, two.result.counters)
    assert one.metrics["heading_error_mean_deg"] == two.metrics["heading_error_mean_deg"]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_interleaved_cores_step_as_the_sorted_batch(monkeypatch, seed):
    """A batch built for 3 parts holds every third core in turn (set_parts), so each part takes a share of
    every group. Each step's fired somas must still come out in the order of the cores sorted (the order
    of the uncut batch), which the packets, the records and the live tap all follow; counters and state
    equal too. Four groups on ~12 cores, driven so that most steps fire somas on several cores."""
    from neuromesh.core import batch as batch_module

    monkeypatch.setattr(batch_module, "MIN_PART_CX", 16)
    rng = np.random.default_rng(seed)
    net = Network(seed=seed)
    net.input("in", 40)
    for g in range(4):
        net.group(f"g{g}", 150, Compartment(du=2048, dv=1024, vth=int(rng.integers(2, 8)), refract=2))
    for g in range(4):
        net.connect("in", f"g{g}", w=rng.integers(0, 120, (40, 150)), kind="dense", name=f"in->g{g}")
        net.connect(f"g{g}", f"g{(g + 1) % 4}", w=rng.integers(-80, 60, (150, 150)), kind="dense", sign_mode="mixed",
                    name=f"g{g}->g{(g + 1) % 4}")  # fmt: skip
    probe_everything(net)
    steps = 40
    sched = SpikeSchedule()
    t, i = np.nonzero(rng.random((steps, 40)) < 0.15)
    sched.add(net, "in", t + 1, i)
    fired, cores = [], []
    step, block = CoreBatch.step, CoreBatch.run_block

    def log_step(b, t, packets=()):
        out = step(b, t, packets)
        fired[-1].append(b.fired_gids.tolist())
        return out

    def log_block(b, t0, n, in_ptr, in_src, spk_ptr, spk_out):
        k = block(b, t0, n, in_ptr, in_src, spk_ptr, spk_out)
        fired[-1].extend(b.gids[spk_out[spk_ptr[s] : spk_ptr[s + 1]]].tolist() for s in range(k))
        cores.append(list(b.cores))
        return k

    monkeypatch.setattr(CoreBatch, "step", log_step)
    monkeypatch.setattr(CoreBatch, "run_block", log_block)
    runs = []
    for threads in (1, 3):
        fired.append([])
        runs.append(run_local(net, steps, schedule=sched, limits=CoreLimits(max_cx=64), threads=threads))
    one, three = runs
    assert cores[0] == sorted(cores[0]) and cores[-1] != sorted(cores[-1])  # interleaved: the case under test
    mapping = one.mapping
    several = [len({mapping.core_of[g] for g in f}) > 1 for f in fired[0]]
    assert sum(several) > steps / 2
    assert fired[0] == fired[1]
    np.testing.assert_array_equal(one.counters, three.counters)
    assert_matches_reference(net, sched, steps, three)
