"""The workloads on worker processes over zenoh, next to the pure barrier floor of the same mesh.

For each worker count the workload runs twice, alternately, ``repeats`` times: once for real and once
with every unit replaced by one that never spikes (``barrier_only``: the same plan, actors, envelopes
and barrier, empty packets only). The floor is what the protocol alone allows on this machine at this
moment, so ``floor_ratio`` = steps/s / floor steps/s is the figure that survives a noisy machine.
Each side keeps its best repeat. Steps per second count the stepping phase only (from the start
barrier to the last step, the slowest worker's), not process start-up; CPU per step is the CPU time of
all worker processes (zenoh's threads included) over that phase, divided by the steps.

``bench_gateway_link`` puts the workload's input source on a worker of its own behind a link of each
one-way delay (delay_link.py): a gateway on a robot, the mesh on a workstation.
"""

from __future__ import annotations

import subprocess
import sys
from contextlib import ExitStack

from ..mapping import CoreLimits
from ..runtime.launcher import MeshInfo, MeshResult, run_processes
from ..runtime.plan import SOURCE_LEAD
from ..transport.zenoh_config import free_ports
from .delay_link import DelayLink
from .run import entry
from .workloads import build


def _best(runs: list[MeshResult]) -> MeshResult:
    return max(runs, key=lambda r: r.steps_per_s)


def _limits(name: str, max_cx: int | None) -> CoreLimits:
    return CoreLimits(max_cx=max_cx or (1024 if name != "B1" else 1000))


def bench_processes(name: str, steps: int | None = None, workers: int = 2, batching: str = "worker",
                    max_cx: int | None = None, repeats: int = 1, env: dict | None = None) -> dict:  # fmt: skip
    net, sched, steps = build(name, steps)
    limits = _limits(name, max_cx)
    kw = dict(workers=workers, schedule=sched, limits=limits, batching=batching, env=env)
    real, floor = [], []
    for _ in range(repeats):
        floor.append(run_processes(net, steps, barrier_only=True, **kw))
        real.append(run_processes(net, steps, **kw))
    r, f = _best(real), _best(floor)
    return (
        entry(name, "processes", r, steps, batching, workers, workers)
        | _traffic(r, steps)
        | {
            "barrier_floor_steps_per_s": round(f.steps_per_s, 1),
            "floor_ratio": round(r.steps_per_s / f.steps_per_s, 3) if f.steps_per_s else None,
            "barrier_floor_cpu_ms_per_step": round(1e3 * f.cpu_s / steps, 4),
            "repeats": {
                "steps_per_s": [round(x.steps_per_s, 1) for x in real],
                "barrier_floor_steps_per_s": [round(x.steps_per_s, 1) for x in floor],
            },
        }
    )


def bench_gateway_link(
    name: str,
    steps: int | None = None,
    workers: int = 1,
    delays_ms: tuple[float, ...] = (0.0,),
    batching: str = "worker",
    max_cx: int | None = None,
    repeats: int = 1,
) -> list[dict]:
    """The workload on ``workers`` worker processes, its input source on one more, which reaches the launcher
    and every worker through a DelayLink of each one-way delay (best of ``repeats`` each). The source leads
    the mesh by SOURCE_LEAD steps, so a run is bounded by the mesh or by SOURCE_LEAD / (2 delay) steps/s."""
    net, sched, steps = build(name, steps)
    out = []
    for d in delays_ms:
        runs = [run_behind_link(net, sched, steps, workers, _limits(name, max_cx), batching, d / 1e3)
                for _ in range(repeats)]  # fmt: skip
        r = _best(runs)
        out.append(entry(name, "processes", r, steps, batching, workers, workers + 1) | _traffic(r, steps) | {
            "gateway_delay_ms": d,
            "source_lead_steps": SOURCE_LEAD,
            "lead_bound_steps_per_s": round(SOURCE_LEAD / (2e-3 * d), 1) if d else None,
            "repeats": {"steps_per_s": [round(x.steps_per_s, 1) for x in runs]},
        })  # fmt: skip
    return out


def _traffic(r: MeshResult, steps: int) -> dict:
    """What a step cost the mesh: CPU, envelopes, zenoh messages (fewer where the gateway bundles), bytes."""
    total = lambda key: sum(w.get(key, 0) for w in r.workers)  # noqa: E731
    return {
        "cpu_ms_per_step": round(1e3 * r.cpu_s / steps, 4),
        "envelopes_per_step": round(total("envelopes_sent") / steps, 2),
        "messages_per_step": round(total("messages_sent") / steps, 2),
        "envelope_bytes_per_step": round(total("bytes_sent") / steps, 1),
    }


def run_behind_link(net, sched, steps: int, workers: int, limits: CoreLimits, batching: str, delay_s: float,
                    back_s: float | None = None, **run) -> MeshResult:  # fmt: skip
    """One run: the launcher spawns the core workers; the source's worker is started here, its every link
    through a DelayLink (it connects to all the others, so all its traffic crosses one). ``back_s`` delays
    what reaches the source's worker, if not by ``delay_s``; ``run`` goes to run_processes."""
    procs: list[subprocess.Popen] = []
    with ExitStack() as links:

        def start(info: MeshInfo) -> None:
            connect = []
            for ep in [info.launcher, *(info.workers[k] for k in sorted(info.workers))]:
                host, port = ep.split("/", 1)[1].rsplit(":", 1)
                connect += ["--connect", links.enter_context(DelayLink((host, int(port)), delay_s, back_s)).endpoint]
            cmd = [sys.executable, "-m", "neuromesh.cli.worker", "--run", info.run_id, "--worker", str(workers),
                   "--listen", f"tcp/127.0.0.1:{free_ports(1)[0]}", *connect]  # fmt: skip
            procs.append(subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))

        try:
            return run_processes(net, steps, workers=workers, schedule=sched, limits=limits, batching=batching,
                                 gateway_worker=True, spawn=list(range(workers)), on_ready=start, **run)  # fmt: skip
        finally:
            for p in procs:
                try:
                    p.wait(30)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
