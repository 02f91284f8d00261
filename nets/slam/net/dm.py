"""DM: map neurons learning the polar map from the place cell.

Map neuron (k, l) is driven one-to-one by border cell (k, l) and receives a plastic synapse from every
place cell; free-space map neuron k (``map_free``), driven by free-space border cell k, is a fourth class
of direction k ("nothing within the mapped range"), learned by the same rule. The rule is the paper's
eq. (1), dw = A x1 y0 - B u_k, written for a network that also reads its map and must keep one class per
direction:

    dw = A x1 y0 u2  +  C x2 y0 u2  -  C x2 y0  +  C x2 y0 x0  -  B x1 u9

* phase 0 (u2 = 1): map spikes there are caused only by border cells (the view, through the HD bump):
  + A x1, the Hebbian term (the two C products cancel);
* phase 1 (x0 = 1, the place cell's own spike): the read-out spikes of learned map neurons: the two C
  products cancel, so reading the map does not change it. They cancel exactly because C = 2^-7 and the
  trace is an integer: each product is a whole number of the accumulator's 2^-7 units (with C = 2^-9 the
  two products floor to -32 and +31 units and every read-out would leak ~0.01 of a weight step);
* phase 3: the class competition: border (k, l) also excites the other classes of direction k (the
  free-space class included), delayed to phase 3, where a spike depresses by C x2. x2 is the place
  cell's second, fast trace (impulse 32, tau 4 steps: ~31 two steps after the place spike), which makes
  the competition ~0.24 per cycle, a quarter of the potentiation's maximum: it takes ~900 cycles (3.6 s
  of contradicting view, two or three turns) to unlearn a saturated weight, so the jitter of a bump edge
  or a few seconds of drift in a gap cannot erase the map, while a lasting change of the world is
  relearned;
* every 512 steps (u9, the paper's u_k): - B x1, a slow forgetting of what is no longer seen (a
  direction the camera never sees again, e.g. behind a dropout, fades).

WTA (the paper's "inhibition of the nearby map neurons ... a single map neuron active at each location"):
a recalled class of direction k inhibits the other classes of k at phase 0, so while direction k holds a
class no other class can be learned there: a new one must first win the competition. With the free-space
class every direction holds something after the first turn, so a bump that drifted in a gap cannot
extend an object into the free space next to it (it would have to unlearn "free" there for seconds
first). Only the read-out spikes (phase 1, delay 2) land at phase 0; the learning spikes land at phase 3,
where the competition drive (2x the border drive) still wins over them.

Every term carries x1 or x2, the place cell's traces, so only the synapses of the place the robot is at
change: the maps of the double-T maze's other places persist. A learned weight above the map threshold
makes the place cell alone fire the map neuron: that is the read-out the likelihood network uses.
"""

from __future__ import annotations

import numpy as np

from neuromesh.model.compartment import Compartment
from neuromesh.network import Learning, Network, Trace

from .params import SlamParams
from .trees import MEMORYLESS


def add_dm(net: Network, p: SlamParams) -> None:
    N, L = p.n_hd, p.n_levels
    net.group("map", N * L, Compartment(vth=p.map_vth, **MEMORYLESS))
    net.group("map_free", N, Compartment(vth=p.map_vth, **MEMORYLESS))
    net.connect("border", "map", w=p.map_w_border, kind="one_to_one", name="border->map")
    net.connect("border_free", "map_free", w=p.map_w_border, kind="one_to_one", name="border_free->map_free")
    # the classes of direction k: (map, k * L + l) for the levels l and (map_free, k); every class competes
    # with every other class of its direction
    cls = [("map", k * L + l) for k in range(N) for l in range(L)] + [("map_free", k) for k in range(N)]
    direction = np.array([i // L for i in range(N * L)] + list(range(N)))
    groups = np.array([c[0] for c in cls])
    idx = np.array([c[1] for c in cls])
    a, b = np.nonzero((direction[:, None] == direction[None, :]) & ~np.eye(len(cls), dtype=bool))
    for src_map, src_border in (("map", "border"), ("map_free", "border_free")):
        for dst in ("map", "map_free"):
            m = (groups[a] == src_map) & (groups[b] == dst)
            if not m.any():
                continue
            pre, post = idx[a[m]], idx[b[m]]
            # border spikes at phase 3; +1 step and a delay of 3 land them at the next phase 3
            net.connect(src_border, dst, w=p.map_w_compete, kind="edges", pre=pre, post=post, delay=3,
                        name=f"{src_border}->{dst}.compete")  # fmt: skip
            # read-out spikes at phase 1; +1 step and a delay of 2 land them at phase 0
            net.connect(src_map, dst, w=-p.map_w_wta, kind="edges", pre=pre, post=post, delay=2, sign_mode="inh",
                        name=f"{src_map}->{dst}.wta")  # fmt: skip
    for dst in ("map", "map_free"):
        lrn = Learning(dw=p.learn_rule, x1=Trace(impulse=127, tau=16.0), x2=Trace(impulse=p.x2_impulse, tau=p.x2_tau))
        net.connect("place", dst, w=0, kind="dense", learning=lrn, name=f"place->{dst}")
