"""Scheduled spike input for input groups.

Arrival convention (the NxSDK spike-generator one, loihi-model.md §1.5): an input spike scheduled *at
step t* acts like a spike that a virtual neuron emitted at step t-1, so on a synapse with delay d it
reaches u at step t + d; with delay 0 it is integrated in the same step t. The sensor gateway follows
the same convention: its packet for step t-1 carries the spikes scheduled at step t.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .network import Network, as_int


@dataclass
class SpikeSchedule:
    """Per input group: the steps (>= 1) and neuron indices of its spikes."""

    spikes: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    def add(self, net: Network, group: str, steps, ids) -> None:
        if group not in net.groups or not net.groups[group].is_input:
            have = sorted(g.name for g in net.groups.values() if g.is_input)
            raise ValueError(f"spike schedule: {group!r} is not an input group of the network; inputs are {have}")
        steps = as_int(f"spike schedule for {group!r}", "steps", steps).ravel()
        ids = as_int(f"spike schedule for {group!r}", "ids", ids).ravel()
        if steps.shape != ids.shape:
            raise ValueError(f"spike schedule for {group!r}: steps {steps.shape} and ids {ids.shape} differ in length")
        n = net.groups[group].n
        if ids.size and (ids.min() < 0 or ids.max() >= n):
            raise ValueError(f"spike schedule for {group!r}: ids must be in [0, {n}), got {ids.min()}..{ids.max()}")
        if steps.size and steps.min() < 1:
            raise ValueError(f"spike schedule for {group!r}: steps start at 1, got {steps.min()}")
        old = self.spikes.get(group, (np.zeros(0, np.int64), np.zeros(0, np.int64)))
        self.spikes[group] = (np.concatenate([old[0], steps]), np.concatenate([old[1], ids]))

    def gids_by_step(self, net: Network, steps: int) -> list[np.ndarray]:
        """For t = 0..steps: the gids of the input neurons that spike at step t (unique, sorted). One sort
        of all spikes, not a Python loop over them: a 120 s SLAM input has 2.3M (0.72 s -> 0.24 s)."""
        t, g = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)]
        for group, (st, ids) in self.spikes.items():
            keep = st <= steps
            t.append(st[keep])
            g.append(net.groups[group].gids(None, ids[keep]))
        t, g = np.concatenate(t), np.concatenate(g)
        order = np.lexsort((g, t))
        t, g = t[order], g[order]
        first = np.ones(len(t), bool)
        first[1:] = (t[1:] != t[:-1]) | (g[1:] != g[:-1])
        t, g = t[first], g[first]
        cut = np.searchsorted(t, np.arange(steps + 2))
        return [g[cut[i] : cut[i + 1]] for i in range(steps + 1)]
