"""Helpers of the mesh tests: processes left behind, a network that never goes quiet."""

from __future__ import annotations

import os
import time
from pathlib import Path

from neuromesh.mapping import CoreLimits
from neuromesh.model.compartment import Compartment
from neuromesh.network import Network


def processes_of(run_id: str) -> list[int]:
    """Pids of live processes whose command line names ``run_id`` (the workers of that run)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().split(b"\0")
            state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if run_id.encode() in cmd and state != "Z":
            out.append(int(d.name))
    return out


def chain_net() -> Network:
    """Three biased groups in a chain, every neuron spiking regularly, one group per core."""
    net = Network(name="chain", seed=5)
    for k in range(3):
        net.group(f"g{k}", 4, Compartment(du=1024, dv=512, vth=20, bias=30 + 5 * k, bias_exp=6))
    net.connect("g0", "g1", w=40, kind="one_to_one")
    net.connect("g1", "g2", w=-20, kind="one_to_one", sign_mode="inh")
    net.connect("g2", "g0", w=10, kind="dense")
    for k in range(3):
        net.probe(f"g{k}")
    return net


CHAIN_LIMITS = CoreLimits(max_cx=4)  # 3 cores: one per group


def seed4_source(mapping):
    """An input source built inside the worker from an import path (``source="tests.meshutil:seed4_source"``):
    the input schedule of ``random_network(4)``, as the sensor gateway would be plugged in."""
    from neuromesh.runtime.source import ScheduleSource
    from tests.netgen import random_network

    net, sched, steps = random_network(4)
    return ScheduleSource(mapping, net.n_gids, sched.gids_by_step(net, steps + 1))


PACED_STEPS = 400


def paced_b1_source(mapping):
    """B1's input schedule (``build("B1", PACED_STEPS)``), each step given no sooner than a millisecond
    after the one before it, from the first: a source paced by the clock, as a live gateway is."""
    import time

    from neuromesh.bench.workloads import build
    from neuromesh.runtime.source import ScheduleSource

    class Paced(ScheduleSource):
        paced = True
        start: float | None = None

        def spikes_for(self, t: int):
            now = time.monotonic()
            self.start = now if self.start is None else self.start
            if (due := self.start + t * 1e-3) > now:
                time.sleep(due - now)
            return super().spikes_for(t)

    net, sched, _ = build("B1", PACED_STEPS)
    return Paced(mapping, net.n_gids, sched.gids_by_step(net, PACED_STEPS + 1))


def slow_seed4_source(mapping):
    """seed4_source after ``NEUROMESH_TEST_BUILD_S`` seconds of sleep: a worker slow to build its actors,
    as the first one after an install is while it compiles the kernels."""
    time.sleep(float(os.environ["NEUROMESH_TEST_BUILD_S"]))
    return seed4_source(mapping)
