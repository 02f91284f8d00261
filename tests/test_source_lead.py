"""The input source leads the mesh by Plan.lead steps: it needs nothing from the actors it feeds, so the
barrier only bounds how far ahead it runs (docs/deploy.md, "A gateway on another host")."""

import asyncio

import numpy as np
import pytest

from neuromesh.bench.mesh import run_behind_link
from neuromesh.bench.workloads import build
from neuromesh.flat import flatten
from neuromesh.mapping import CoreLimits, map_network
from neuromesh.packet import Packet, PacketError
from neuromesh.runtime.actor import Actor
from neuromesh.runtime.inbox import WINDOW, Inbox
from neuromesh.runtime.local import run_local
from neuromesh.runtime.plan import SOURCE_LEAD, make_plan
from neuromesh.transport.envelope import BUNDLE
from neuromesh.transport.zenoh_transport import BUNDLE_AHEAD
from tests.meshutil import PACED_STEPS
from tests.netgen import random_network

L = 8  # a small lead, so the hand trace below stays readable


class Silent:
    """A source unit that never spikes and remembers the steps it took."""

    def __init__(self):
        self.steps, self.caught = [], False

    def group_outputs(self, me, actor_of_core):
        pass

    def step(self, t, packets):
        assert packets == [] or all(not len(p.axons) for p in packets)  # tokens only
        self.steps.append(t)
        return {}

    def caught_up(self):
        self.caught = True


class Sent:
    def __init__(self):
        self.packets = []

    def send(self, dst, packet):
        self.packets.append((dst, packet.step))


async def _settle():
    for _ in range(200):
        await asyncio.sleep(0)


def test_a_leading_source_runs_lead_steps_ahead_of_its_tokens_and_no_further():
    """Source actor 1 (first step 0) feeds actor 0 (first step 1). At step t it waits for actor 0's token
    of step t - 1 - L: with no token at all it takes steps 0..L+1 (steps 0 and 1 wait for steps -1 - L
    and 0, which nobody sends) and stops; each token then lets it take exactly one step more. At its end
    it waits, as lock-step would, for the tokens up to its last step's predecessor."""

    async def main():
        unit, out = Silent(), Sent()
        src = Actor(1, unit, 0, {0: 1}, np.zeros(2, np.int64), out, lead=L, ahead={0: L})
        task = asyncio.ensure_future(src.run(30))
        await _settle()
        assert unit.steps == list(range(L + 2))
        assert out.packets == [(0, t) for t in range(L + 2)]  # one packet per step, empty ones included
        for k in range(1, 6):
            src.inbox.put(Packet(k, 0))
            await _settle()
            assert src.last_step == L + 1 + k
        for k in range(6, 28):  # a receiver's token k follows the source's packet k - 1; steps 0..29 run
            src.inbox.put(Packet(k, 0))
            await _settle()
        assert unit.steps == list(range(30)) and not task.done()  # its end still waits for the token of step 28
        assert src.inbox.latest() == 27 and not unit.caught
        src.inbox.put(Packet(28, 0))
        await _settle()
        assert task.done() and task.exception() is None and unit.caught

    asyncio.run(main())


def test_a_receiver_takes_the_source_packets_lead_steps_early_and_no_others():
    ib = Inbox(0, {1: 0, 2: 1}, ahead={1: L})  # 1: the leading source, 2: a core actor
    ib.put(Packet(WINDOW + L, 1))  # done = -1: the source's packets may come up to step 1 + WINDOW + L - 1
    with pytest.raises(PacketError, match=rf"actor 1 for step {WINDOW + L + 1} is outside the barrier window "
                                          rf"\(0..{WINDOW + L}\)"):  # fmt: skip
        ib.put(Packet(WINDOW + L + 1, 1))
    with pytest.raises(PacketError, match=rf"actor 2 for step {WINDOW + 1} is outside the barrier window "
                                          rf"\(0..{WINDOW}\)"):  # fmt: skip
        ib.put(Packet(WINDOW + 1, 2))
    assert ib.missing(1) == [1, 2]  # what was refused was not stored


