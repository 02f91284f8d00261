"""The yardstick: peers.md's plain numpy loop, run on the same workload in the same bench run.

The targets of the engine issue are quoted against "plain numpy on this machine" (peers.md §1: an
event-driven integer loop, int32 state, ~25 numpy calls a step). This VM's speed drifts by 2x from
hour to hour, so a figure from the notes cannot be compared with one measured today; this loop can.
It knows only what the benchmark workloads use: point CUBA neurons of one prototype, no bias, no
refractoriness, synaptic delay 0 (one step), input spikes acting at their own step. Like the peers'
loop it has no 24-bit wrap of u and no saturation of v, and by default keeps state in int32, so its
spikes equal the engine's only while |u| < 2^23 and |v| * (4096 - dv) < 2^31. They do on B1 and B3
(tests/test_bench.py). Our B2 runs away (docs/engine.md): from step 254 some v * 3891 passes -2^31,
and from step 343 the int32 loop's spikes differ (by one neuron at first); with int64 state it
matches the engine for all 1000 steps.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..arrays import unique
from ..flat import P, flatten
from ..inputs import SpikeSchedule
from ..network import Network


@dataclass
class RefResult:
    steps: int
    wall_s: float
    spikes: list[np.ndarray]  # per step 1..steps: the gids that fired (sorted)
    syn_events: int

    @property
    def steps_per_s(self) -> float:
        return self.steps / self.wall_s if self.wall_s else float("nan")


def _prototype(flat, gids: np.ndarray) -> tuple[int, int, int]:
    """(du, dv, vth << 6) shared by every non-input compartment; anything else is outside this loop."""
    prm = flat.params[:, gids]
    for row, want in (("bias", 0), ("refract", 1), ("child_a", -1), ("noise_target", 0)):
        if (prm[P[row]] != want).any():
            raise ValueError(f"numpy reference: every neuron needs {row} = {want}")
    du, dv, vth = (unique(prm[P[k]]) for k in ("du", "dv", "vth"))
    if len(du) != 1 or len(dv) != 1 or len(vth) != 1:
        raise ValueError("numpy reference: every neuron must share du, dv and vth")
    return int(du[0]), int(dv[0]), int(vth[0])


def run_numpy(net: Network, schedule: SpikeSchedule, steps: int, dtype=np.int32) -> RefResult:
    """``dtype`` int32 is the peers' fastest variant; int64 cannot overflow in u * (4096 - du)."""
    flat = flatten(net)
    if flat.n_syn and flat.delay.max() != 0:
        raise ValueError("numpy reference: every synapse needs delay 0")
    neurons = np.nonzero(~flat.is_input)[0]
    du, dv, vth = _prototype(flat, neurons)
    n = flat.n
    order = np.argsort(flat.pre, kind="stable")  # CSR by presynaptic gid
    post = flat.post[order].astype(np.int32)
    w = flat.w_act[order].astype(np.float64)  # bincount's weights are float64; sums stay exact
    ptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(flat.pre, minlength=n), out=ptr[1:])
    inputs = schedule.gids_by_step(net, steps)
    fu, fv = dtype(4096 - du), dtype(4096 - dv)
    sign = np.iinfo(dtype).bits - 1
    u = np.zeros(n, dtype)
    v = np.zeros(n, dtype)
    tmp = np.empty(n, dtype)
    fired = np.zeros(0, np.int64)
    spikes: list[np.ndarray] = []
    events = 0

    def decay(x: np.ndarray, f) -> None:  # x <- trunc(x * f / 4096), in place
        np.multiply(x, f, out=x)
        np.right_shift(x, sign, out=tmp)
        np.bitwise_and(tmp, 4095, out=tmp)
        np.add(x, tmp, out=x)
        np.right_shift(x, 12, out=x)

    t0 = time.perf_counter()
    for t in range(1, steps + 1):
        src = np.concatenate([fired, inputs[t]])
        lens = ptr[src + 1] - ptr[src]
        total = int(lens.sum())
        decay(u, fu)
        if total:
            starts = np.repeat(ptr[src] - np.cumsum(lens) + lens, lens)
            idx = starts + np.arange(total)
            u += np.bincount(post[idx], weights=w[idx], minlength=n).astype(dtype)
            events += total
        decay(v, fv)
        v += u
        spk = v > vth
        v[spk] = 0
        fired = np.flatnonzero(spk)
        spikes.append(fired)
    return RefResult(steps, time.perf_counter() - t0, spikes, events)
