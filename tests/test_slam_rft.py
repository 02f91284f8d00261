"""RFT alone (HD as an input group): which border cells fire for a given bump and view, against a
brute-force enumeration of the coincidences, and the allocentric angles they stand for against the
geometry of a world seen from several headings."""

import numpy as np
import pytest

from nets.slam.net.params import PERIOD, PHASE_BORDER, PHASE_PLACE, SlamParams
from nets.slam.net.rft import add_rft
from nets.slam.world.geometry import load_environment
from neuromesh.gateway.depth import NO_DATA
from neuromesh.gateway.encoders import level_neurons
from neuromesh.inputs import SpikeSchedule
from neuromesh.network import Network
from neuromesh.runtime.local import run_local

P = SlamParams()
N, F, L = P.n_hd, P.n_bins, P.n_levels
CYCLES = 6


def run_border(bump, levels):
    """Border cells (k, l) that fire at phase 3 of every cycle, for HD cells ``bump`` and per-bin levels."""
    net = Network(name="rft", seed=0)
    net.input("hd", N)
    add_rft(net, P)
    net.probe("border", "spikes")
    sens, inv = level_neurons(np.asarray(levels), L)
    steps = PERIOD * CYCLES
    sched = SpikeSchedule()
    t = np.arange(1, steps + 1)
    sched.add(net, "hd", np.repeat(t, len(bump)), np.tile(bump, steps))  # the ring fires every step
    ts = t[np.isin(t % PERIOD, ((PHASE_PLACE + 1) % PERIOD, PHASE_BORDER))]  # the gateway's sensory phases
    sched.add(net, "sensory_rft", np.repeat(ts, len(sens)), np.tile(sens, len(ts)))
    tp = t[t % PERIOD == PHASE_PLACE]
    sched.add(net, "place", tp, np.zeros(len(tp), int))
    d = run_local(net, steps, schedule=sched)["border:spikes"]
    assert set((d.spike_steps % PERIOD).tolist()) <= {PHASE_BORDER}, "border cells fire only at phase 3"
    fired = {}
    for s, i in zip(d.spike_steps.tolist(), d.spike_ids.tolist(), strict=True):
        fired.setdefault((i // L, i % L), set()).add(s)
    full = {s for s in range(PERIOD, steps + 1) if s % PERIOD == PHASE_BORDER and s > PERIOD}
    steady = {kl for kl, s in fired.items() if full <= s}
    assert steady == set(fired), "a border cell fires in every cycle or never"
    return steady


def brute_force(bump, levels):
    """Enumerate every (HD cell i, bin j) pair: i + j - 6 is the allocentric direction k of bin j seen from
    heading i; border (k, l) needs border_min coincident pairs whose bin sees level l."""
    count = {}
    for i in bump:
        for j, lev in enumerate(levels):
            if 0 <= lev < L:
                k = (i + j - F // 2) % N
                count[(k, lev)] = count.get((k, lev), 0) + 1
    return {kl for kl, c in count.items() if c >= P.border_min}


def bump_at(c, width):
    return [int((c + d) % N) for d in range(-(width // 2), width - width // 2)]


@pytest.mark.parametrize("width", [4, 5])
def test_border_cells_match_brute_force_on_random_views(width):
    rng = np.random.default_rng(7)
    for _ in range(4):
        c = int(rng.integers(N))
        # runs of equal levels (walls), free bins (level L) and dropouts, like a real scan
        levels = np.repeat(rng.integers(-1, L + 1, size=4), 3)
        levels[rng.random(F) < 0.15] = NO_DATA
        assert run_border(bump_at(c, width), levels) == brute_force(bump_at(c, width), levels)


def view_levels(env, heading, rays_per_bin=40):
    """Levels of the 12 egocentric bins from a noise-free ray cast at ``heading`` (rad), the gateway's rule:
    the nearest hit of each 5-degree bin, quantised with the network's level edges."""
    b = P.bins
    bearings = (np.arange(F * rays_per_bin) + 0.5) / rays_per_bin * b.bin_width - F * b.bin_width / 2
    dist = env.polar_profile(0, heading + bearings)
    return b.levels(dist, bearings)


@pytest.mark.parametrize("env_name, cells", [("3", (23, 27, 31, 62)), ("4", (14, 18, 22, 50))])
def test_allocentric_angles_agree_with_the_geometry(env_name, cells):
    env = load_environment(env_name)
    edges = np.asarray(P.bins.level_edges)
    seen = {}
    for c in cells:  # three headings 20 degrees apart share part of their view; the fourth looks elsewhere
        heading = c * P.hd_step
        fired = run_border(bump_at(c, 5), view_levels(env, heading))
        assert fired, "a wall in view must drive some border cell"
        for k, l in fired:
            # the wall at level l lies within 2 cells (the bump's half width) of direction k
            angles = (k + 0.5) * P.hd_step + np.radians(np.linspace(-12.5, 12.5, 51))
            lev = np.searchsorted(edges, env.polar_profile(0, angles), side="right") - 1
            assert l in lev, f"border ({k}, {l}) at {(k + 0.5) * 5} deg: the world has levels {set(lev)} there"
            seen.setdefault(k, {})[c] = l
    # a direction seen from several headings is represented by the same border cell: allocentric
    overlap = [k for k, by in seen.items() if len(by) > 1]
    assert len(overlap) >= 5
    for k in overlap:
        assert len(set(seen[k].values())) == 1, f"direction {k}: {seen[k]}"


def test_nothing_fires_without_the_place_gate_or_without_a_bump():
    levels = np.zeros(F, int)
    assert run_border([], levels) == set()
    net = Network(name="rft", seed=0)
    net.input("hd", N)
    add_rft(net, P)
    net.probe("border", "spikes")
    sched = SpikeSchedule()
    sens, _ = level_neurons(levels, L)
    t = np.arange(1, 41)
    sched.add(net, "hd", np.repeat(t, 5), np.tile(bump_at(30, 5), 40))
    sched.add(net, "sensory_rft", np.repeat(t, len(sens)), np.tile(sens, 40))
    assert len(run_local(net, 40, schedule=sched)["border:spikes"].spike_steps) == 0  # no place cell
