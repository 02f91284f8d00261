"""Tokens another path makes redundant are left out of the plan (plan.bounded_tokens), and the barrier
still keeps every sender inside its receiver's window: checked against the worst schedule, found by
stepping every actor as far as the waits allow while one is held back."""

import numpy as np
import pytest

from neuromesh.flat import flatten
from neuromesh.mapping import CoreLimits, map_network
from neuromesh.placement import auto_placement
from neuromesh.runtime.inbox import WINDOW
from neuromesh.runtime.plan import SOURCE_LEAD, Plan, bounded_tokens, make_plan, waits
from tests.netgen import random_network


def _plan(seed: int, workers: int, batching: str):
    net, _, _ = random_network(seed)
    m = map_network(flatten(net), CoreLimits(max_cx=max(g.cx_per_neuron for g in net.groups.values())))
    return m, make_plan(m, auto_placement(m, workers, 0), batching, 0)


def _spike_edges(m, plan) -> set[tuple[int, int]]:
    """Sending actor -> receiving actor, read from the synapses' cores (not from the plan)."""
    return {(int(plan.actor_of_core[s]), int(plan.actor_of_core[d])) for d, ss in enumerate(m.senders_to()) for s in ss
            if plan.actor_of_core[s] != plan.actor_of_core[d]}  # fmt: skip


def _held_back(plan, frozen: int, horizon: int) -> np.ndarray:
    """Completed steps of every actor after stepping all but ``frozen`` as far as their waits allow (an
    actor may complete step t once every actor it waits for completed t - 1 - its lead)."""
    done = np.array([plan.first_step(a) - 1 for a in range(plan.n_actors)])
    moved = True
    while moved:
        moved = False
        for a in range(plan.n_actors):
            t = done[a] + 1
            if a == frozen or t >= horizon:
                continue
            if all(
                done[b] >= t - 1 - plan.lead(a) or t - 1 - plan.lead(a) < s0 for b, s0 in plan.neighbours[a].items()
            ):
                done[a] = t
                moved = True
    return done


def test_the_kept_links_are_the_spikes_and_the_tokens_no_path_bounds():
    """A hand-made graph: the ring 0 -> 1 -> 2 -> 0 with the chord 0 -> 2, and the source 3 feeding 0.
    1's token back to 0 is bounded by 1 -> 2 -> 0, and 2's back to 1 by 2 -> 0 -> 1; 0 and 2 send each
    other spikes. The source's tokens are kept: it leads, so a path through it bounds nothing."""
    spikes = {(0, 1), (1, 2), (2, 0), (0, 2), (3, 0)}
    assert bounded_tokens(spikes, source=3) == {(0, 1), (1, 2)}
    assert bounded_tokens({(0, 1), (1, 2)}, source=None) == set()  # a chain: nothing leads back
    assert bounded_tokens({(0, 1), (1, 2), (2, 3), (3, 0)}, source=None) == set()  # a ring of 4: paths of 3


def _hand_plan(spikes: set[tuple[int, int]], n: int, source: int | None = None) -> Plan:
    """One actor per core on one worker, waiting as make_plan would make them."""
    return Plan([[a] for a in range(n)], [0] * n, np.arange(n), waits(spikes, n, source), source)


def _check_windows(plan: Plan, spikes: set[tuple[int, int]]) -> None:
    dropped = {(a, b) for a, b in spikes if b not in plan.neighbours[a]}  # a does not wait for b's token
    for a, b in spikes:
        assert a in plan.neighbours[b]  # every receiver waits for the spikes it gets
    for b in range(plan.n_actors):
        assert set(plan.neighbours[b]) <= {a for a, c in spikes if c == b} | {c for a, c in spikes if a == b}
        assert all(b in plan.receivers(a) for a in plan.neighbours[b])
    horizon = 3 * SOURCE_LEAD
    for frozen in range(plan.n_actors):
        done = _held_back(plan, frozen, horizon)
        for a, b in spikes:
            if b == frozen and plan.source not in (a, b):
                # b took the packets of done[b] - 1 (Inbox.done); a's packet of step done[a] must fit its window
                assert done[a] <= done[b] - 1 + 1 + WINDOW, (frozen, a, b, done[a], done[b])
    if dropped:  # and a sender of a frozen actor does get that far: the bound is reached, the test can fail
        assert any(_held_back(plan, b, horizon)[a] == plan.first_step(b) - 1 + WINDOW for a, b in dropped)


@pytest.mark.parametrize("spikes, n", [
    ({(0, 1), (1, 2), (2, 0), (0, 2)}, 3),  # a ring with a chord
    ({(0, 1), (1, 2), (2, 3), (3, 0)}, 4),  # a ring of 4: every token kept
    ({(0, 1), (1, 2), (2, 3), (3, 0), (1, 3)}, 4),  # a chord makes one path of 2
    ({(0, 1), (1, 2), (2, 3), (3, 4), (4, 0), (0, 3)}, 5),  # paths of 3 and 2
])  # fmt: skip
def test_no_sender_gets_beyond_its_receivers_window_on_hand_made_graphs(spikes, n):
    _check_windows(_hand_plan(spikes, n), spikes)


@pytest.mark.parametrize("seed, workers, batching", [(20, 4, "worker"), (20, 2, "core"), (12, 2, "core"),
                                                     (40, 4, "core"), (47, 2, "core")])  # fmt: skip
def test_no_sender_gets_beyond_its_receivers_window_whoever_is_held_back(seed, workers, batching):
    m, plan = _plan(seed, workers, batching)
    spikes = _spike_edges(m, plan)
    assert any(b not in plan.neighbours[a] for a, b in spikes), "the case should leave some token out"
    _check_windows(plan, spikes)
