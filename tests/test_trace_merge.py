"""Merging recorded spikes: every part's chunks, as int64, sorted by step then id, up to a last step."""

import numpy as np

from neuromesh.inputs import SpikeSchedule
from neuromesh.model.compartment import Compartment
from neuromesh.network import Network, Probe
from neuromesh.runtime import local
from neuromesh.runtime.local import run_local
from neuromesh.trace.probes import merge
from neuromesh.trace.records import Chunk, Part, merge_parts


def _part(actor: int, chunks: list[tuple[int, int, np.ndarray, np.ndarray]]) -> Part:
    return Part(actor, [actor], {}, [Chunk(t0, t1, {0: (s, i)}, {}) for t0, t1, s, i in chunks])


def test_parts_merge_sorted_as_int64_up_to_end():
    rng = np.random.default_rng(0)
    pairs = {(int(t), int(n)) for t, n in zip(rng.integers(1, 40, 300), rng.integers(0, 50, 300), strict=True)}
    by_actor = [sorted(p for p in pairs if p[1] % 3 == a) for a in range(3)]  # each actor holds some neurons
    parts = []
    for a, rows in enumerate(by_actor):
        s = np.array([t for t, _ in rows], np.int16)
        i = np.array([n for _, n in rows], np.int32 if a else np.int16)
        cut = len(s) // 2  # two chunks each, narrow dtypes as the recorder and the files keep them
        parts.append(_part(a, [(1, 20, s[:cut], i[:cut]), (21, 40, s[cut:], i[cut:])]))
    probe = Probe("g", "spikes")
    for end in (None, 25):
        d = merge_parts([probe], [np.arange(50)], parts, end=end)["g:spikes"]
        want = sorted(p for p in pairs if end is None or p[0] <= end)
        assert d.spike_steps.dtype == d.spike_ids.dtype == np.int64
        assert list(zip(d.spike_steps.tolist(), d.spike_ids.tolist(), strict=True)) == want


def test_recorded_spikes_are_kept_narrow(monkeypatch):
    """A run holds its spikes until it ends: as int16/int32 (4-8 bytes a spike), not int64 (16)."""
    net = Network(seed=0)
    net.input("in", 3)
    net.group("g", 3, Compartment(du=4096, dv=4096, vth=1))
    net.connect("in", "g", kind="one_to_one", w=100)
    net.probe("g", "spikes")
    sched = SpikeSchedule()
    sched.add(net, "in", [1, 2, 2, 5], [0, 1, 2, 0])
    parts = []

    def spy(net_, probes, recorders):
        parts.extend(r.part for r in recorders)
        return merge(net_, probes, recorders)

    monkeypatch.setattr(local, "merge", spy)
    r = run_local(net, 6, schedule=sched)
    d = r["g:spikes"]
    got = list(zip(d.spike_steps.tolist(), d.spike_ids.tolist(), strict=True))
    assert got == [(1, 0), (2, 1), (2, 2), (5, 0)]  # an input scheduled for t fires at t
    held = [a for p in parts for c in p.chunks for s_i in c.spikes.values() for a in s_i]
    assert held and all(a.dtype.itemsize <= 4 for a in held)
