"""The SLAM clocks: the tick ring fires neuron 0 exactly every ``period`` steps (counted by hand), with no
delay longer than TICK_DELAY, so the clock never lengthens a batch's delay ring."""

import numpy as np
import pytest

from nets.slam.net.build import build_slam_network
from nets.slam.net.clock import TICK_DELAY, add_tick
from nets.slam.net.params import SlamParams
from neuromesh.core.batch import CoreBatch
from neuromesh.flat import flatten
from neuromesh.inputs import SpikeSchedule
from neuromesh.mapping import map_network
from neuromesh.network import Network
from neuromesh.runtime.local import run_local


@pytest.mark.parametrize("period", [2, 3, 7, 8, 65, 130])
def test_tick_fires_every_period_with_short_delays(period):
    net = Network(name="tick", seed=0)
    add_tick(net, "tick", period)
    net.probe("tick", "spikes")
    sched = SpikeSchedule()
    sched.add(net, "tick_start", [5], [0])
    steps = 6 * period + 20
    r = run_local(net, steps, schedule=sched)
    d = r["tick:spikes"]
    fired = np.sort(d.spike_steps[d.spike_ids == 0])
    # the start pulse at step 5 reaches neuron 0 in step 5 (an input group's spike arrives in its own step)
    first = fired[0]
    assert np.array_equal(fired, np.arange(first, steps + 1, period))
    assert max(c.delay.max() for c in net.connections.values()) <= TICK_DELAY
    n_neurons = net.groups["tick"].n
    assert n_neurons == max(-(-period // (TICK_DELAY + 1)), 2)
    # each ring neuron fires once per period
    assert np.bincount(d.spike_ids[d.spike_steps > first], minlength=n_neurons).min() >= 5


def test_slam_delays_keep_the_delay_ring_at_four_slots():
    """The whole network's longest delay is 3, so each batch's delay ring has 4 slots (CoreBatch: the
    longest delay + 1, rounded up to a power of two), not the 64 a 2-neuron clock needed."""
    net = build_slam_network(SlamParams())
    longest = max(int(c.delay.max()) for c in net.connections.values())
    assert longest == TICK_DELAY
    flat = flatten(net)
    mapping = map_network(flat)
    assert CoreBatch(flat, mapping, range(mapping.n_cores)).Q.shape[0] == 4
