"""RFT: border cells, egocentric sensory input -> allocentric directions through the HD bump.

Map and border cell k stands for the allocentric direction (k + 1/2) x 5 degrees; egocentric bin j
(centre (j - 5.5) x 5 degrees) seen at heading cell i looks at k = i + j - 6. Border cell (k, l) has one
coincidence leaf per bin j, driven by HD cell k - j + 6 and by sensory neuron (j, l): a leaf passes only
when both spiked in the same step (weights a + a, threshold between a and 2a). A balanced ADD tree sums
the leaves; the soma fires when the sum is positive AND its phase gate (the place cell, delayed to
phase 3) fires, so border spikes, and the map learning they drive, happen at one phase of the cycle.
"""

from __future__ import annotations

import numpy as np

from neuromesh.model.compartment import Compartment
from neuromesh.model.dendrite import Join, Neuron
from neuromesh.network import Network

from .params import PHASE_BORDER, PHASE_PLACE, SlamParams
from .trees import MEMORYLESS, sum_tree


def allocentric(p: SlamParams, heading_cell, bin_j):
    """Border/map direction index seen in egocentric bin j at HD cell i."""
    return (np.asarray(heading_cell) + np.asarray(bin_j) - p.n_bins // 2) % p.n_hd


def coincidence_leaf(n_inputs: int, w: int) -> Compartment:
    """A dendrite that passes its voltage only when all n inputs (weight w each) spike together."""
    return Compartment(vth=int(w * (n_inputs - 0.5)), thr_mode="pass_v", **MEMORYLESS)


def border_neuron(p: SlamParams) -> Neuron:
    """12 coincidence leaves -> ADD tree whose top needs ``border_min`` coincidences -> AND(top, phase gate)."""
    leaves = [f"c{j}" for j in range(p.n_bins)]
    comps = {c: coincidence_leaf(2, p.leaf_w) for c in leaves}
    nodes, joins, top = sum_tree(leaves, "s")
    comps |= nodes
    # the top node's threshold crossing is what the soma's AND sees: at least ``border_min`` coincidences
    comps[top] = Compartment(vth=int(2 * p.leaf_w * (p.border_min - 0.5)), thr_mode="pass_v", **MEMORYLESS)
    comps["gate"] = Compartment(vth=10, **MEMORYLESS)
    comps["soma"] = Compartment(vth=0, bias=1, **MEMORYLESS)
    joins["soma"] = Join("AND", top, "gate")
    return Neuron(comps, joins)


def add_rft(net: Network, p: SlamParams) -> None:
    F, L, N = p.n_bins, p.n_levels, p.n_hd
    # the view twice: "sensory"/"inverse" fire at phase 2 (read by the likelihood leaves, OL), their copies
    # "sensory_rft"/"inverse_rft" at phase 3 (read by the border cells): each spike reaches only synapses that
    # can use it, which halves the synaptic events of the view (gateway_config's phase_groups)
    for g in ("sensory", "inverse", "sensory_rft", "inverse_rft"):
        net.input(g, F * L)
    net.input("place", p.n_places)
    net.group("border", N * L, border_neuron(p))  # neuron index k * L + l
    net.group("border_free", N, border_neuron(p))  # direction k: nothing within the mapped range
    k, l = np.meshgrid(np.arange(N), np.arange(L), indexing="ij")
    half = p.leaf_w // 2
    for j in range(F):
        hd_cell = (k - j + F // 2) % N
        net.connect("hd", ("border", f"c{j}"), w=p.leaf_w, kind="edges", pre=hd_cell.ravel(),
                    post=(k * L + l).ravel(), name=f"hd->border.c{j}")  # fmt: skip
        net.connect("sensory_rft", ("border", f"c{j}"), w=p.leaf_w, kind="edges", pre=(j * L + l).ravel(),
                    post=(k * L + l).ravel(), name=f"sensory->border.c{j}")  # fmt: skip
        # a free bin fires all three of its inverse neurons (a wall at level l fires only the other two):
        # the free leaf is a 4-way coincidence of half weights, HD cell and the bin's three inverse neurons
        kk = np.arange(N)
        net.connect("hd", ("border_free", f"c{j}"), w=half, kind="edges", pre=(kk - j + F // 2) % N, post=kk,
                    name=f"hd->border_free.c{j}")  # fmt: skip
        net.connect("inverse_rft", ("border_free", f"c{j}"), w=half, kind="edges",
                    pre=np.repeat(j * L + np.arange(L), N), post=np.tile(kk, L),
                    name=f"inverse->border_free.c{j}")  # fmt: skip
    delay = (PHASE_BORDER - PHASE_PLACE) % 4  # the place spike at phase 1 opens the gate at phase 3
    for g in ("border", "border_free"):
        net.connect("place", (g, "gate"), w=64, kind="dense", delay=delay, name=f"place->{g}.gate")
