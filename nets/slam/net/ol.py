"""OL: likelihood neurons, the learned map matched against the current view.

Likelihood neuron h (a heading) has one leaf per (bin j, level l) that passes only when two spikes
coincide: map neuron (k = h + j - 6, l) and sensory neuron (j, l); and one leaf per bin for the free-space
class: free map neuron k with all three inverse neurons of bin j (the camera sees nothing within range),
a 4-way coincidence of half weights. Map neurons fire at phase 1 when read out by the place cell
(arriving at phase 2) and at phases 0 and 3 when learning (arriving at phases 1 and 0); the gateway
drives these sensory and inverse neurons only at phase 2, so only read-out spikes can ever be matched.
A sum tree feeds ``acc``, a leaky integrator dendrite that never spikes (so it never resets): its voltage
is the match count averaged over ~``4096 / dv`` steps. The memoryless soma adds the shared dither
(clock.py) and fires when the sum crosses its threshold, so its rate is a linear function of the
integrated score, clipped to [0, 1] spike per step, and equal scores give identical spike trains.

The inhibitory branch is the same computation against the *inverse* sensory neurons (the map says level
l where the camera sees another level, or nothing) and, for the free-space class, against the sensory
neurons (the map says free where the camera sees a wall): an interneuron per heading (IOL, rate =
mismatches / 12) whose spikes inhibit its likelihood neuron's integrator, because a join can only add.
One mismatch cancels ``ol_beta`` matches.
"""

from __future__ import annotations

import numpy as np

from neuromesh.model.compartment import Compartment
from neuromesh.model.dendrite import Join, Neuron
from neuromesh.network import Network

from .clock import dither_levels
from .params import SlamParams
from .rft import allocentric, coincidence_leaf
from .trees import MEMORYLESS, sum_tree


def match_unit(p: SlamParams, dv: int) -> float:
    """acc voltage of one match per cycle, held (2 leaf_w << 6 per cycle, integrated over 4096 / dv steps)."""
    return 2 * p.leaf_w * 64 * (4096 / dv) / 4


def _matcher(p: SlamParams, dv: int, vth_v: float) -> Neuron:
    leaves = [f"e{j}_{l}" for j in range(p.n_bins) for l in [*range(p.n_levels), "f"]]
    comps = {c: coincidence_leaf(2, p.leaf_w) for c in leaves}
    nodes, joins, top = sum_tree(leaves, "s")
    comps |= nodes
    comps["acc"] = Compartment(du=4096, dv=dv, vth=0, thr_mode="pass_v")
    joins["acc"] = Join("ADD", top)
    comps["soma"] = Compartment(vth=int(round(vth_v / 64)), **MEMORYLESS)
    joins["soma"] = Join("ADD", "acc")
    return Neuron(comps, joins)


def _dither(net: Network, p: SlamParams, grp: str, span_v: float, wexp: int) -> None:
    """Every dither neuron -> every soma of ``grp``, weights spanning (0, span_v) in soma voltage."""
    w = np.round(dither_levels(p.n_dither) * span_v / 2 ** (6 + wexp)).astype(int)
    if w.max() > 255:
        raise ValueError(f"{grp}: dither weights {w.max()} exceed 8 bits; raise the weight exponent")
    n = net.groups[grp].n
    net.connect("dither", grp, w=np.repeat(w[:, None], n, axis=1), kind="dense", weight_exp=wexp,
                name=f"dither->{grp}")  # fmt: skip


def add_ol(net: Network, p: SlamParams) -> None:
    N, F, L = p.n_hd, p.n_bins, p.n_levels
    mu_o, mu_i = match_unit(p, p.ol_acc_dv), match_unit(p, p.iol_acc_dv)
    # OL: rate 0 at ol_rate_lo, 1 at ol_rate_hi (mu); IOL: rate = mismatches / iol_rate_hi
    net.group("ol", N, _matcher(p, p.ol_acc_dv, p.ol_rate_hi * mu_o))
    # IOL starts a core, so its cores hold the headings of OL's (10 a core): a placement can then keep each
    # heading's two neurons, and iol -> ol, on one worker (docs/deploy.md)
    net.group("iol", N, _matcher(p, p.iol_acc_dv, p.iol_rate_hi * mu_i), new_core=True)
    _dither(net, p, "ol", (p.ol_rate_hi - p.ol_rate_lo) * mu_o, wexp=7)
    _dither(net, p, "iol", p.iol_rate_hi * mu_i, wexp=6)
    h = np.arange(N)
    half = p.leaf_w // 2
    for j in range(F):
        k = allocentric(p, h, j)
        for l in range(L):
            leaf = f"e{j}_{l}"
            for grp, sense in (("ol", "sensory"), ("iol", "inverse")):
                net.connect("map", (grp, leaf), w=p.leaf_w, kind="edges", pre=k * L + l, post=h,
                            name=f"map->{grp}.{leaf}")  # fmt: skip
                net.connect(sense, (grp, leaf), w=p.leaf_w, kind="edges", pre=np.full(N, j * L + l), post=h,
                            name=f"{sense}->{grp}.{leaf}")  # fmt: skip
        # the free-space class: a match is map_free(k) with the bin's three inverse neurons (a free bin), a
        # 4-way coincidence of half weights; a mismatch is map_free(k) with any sensory neuron (a wall)
        leaf = f"e{j}_f"
        three = np.repeat(j * L + np.arange(L), N), np.tile(h, L)
        net.connect("map_free", ("ol", leaf), w=half, kind="edges", pre=k, post=h, name=f"map_free->ol.{leaf}")
        net.connect("inverse", ("ol", leaf), w=half, kind="edges", pre=three[0], post=three[1],
                    name=f"inverse->ol.{leaf}")  # fmt: skip
        net.connect("map_free", ("iol", leaf), w=p.leaf_w, kind="edges", pre=k, post=h, name=f"map_free->iol.{leaf}")
        net.connect("sensory", ("iol", leaf), w=p.leaf_w, kind="edges", pre=three[0], post=three[1],
                    name=f"sensory->iol.{leaf}")  # fmt: skip
    # an IOL spike (rate X / 12 per step) takes ol_beta * 12 / tau_ol mu-steps from the OL integrator, so
    # in the mean it subtracts ol_beta mu per mismatch
    w_inh = p.ol_beta * mu_o * p.iol_rate_hi / (4096 / p.ol_acc_dv)
    wexp = 4
    w = int(round(w_inh / 2 ** (6 + wexp)))
    net.connect("iol", ("ol", "acc"), w=-w, weight_exp=wexp, kind="one_to_one", sign_mode="inh", name="iol->ol")
