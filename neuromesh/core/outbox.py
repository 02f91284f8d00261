"""Where a unit's output spikes go: its destination cores in slot order, grouped by receiving actor.

A unit (a core batch, the input source's router) fans its fired somas out into one CSR buffer: a run
of input-axon ids per destination core, called a slot (kernel.route_events). ``group`` orders the
slots by (actor holding the core, core), so that each receiving actor's share of a step is one
contiguous run and its packet is three slices of the buffer, with no per-core work in Python.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from ..packet import Packet


class Outbox:
    def __init__(self, cores: Iterable[int]):
        self.cores = np.array(sorted({int(c) for c in cores}), np.uint32)
        self.src = -1
        self.runs = [(int(c), k, k + 1) for k, c in enumerate(self.cores.tolist())]  # ungrouped: per core

    def slots(self, dst: np.ndarray) -> np.ndarray:
        """The slot of each destination core in ``dst`` (all among ``cores``), before ``group``."""
        return np.searchsorted(self.cores, np.asarray(dst, np.int64)).astype(np.int32)

    def group(self, src: int, actor_of_core: np.ndarray, out_slot: np.ndarray) -> None:
        """Packets come from actor ``src``; slots are reordered by ``actor_of_core`` and ``out_slot``
        (route -> slot, -1 for a route that stays in the unit) is renumbered in place."""
        owner = np.asarray(actor_of_core)[self.cores.astype(np.int64)]
        order = np.lexsort((self.cores, owner))
        new = np.empty(len(order), np.int64)
        new[order] = np.arange(len(order))
        routed = out_slot >= 0
        out_slot[routed] = new[out_slot[routed]]
        self.cores, owner = self.cores[order], owner[order].tolist()
        self.src = src
        self.runs = []
        for k, a in enumerate(owner):
            if k and owner[k - 1] == a:
                self.runs[-1] = (a, self.runs[-1][1], k + 1)
            else:
                self.runs.append((a, k, k + 1))

    def packets(self, t: int, slot_ptr: np.ndarray, out_buf: np.ndarray) -> dict[int, Packet]:
        """This step's packets by receiving actor (only those that receive spikes)."""
        sp = slot_ptr.tolist()
        if not sp[-1]:
            return {}
        out = out_buf[: sp[-1]].copy()  # one copy; the packets hold views of it
        counts = (slot_ptr[1:] - slot_ptr[:-1]).astype(np.uint32)  # np.diff's own overhead is several times this
        cores, src = self.cores, self.src
        return {a: Packet(t, src, cores[k0:k1], counts[k0:k1], out[sp[k0] : sp[k1]])
                for a, k0, k1 in self.runs if sp[k1] > sp[k0]}  # fmt: skip
