"""DM: the learning rule on its own (border and place cells as input groups), and the map the whole network
learns in one turn with perfect odometry against the ground-truth polar profile of the world."""

import numpy as np
import pytest

from nets.slam import decode
from nets.slam.net.dm import add_dm
from nets.slam.net.params import PERIOD, PHASE_PLACE, SlamParams
from nets.slam.run import run_slam
from nets.slam.world.geometry import load_environment
from nets.slam.world.sensors import OdometryConfig
from nets.slam.world.sim import SimConfig
from neuromesh.inputs import SpikeSchedule
from neuromesh.network import Network
from neuromesh.runtime.local import run_local

P = SlamParams()
N, L = P.n_hd, P.n_levels


def run_dm(border_plan, steps):
    """``border_plan``: [(first_cycle, last_cycle, border neuron)], driven at phase 0 (where a border cell's
    phase-3 spike arrives). Returns the place -> map weights at every step and the map spikes."""
    net = Network(name="dm", seed=0)
    net.input("border", N * L)
    net.input("border_free", N)
    net.input("place", 1)
    add_dm(net, P)
    net.probe("place->map", "w")
    net.probe("map", "spikes")
    sched = SpikeSchedule()
    t = np.arange(1, steps + 1)
    tp = t[t % PERIOD == PHASE_PLACE]
    sched.add(net, "place", tp, np.zeros(len(tp), int))
    for c0, c1, nid in border_plan:
        tb = np.arange(c0, c1 + 1) * PERIOD  # phase 0
        sched.add(net, "border", tb, np.full(len(tb), nid))
    r = run_local(net, steps, schedule=sched)
    return r["place->map:w"].values, r["map:spikes"]


def test_potentiation_wta_competition_and_a_read_out_that_leaves_the_map_alone():
    k = 20
    n0, n1 = k * L + 0, k * L + 1
    # 300 cycles seeing level 0 at direction k, then 700 cycles seeing level 1 there, then 3000 of nothing
    steps = 4000 * PERIOD
    w, spikes = run_dm([(1, 300, n0), (301, 1000, n1)], steps)
    x1_phase0 = 127 * np.exp(-3 / 16)  # the place cell's trace 3 steps after its spike (phase 1 -> phase 0)
    x2_after = P.x2_impulse / (1 - np.exp(-PERIOD / P.x2_tau))  # the fast trace's steady state at the spike
    x2_phase3 = x2_after * np.exp(-2 / P.x2_tau)
    a, c, b = 2**-8, 2**-7, 2**-7
    decay = b * x1_phase0 / 512  # per step, u9

    def slope(i, t0, t1):
        return (w[t1, i] - w[t0, i]) / (t1 - t0)

    # learning level 0: A x1 per cycle, minus the slow decay
    assert slope(n0, 40, 1199) == pytest.approx(a * x1_phase0 / PERIOD - decay, rel=0.1)
    # the other levels of direction k never grow
    assert w[: 300 * PERIOD, k * L + 1 : k * L + 3].max() == 0
    # level 1 now: WTA: it cannot be learned while level 0 is recalled; level 0 is unlearned at C x2 per cycle
    recalled0 = w[:, n0] > P.map_vth
    t_b = 300 * PERIOD + 8
    t_free = t_b + int(np.argmin(recalled0[t_b:]))  # level 0 drops below the read-out threshold
    assert t_free < 1000 * PERIOD - 600
    assert w[t_b:t_free, n1].max() == 0
    assert slope(n0, t_b, t_free) == pytest.approx(-c * x2_phase3 / PERIOD - decay, rel=0.2)
    # then level 1 is learned at the full rate while level 0 goes on being unlearned
    assert slope(n1, t_free + 8, 1000 * PERIOD) == pytest.approx(a * x1_phase0 / PERIOD - decay, rel=0.15)
    assert w[1000 * PERIOD, n0] < P.map_vth < w[1000 * PERIOD, n1]
    # no other synapse changed (other directions are never driven)
    others = np.ones(N * L, bool)
    others[[n0, n1, k * L + 2]] = False
    assert w[:, others].max() == 0
    # read-out: after the drive stops level 1 fires at phase 1 every cycle, and its weight changes only by
    # the u9 decay (~19 decrements of 1 here; a 35% tolerance is 3 sigma): the read-out terms cancel exactly
    t_end = 1000 * PERIOD + 8
    late = spikes.spike_steps > t_end
    assert set((spikes.spike_steps[late] % PERIOD).tolist()) == {PHASE_PLACE}
    assert set(spikes.spike_ids[late].tolist()) == {n1}
    assert slope(n1, t_end, steps - 1) == pytest.approx(-decay, rel=0.35)


def test_one_turn_learns_the_polar_profile():
    env = load_environment("2")
    omega, duration = 0.8, 9.5  # 1.2 turns
    sim = SimConfig(duration=duration, omega=omega, odometry=OdometryConfig(scale=0.0, bias_walk=0.0, noise=0.0))
    run = run_slam("2", 0, duration, sim=sim, visual=False)
    w = run.result["place->map:w"].values[-1]
    learned = decode.map_levels(w, L, P.map_vth)
    # ground truth: the level of the nearest wall in each 5-degree direction sector, by ray casting
    edges = np.asarray(P.bins.level_edges)
    fine = env.polar_profile(0, np.radians(np.arange(0, 360, 0.25))).reshape(N, 20)
    true = np.searchsorted(edges, fine.min(axis=1), side="right") - 1
    true[fine.min(axis=1) >= edges[-1]] = -1  # nothing within range: no map entry
    mappable = true >= 0
    agree = learned[mappable] == true[mappable]
    assert mappable.sum() > 60
    assert agree.mean() >= 0.9, f"{agree.mean():.2f} of directions right"
    # every learned level exists in the world within one direction sector of where it is stored
    near = [set(true[(k + d) % N] for d in (-1, 0, 1)) for k in range(N)]
    wrong = [k for k in range(N) if learned[k] >= 0 and learned[k] not in near[k]]
    assert not wrong, f"directions {wrong}: learned {learned[wrong]}, world {true[wrong]}"
    # one class per direction: the competition
    wk = w.reshape(N, L)
    assert ((wk > P.map_vth).sum(axis=1) <= 1).mean() >= 0.95
    # the free-space class is never learned beside a level of the same direction, nor on these walls
    free = run.result["place->map_free:w"].values[-1] > P.map_vth
    assert not (free & (wk > P.map_vth).any(axis=1)).any()
    assert free[mappable].mean() <= 0.1


def test_one_turn_learns_free_space_in_the_gaps():
    # environment 3: two objects, and most directions see nothing within the mapped range
    env = load_environment("3")
    sim = SimConfig(duration=9.5, omega=0.8, odometry=OdometryConfig(scale=0.0, bias_walk=0.0, noise=0.0))
    run = run_slam("3", 0, 9.5, sim=sim, visual=False)
    near = env.polar_profile(0, np.radians(np.arange(0, 360, 0.25))).reshape(N, 20).min(axis=1)
    in_range = near < P.bins.level_edges[-1]
    free = run.result["place->map_free:w"].values[-1] > P.map_vth
    assert (~in_range).sum() > 30
    assert free[~in_range].mean() >= 0.9, f"{free[~in_range].mean():.2f} of the empty directions learned as free"
    assert free[in_range].mean() <= 0.1
