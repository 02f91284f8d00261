"""Input sources: the actor that feeds the input ports (a spike schedule here; the sensor gateway later)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..core import kernel as K
from ..core.outbox import Outbox
from ..mapping import Mapping
from ..packet import Packet


class PortRouter:
    """Turns input-neuron gids into packets, through the ports' routing tables (the same compiled
    fan-out and the same Outbox as a core batch, so the cost per step is one kernel call)."""

    def __init__(self, mapping: Mapping, gids: np.ndarray):
        self.local = {int(g): i for i, g in enumerate(gids.tolist())}
        counts = np.diff(mapping.out_ptr)[gids]
        self.out_ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        idx = np.concatenate([np.arange(mapping.out_ptr[g], mapping.out_ptr[g + 1]) for g in gids.tolist()] or [[]])
        idx = idx.astype(np.int64)
        dst = mapping.out_core[idx]
        self.outbox = Outbox(dst.tolist())
        self.out_slot = self.outbox.slots(dst)
        self.out_axon = mapping.out_axon[idx].astype(np.uint32)
        self.slot_ptr = np.zeros(len(self.outbox.cores) + 1, np.int64)
        self.out_buf = np.zeros(len(idx), np.uint32)

    def group_outputs(self, me: int, actor_of_core: np.ndarray) -> None:
        self.outbox.group(me, actor_of_core, self.out_slot)

    def route(self, t: int, local: np.ndarray) -> dict[int, Packet]:
        """The packets of step t by receiving actor; ``local``: positions (in the router's gid list) of
        the input neurons that spike."""
        if local.size == 0:
            return {}
        K.route_events(local, len(local), self.out_ptr, self.out_slot, self.out_axon, self.slot_ptr, self.out_buf)
        return self.outbox.packets(t, self.slot_ptr, self.out_buf)


class Source:
    """Base of input units: its step t sends the input spikes scheduled at step t + 1.

    It exposes the same ``gids`` / ``lut`` / ``spk_buf`` / ``n_spk`` view as a CoreBatch so that probes
    on input groups record what was actually sent (``record_offset`` = 1: under the arrival
    convention those spikes belong to step t + 1).
    """

    record_offset = 1

    def __init__(self, mapping: Mapping, n_gids: int):
        self.gids = np.concatenate([mapping.cores_gids[c] for c in range(mapping.n_cores, mapping.n_total)])
        self.router = PortRouter(mapping, self.gids)
        self.lut = np.full(n_gids, -1, np.int64)
        self.lut[self.gids] = np.arange(len(self.gids))
        self.spk_buf = np.zeros(len(self.gids), np.int64)
        self.n_spk = 0

    def spikes_for(self, t: int) -> np.ndarray:
        """Gids of the input neurons that spike at step t."""
        raise NotImplementedError

    max_block: int | None = None  # the most steps it gives at once (None: any; a source paced by the clock: few)
    # it waits for the clock, so its receivers wait for it: its envelopes go at once, never held for a bundle
    paced: bool = False
    last: int | None = None  # the last step spikes_for is asked for (build_actors sets it): where encoding ahead stops
    # stepped by an actor of its own (not fused): the last step its receivers are known to have completed
    # (build_actors sets it). The source leads them, so how late it encodes says little of how late they step.
    receivers_done: Callable[[], int] | None = None

    def caught_up(self) -> None:
        """Told by its actor once the receivers have completed the run (the tokens of its last step)."""

    def stats(self) -> dict[str, int]:
        """Counters the source keeps (a gateway's input checks), reported with its worker's result."""
        return {}

    def block(self, t0: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The local ids of the input neurons firing at steps t0 .. t0+n-1, as (ptr (n+1,), ids)."""
        parts = [self.lut[self.spikes_for(t)] for t in range(t0, t0 + n)]
        ptr = np.zeros(n + 1, np.int64)
        np.cumsum([len(p) for p in parts], out=ptr[1:])
        return ptr, (np.concatenate(parts) if parts else np.zeros(0, np.int64)).astype(np.int64)

    def group_outputs(self, me: int, actor_of_core: np.ndarray) -> None:
        self.router.group_outputs(me, actor_of_core)

    def step(self, t: int, packets: list[Packet]) -> dict[int, Packet]:
        local = self.lut[self.spikes_for(t + 1)]
        self.n_spk = len(local)
        self.spk_buf[: self.n_spk] = local
        return self.router.route(t, local)


class ScheduleSource(Source):
    """Replays a precomputed schedule (inputs.SpikeSchedule.gids_by_step)."""

    def __init__(self, mapping: Mapping, n_gids: int, gids_by_step: list[np.ndarray]):
        super().__init__(mapping, n_gids)
        self.gids_by_step = gids_by_step

    def spikes_for(self, t: int) -> np.ndarray:
        return self.gids_by_step[t] if t < len(self.gids_by_step) else np.zeros(0, np.int64)
