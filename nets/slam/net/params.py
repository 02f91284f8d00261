"""Every number of the SLAM network in one place (the paper gives almost none; docs/slam.md explains each).

Timing. One step is ``dt`` = 1 ms. A 4-step cycle, clocked by the place cell, separates what the
network does with the map:

* phase 1: the place cell fires (gateway): learned map neurons fire (recall); their spikes reach the
  likelihood leaves at phase 2, together with the sensory (and inverse) spikes of phase 2;
* phase 3: border cells fire (HD x sensory coincidences of phase 3, gated by the place cell delayed by 2),
  and the same border spikes, delayed by 3 more steps, drive the *other* levels' map neurons at phase 3
  (the level competition);
* phase 0: border spikes reach their own map neurons: the only map spikes that potentiate (u2).

So read-out spikes never change the map they read, and the level competition depresses only the levels a
border cell contradicts.

Rate coding. Likelihood (OL, IOL) neurons turn a leaky-integrated match score into a spike rate by
comparing it, every step, with a *shared* deterministic dither (a ring of ``n_dither`` clock neurons, one
of them active per step, each adding its own level to every likelihood soma). Two headings with the same
score therefore spike at exactly the same steps: see bi.py for why the correction needs that.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from neuromesh.gateway.depth import DepthBins

PERIOD = 4  # the cycle clocked by the place cell
PHASE_PLACE = 1  # place cells fire (gateway) -> map recall at this phase
PHASE_BORDER = 3  # border cells fire -> map neurons learn at phase 0


@dataclass(frozen=True)
class SlamParams:
    n_hd: int = 72  # head-direction cells; 72 x 5 degrees (the paper's "75" would be 375 degrees)
    # 12 egocentric 5-degree bins (60-degree camera) x 3 distance levels (edges in metres; docs/slam.md)
    bins: DepthBins = DepthBins(level_edges=(0.5, 0.85, 1.2, 1.5))
    n_places: int = 1
    dt: float = 0.001

    # HD ring: memoryless cells (du = dv = 4096) whose next state is a function of this step's spikes,
    # so the bump is a discrete attractor with a width in [W_MIN, W_MAX] (see hd.py)
    # Bump of width W: an edge cell survives iff w_self + w_near + w_far - W*w_inh > vth (W <= 5), the cell
    # outside the edge joins iff w_near + w_far - W*w_inh > vth (W <= 3): widths 4 and 5 are stable.
    hd_vth: int = 100
    hd_w_self: int = 40
    hd_w_near: int = 110  # |d| = 1
    hd_w_far: int = 60  # |d| = 2
    hd_w_inh: int = 20  # every HD cell inhibits every HD cell
    hd_w_shift: int = 90  # a transition volley: + to the cell ahead, - to the cell behind (works up to W = 7)
    bump_init: int = 5  # cells of the initial bump

    # RFT coincidence leaves: HD and sensory spikes of weight a each; a leaf passes only 2a
    leaf_w: int = 64
    border_min: int = 3  # coincidences (of the bump's ~5 cells) a border cell needs: only the bump's core counts

    # DM: map neurons, recall when the learned weight > map_vth (the place cell alone); border drive 64 > 40
    map_w_border: int = 64
    map_vth: int = 40
    # eq. (1) with documented factors (dm.py): potentiation A x1 at phase 0 (u2), A = 2^-8; competition C x2 for
    # a spike at phase 3 (the u2 and x0 products cancel it at phases 0 and 1), C = 2^-7 on the place cell's fast
    # second trace x2 (~31 at phase 3, so C x2 ~ 0.24 per cycle); decay B x1 every 512 steps, B = 2^-7. The C
    # products are whole numbers of accumulator units (integer x2 times 2^-7), so they cancel exactly
    learn_rule: str = "dw = 2^-8*x1*y0*u2 + 2^-7*x2*y0*u2 - 2^-7*x2*y0 + 2^-7*x2*y0*x0 - 2^-7*x1*u9"
    x2_impulse: int = 32
    x2_tau: float = 4.0
    map_w_compete: int = 128  # border (k, l) -> map (k, l' != l) at phase 3: a spike there depresses
    map_w_wta: int = 64  # recalled map (k, l) -> map (k, l' != l) at phase 0: blocks learning another level

    # shared dither (the likelihood neurons' rate code): n levels, one per step, in a well-spread order; odd,
    # so that every level meets every phase of the 4-step cycle
    n_dither: int = 17
    # OL / IOL: coincidence leaves -> ADD tree -> leaky integrator dendrite (acc) -> memoryless soma
    # acc integrates one match (2 x leaf_w) per cycle with time constant 4096 / ol_acc_dv steps; in "match
    # units" (mu: one match every cycle, held) acc = 2 leaf_w 64 (4096 / dv) / 4
    ol_acc_dv: int = 128  # OL: tau 32 steps (lag 32 ms: 0.7 degrees at 0.4 rad/s)
    iol_acc_dv: int = 256  # IOL: tau 16 steps
    ol_rate_lo: float = 2.0  # OL score (mu) at which the rate is 0 ...
    ol_rate_hi: float = 13.0  # ... and at which it is 1 spike per step (12 bins match at most: never saturates)
    iol_rate_hi: float = 12.0  # IOL: rate = mismatches / 12 (12 bins x one mapped level each)
    ol_beta: float = 1.5  # one mismatch cancels 1.5 matches (the inhibitory branch's weight)
    # BI: PASS(gate = HD cell AND enable, value = the OL spike); the correction: relay neurons
    # AND(BI spike, correction clock) -> HD neighbours; the clock's period sets the correction gain
    corr_period: int = 65  # steps; coprime with n_dither (and odd), so the ticks sample every level and phase
    corr_w_hd: int = 60

    @property
    def hd_step(self) -> float:
        return 2 * np.pi / self.n_hd

    @property
    def n_bins(self) -> int:
        return self.bins.n_bins

    @property
    def n_levels(self) -> int:
        return self.bins.n_levels
