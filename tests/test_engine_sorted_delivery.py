"""Delivery from synapses grouped by source: sorted input axons, and batches with no synapses at all."""

import numpy as np
import pytest

from neuromesh.core import kernel as K
from neuromesh.inputs import SpikeSchedule
from neuromesh.mapping import CoreLimits
from neuromesh.model.compartment import Compartment
from neuromesh.network import Network
from neuromesh.runtime.local import run_local
from tests.netgen import probe_everything
from tests.test_engine_vs_reference import assert_matches_reference


@pytest.mark.parametrize("n, n_keys", [(0, 5), (1, 5), (7, 1), (5000, 4096), (5000, 4097), (30000, 2**25 + 3)])
def test_sort_keys_sorts(n, n_keys):
    keys = np.random.default_rng(n + n_keys).integers(0, n_keys, n + 3).astype(np.int64)
    tail = keys[n:].copy()
    K.sort_keys(keys, n, n_keys)
    np.testing.assert_array_equal(keys[:n], np.sort(keys[:n]))
    np.testing.assert_array_equal(keys[n:], tail)  # only the first n are touched


def test_a_step_with_more_input_axons_than_the_sort_threshold_matches_the_reference():
    n, fan_out, steps = 6000, 60, 6
    rng = np.random.default_rng(7)
    net = Network(name="busy", seed=3)
    net.input("kick", n)
    net.group("g", n, Compartment(du=1024, dv=2048, vth=20, bias=0))
    pre = np.repeat(np.arange(n), fan_out)
    post = rng.integers(0, n, len(pre))
    w = rng.choice([-6, -2, 2, 4, 8], len(pre))
    net.connect("g", "g", w=w, kind="edges", pre=pre, post=post, sign_mode="mixed", name="rec")
    net.connect("kick", "g", w=200, kind="edges", pre=np.arange(n), post=np.arange(n), name="in")
    sched = SpikeSchedule()
    t_in = np.repeat(np.arange(1, steps + 1), n // 2)
    sched.add(net, "kick", t_in, rng.integers(0, n, len(t_in)))
    probe_everything(net)
    limits = CoreLimits(max_cx=16)  # 375 cores in two batches: packets between them carry the axons
    n_cores = run_local(net, 0, schedule=sched, limits=limits).mapping.n_cores
    half = [2 * c // n_cores for c in range(n_cores)]
    r = run_local(net, steps, schedule=sched, limits=limits, worker_of_core=half)
    ref = assert_matches_reference(net, sched, steps, r)
    # the busiest step's packet into one batch: one axon per fired soma of the other batch and core it reaches here
    g = net.groups["g"].gids()
    side = np.array(half)[r.mapping.core_of[g]]
    fired = ref.spikes[:, g]
    busiest = 0
    for b in (0, 1):
        reach = [np.unique(r.mapping.core_of[g[post[i * fan_out : (i + 1) * fan_out]]]) for i in range(n)]
        into_b = np.array([int((np.array(half)[c] == b).sum()) if side[i] != b else 0 for i, c in enumerate(reach)])
        busiest = max(busiest, int((fired @ into_b).max()))
    assert busiest >= K.SORT_MIN  # so at least one step took the sorted path


def test_a_batch_without_synapses_fed_by_an_input_that_reaches_nothing():
    net = Network(name="bare", seed=1)
    net.input("kick", 3)
    net.group("g", 4, Compartment(du=100, dv=100, vth=1, bias=50, bias_exp=6))  # fires on its bias alone
    sched = SpikeSchedule()
    sched.add(net, "kick", [1, 2, 5], [0, 2, 1])
    probe_everything(net)
    r = run_local(net, 12, schedule=sched)
    assert r.counters[:, K.CNT_SPIKES].sum() > 0 and r.counters[:, K.CNT_SYN_EVENTS].sum() == 0
    assert_matches_reference(net, sched, 12, r)


def test_an_accumulator_sum_past_2_to_the_32_wraps_like_the_reference():
    # Q is int32: 3000 events of ~2^21 into one compartment in one step pass 2^32, and only the sum
    # modulo 2^22 may matter (loihi-model.md: the dendritic accumulator wraps at 22 bits)
    n = 3000
    net = Network(name="wrap", seed=1)
    net.input("kick", n)
    net.group("g", 1, Compartment(du=4095, dv=4095, vth=100))
    net.connect("kick", "g", w=254, kind="edges", pre=np.arange(n), post=np.zeros(n, int), weight_exp=7, name="in")
    sched = SpikeSchedule()
    sched.add(net, "kick", np.ones(n, int), np.arange(n))
    sched.add(net, "kick", np.full(n - 7, 2), np.arange(n - 7))
    probe_everything(net)
    r = run_local(net, 4, schedule=sched)
    assert abs(int(r.probes["g.soma:u"].values[:2].min())) > 0  # the wrapped sums reached u
    assert_matches_reference(net, sched, 4, r)
