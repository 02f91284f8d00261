"""arrays.unique against numpy's own, and SpikeSchedule.gids_by_step against a loop over every spike."""

import numpy as np
import pytest

from neuromesh.arrays import unique
from neuromesh.inputs import SpikeSchedule
from neuromesh.model.compartment import Compartment
from neuromesh.network import Network


@pytest.mark.parametrize("n, hi", [(0, 5), (1, 5), (7, 3), (1000, 50), (20000, 10**12)])
def test_unique_equals_numpys(n, hi):
    rng = np.random.default_rng(n)
    a = rng.integers(-hi, hi, n)
    np.testing.assert_array_equal(unique(a), np.unique(a))
    np.testing.assert_array_equal(unique(a.reshape(-1, 1)), np.unique(a))  # any shape, flattened
    assert unique(a).dtype == a.dtype


def test_gids_by_step_equals_a_loop_over_the_spikes():
    net = Network(name="s", seed=0)
    net.input("a", 5)
    net.input("b", 3)
    net.group("x", 2, Compartment())
    rng = np.random.default_rng(3)
    sched = SpikeSchedule()
    for g, n in (("a", 5), ("b", 3)):
        for _ in range(2):  # two adds per group: duplicates within and across them
            sched.add(net, g, rng.integers(1, 60, 150), rng.integers(0, n, 150))
    steps = 50  # spikes after the last step are left out
    want = [set() for _ in range(steps + 1)]
    for g, (st, ids) in sched.spikes.items():
        for t, i in zip(st.tolist(), ids.tolist(), strict=True):
            if t <= steps:
                want[t].add(net.groups[g].base + i)
    got = sched.gids_by_step(net, steps)
    assert len(got) == steps + 1 and sum(len(x) for x in got) > 100
    for t in range(steps + 1):
        assert got[t].tolist() == sorted(want[t]), t
    empty = SpikeSchedule().gids_by_step(net, 3)
    assert len(empty) == 4 and all(x.size == 0 and x.dtype == np.int64 for x in empty)
