"""The Outbox: a unit's destination cores regrouped by receiving actor, packets as slices."""

import numpy as np

from neuromesh.core.outbox import Outbox


def test_slots_are_regrouped_by_actor_and_packets_are_their_runs():
    box = Outbox([9, 2, 7, 5])  # slot order before grouping: 2, 5, 7, 9
    assert box.cores.tolist() == [2, 5, 7, 9]
    routes = [9, 2, 2, 7, 5, 9]  # one route per entry, plus one that stays in the unit
    assert box.slots(routes).tolist() == [3, 0, 0, 2, 1, 3]
    out_slot = np.append(box.slots(routes), -1)
    actor_of_core = np.zeros(10, np.int64)
    actor_of_core[[2, 7]] = 4  # actor 4 holds cores 2 and 7, actor 1 cores 5 and 9: not contiguous
    actor_of_core[[5, 9]] = 1
    box.group(3, actor_of_core, out_slot)
    assert box.cores.tolist() == [5, 9, 2, 7]
    assert box.runs == [(1, 0, 2), (4, 2, 4)]
    assert [box.cores[s] for s in out_slot[:-1]] == routes  # every route still reaches its core
    assert out_slot[-1] == -1

    # the kernel's CSR output in the new slot order: core 5 gets [1], 9 gets [8, 3], 2 nothing, 7 gets [6]
    slot_ptr = np.array([0, 1, 3, 3, 4], np.int64)
    out_buf = np.array([1, 8, 3, 6, 99], np.uint32)  # past slot_ptr[-1]: not part of this step
    packets = box.packets(12, slot_ptr, out_buf)
    assert sorted(packets) == [1, 4]
    p1, p4 = packets[1], packets[4]
    assert (p1.step, p1.src, p4.step, p4.src) == (12, 3, 12, 3)
    assert [(c, a.tolist()) for c, a in p1.entries()] == [(5, [1]), (9, [8, 3])]
    assert [(c, a.tolist()) for c, a in p4.entries()] == [(2, []), (7, [6])]
    out_buf[:] = 0  # the packets hold a copy, not the unit's buffer that the next step overwrites
    assert p1.axons.tolist() == [1, 8, 3]


def test_an_actor_without_spikes_gets_no_packet_and_an_empty_step_none():
    box = Outbox([0, 1])
    out_slot = np.array([0, 1], np.int64)
    box.group(0, np.array([5, 6]), out_slot)
    only_6 = box.packets(1, np.array([0, 0, 2], np.int64), np.array([4, 4], np.uint32))
    assert list(only_6) == [6] and only_6[6].axons.tolist() == [4, 4]
    assert box.packets(2, np.zeros(3, np.int64), np.zeros(2, np.uint32)) == {}
