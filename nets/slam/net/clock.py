"""The dither clock: a ring of memoryless neurons, exactly one of which fires at every step.

A one-step pulse from the gateway starts neuron 0; each neuron fires the next one in the following step,
so neuron i fires at steps t0 + i (mod n). Every rate-coded likelihood soma receives one synapse from
every ring neuron, of weight ``level(i)``: the soma sees the same dither sequence as every other, so two
likelihood neurons whose integrated scores are equal spike at exactly the same steps (no phase noise),
and the one with the larger score spikes at a superset of the other's steps.
"""

from __future__ import annotations

import numpy as np

from neuromesh.model.compartment import Compartment
from neuromesh.network import Network

from .params import SlamParams
from .trees import MEMORYLESS


def add_dither(net: Network, p: SlamParams) -> None:
    n = p.n_dither
    net.input("dither_start", 1)
    net.group("dither", n, Compartment(vth=10, **MEMORYLESS))
    i = np.arange(n)
    net.connect("dither", "dither", w=64, kind="edges", pre=i, post=(i + 1) % n, name="dither->next")
    net.connect("dither_start", "dither", w=64, kind="edges", pre=[0], post=[0], name="dither_start")


def dither_levels(n: int) -> np.ndarray:
    """Dither level of ring neuron i as a fraction in (0, 1): (r(i) + 1/2) / n with r(i) = i g mod n, g the
    integer nearest n / golden ratio that is coprime with n: a permutation whose short runs already spread
    over the whole range. ``n`` must be coprime with the place cell's 4-step cycle (odd), or each level
    would always meet the same phase of the cycle, where the integrators' in-cycle ripple would bias it."""
    if n % 2 == 0:
        raise ValueError(f"the dither ring needs an odd number of levels (coprime with the 4-step cycle), got {n}")
    g = next(g for g in sorted(range(1, n), key=lambda g: abs(g - n / 1.618034)) if np.gcd(g, n) == 1)
    return ((np.arange(n) * g) % n + 0.5) / n


TICK_DELAY = 3  # as long as SLAM's other delays (dm.py), so the clock does not lengthen the delay ring


def add_tick(net: Network, name: str, period: int) -> None:
    """A clock neuron ``name`` (neuron 0 of a small delay ring) that fires once every ``period`` steps.

    Neuron i fires neuron i+1 after 1 + d_i steps, the d_i summing to period - (ring size), each at most
    TICK_DELAY: a core batch keeps a delay ring of (longest delay + 1, rounded up to a power of two) slots
    per compartment, so two neurons with delays 31 and 32 would make SLAM's ring 64 slots (5.7 MB, each
    step's slot cold in the cache) instead of the 4 its other connections need (+5 % steps/s side by
    side, docs/engine.md)."""
    m = max(-(-period // (TICK_DELAY + 1)), 2)
    gaps = [period // m + (1 if i < period % m else 0) for i in range(m)]  # steps from neuron i to i+1
    net.input(f"{name}_start", 1)
    net.group(name, m, Compartment(vth=10, **MEMORYLESS))
    for i, g in enumerate(gaps):
        net.connect(name, name, w=64, kind="edges", pre=[i], post=[(i + 1) % m], delay=g - 1, name=f"{name}.{i}")
    net.connect(f"{name}_start", name, w=64, kind="edges", pre=[0], post=[0], name=f"{name}_start")