def test_the_plan_gives_the_lead_to_the_source_alone():
    net, _, _ = random_network(20)
    flat = flatten(net)
    mapping = map_network(flat, CoreLimits(max_cx=max(g.cx_per_neuron for g in net.groups.values())))
    plan = make_plan(mapping, batching="core")
    assert plan.source is not None and plan.n_actors > 3
    for a in range(plan.n_actors):
        assert plan.lead(a) == (SOURCE_LEAD if a == plan.source else 0)
        want = {nb: SOURCE_LEAD if plan.source in (a, nb) else 0 for nb in plan.neighbours[a]}
        assert plan.ahead(a) == want


def test_a_worker_holding_only_the_source_does_not_take_a_slow_mesh_for_a_stalled_one():
    """The source's worker sees its receivers' tokens every ACK_EVERY of their steps, and none while it
    waits, ahead of them, at its end. Its watchdog used to stop the run when they came later than the step
    timeout. Here they are held 1 s on their way back (under the 2 s lease), against a 0.4 s timeout, while
    the source's spikes go without delay: a lower bound by construction, whatever the machine's speed."""
    net, sched, _ = build("B1", 40)
    r = run_behind_link(net, sched, 40, 1, CoreLimits(max_cx=1024), "worker", 0.0, back_s=1.0, step_timeout_s=0.4)
    assert r.ok and r.steps == 40
    assert r.wall_s > 1.0  # the run did wait for the held tokens
    local = run_local(net, 40, schedule=sched, limits=CoreLimits(max_cx=1024))
    np.testing.assert_array_equal(r.counters, local.counters)


def test_a_source_far_ahead_sends_its_envelopes_in_bundles():
    """With its receivers' tokens held 1 s on the way back, the source's worker knows none for 1 s by
    construction, and takes its steps 0 .. L + 1 meanwhile. From step BUNDLE_AHEAD on it is that far
    ahead of the last token (none: step -1), so its envelopes go BUNDLE to a message: at least
    (L + 2 - BUNDLE_AHEAD) // BUNDLE full bundles, each BUNDLE - 1 messages fewer. The spikes are those of
    one process (every held envelope arrived)."""
    steps = 600
    net, sched, _ = build("B1", steps)
    r = run_behind_link(net, sched, steps, 1, CoreLimits(max_cx=1024), "worker", 0.0, back_s=1.0)
    assert r.ok and r.steps == steps
    local = run_local(net, steps, schedule=sched, limits=CoreLimits(max_cx=1024))
    np.testing.assert_array_equal(r.counters, local.counters)
    gw = r.workers[1]
    assert gw["envelopes_sent"] == steps  # one fed worker, the source's steps 0 .. steps - 1
    saved = (SOURCE_LEAD + 2 - BUNDLE_AHEAD) // BUNDLE * (BUNDLE - 1)
    assert gw["messages_sent"] <= steps - saved, (gw["messages_sent"], saved)
    assert r.workers[0]["envelopes_received"] >= steps and not r.workers[0]["rejected"]


def test_a_source_paced_by_the_clock_sends_every_envelope_at_once():
    """Its tokens held 0.2 s on the way back, a source paced at a step a millisecond always sees its last
    token 200 steps old, far more than BUNDLE_AHEAD, though its receivers wait for it: it must not hold
    its envelopes for bundles (that would delay them up to BUNDLE ms)."""
    net, sched, _ = build("B1", PACED_STEPS)
    r = run_behind_link(net, sched, PACED_STEPS, 1, CoreLimits(max_cx=1024), "worker", 0.0, back_s=0.2,
                        source="tests.meshutil:paced_b1_source")  # fmt: skip
    assert r.ok and r.steps == PACED_STEPS
    assert r.wall_s >= PACED_STEPS * 1e-3  # paced
    gw = r.workers[1]
    assert gw["messages_sent"] == gw["envelopes_sent"] == PACED_STEPS
    local = run_local(net, PACED_STEPS, schedule=sched, limits=CoreLimits(max_cx=1024))
    np.testing.assert_array_equal(r.counters, local.counters)
