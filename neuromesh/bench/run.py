"""Running the benchmark workloads and reporting what they cost.

Every figure comes from the run itself: steps per second and synaptic events per second over the
timed steps only (network construction and the first, compiling step are excluded and reported
apart), peak resident memory of this process, and the bytes the engine holds per synapse.
"""

from __future__ import annotations

import resource
import time

import numpy as np
from numba import get_num_threads

from ..mapping import CoreLimits
from ..runtime.local import run_local
from ..trace.probes import TraceOptions
from .numpy_ref import run_numpy
from .workloads import WORKLOADS, build


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def entry(name: str, mode: str, r, steps: int, batching: str, workers: int, processes: int, threads: int = 1) -> dict:
    """The fields every workload entry of the bench JSON has, from one run's result."""
    syn_events = int(r.counters[:, 1].sum())
    return {
        "name": name,
        "mode": mode,
        "batching": batching,
        "workers": workers,
        "processes": processes,
        "threads": threads,
        "cores": r.mapping.n_cores,
        "actors": r.plan.n_actors,
        "compartments": WORKLOADS[name].n,
        "synapses": WORKLOADS[name].n_syn,
        "steps": steps,
        "wall_s": round(r.wall_s, 4),
        "steps_per_s": round(r.steps_per_s, 1),
        "syn_events_per_s": round(syn_events / r.wall_s, 1) if r.wall_s else None,
        "spikes": int(r.counters[:, 0].sum()),
        "syn_events": syn_events,
        "bytes_per_synapse": round(r.synapse_bytes / max(1, WORKLOADS[name].n_syn), 2),
    }


def bench_local(name: str, steps: int | None = None, batching: str = "worker", max_cx: int | None = None,
                workers: int = 1, baseline: bool = True, threads: int | None = None) -> dict:  # fmt: skip
    """One workload through the in-process actor mesh. ``workers`` > 1 splits the cores into that
    many in-process groups (one actor each under ``batching="worker"``); ``threads``: each batch's parts
    that step at once (default numba's thread count). With ``baseline`` the plain numpy loop
    (numpy_ref.py) runs the same workload right after, so the two speeds are comparable."""
    t0 = time.perf_counter()
    net, sched, steps = build(name, steps)
    build_s = time.perf_counter() - t0
    limits = CoreLimits(max_cx=max_cx or (1024 if name != "B1" else 1000))
    warm = run_local(net, 2, schedule=sched, limits=limits, batching=batching)  # compile / load the kernels
    n_cores = warm.mapping.n_cores
    worker_of_core = [min(workers - 1, c * workers // n_cores) for c in range(n_cores)]
    threads = get_num_threads() if threads is None else threads
    r = run_local(net, steps, schedule=sched, limits=limits, batching=batching, worker_of_core=worker_of_core,
                  threads=threads)  # fmt: skip
    out = entry(name, "local", r, steps, batching, workers, 1, threads) | {
        "build_s": round(build_s, 4),
        "peak_rss_mb": round(peak_rss_mb(), 1),
    }
    if baseline:
        ref = run_numpy(net, sched, steps)
        out["numpy_ref"] = {
            "steps_per_s": round(ref.steps_per_s, 1),
            "syn_events_per_s": round(ref.syn_events / ref.wall_s, 1) if ref.wall_s else None,
            "spikes": int(sum(len(s) for s in ref.spikes)),
            "syn_events": ref.syn_events,
        }
        out["vs_numpy_ref"] = round(out["steps_per_s"] / out["numpy_ref"]["steps_per_s"], 3)
    return out


def bench_trace_overhead(name: str = "B1", steps: int | None = None, repeats: int = 5, max_cx: int | None = None,
                         trace_dir: str | None = None) -> dict:  # fmt: skip
    """Recording cost: the workload without probes against the same workload with a spike probe on every
    group, traced to files (counters every 100 steps too). Runs alternate (plain, traced, plain, ...) so
    drifting load on a shared machine hits both sides alike. Two figures: the wall-time slowdown of the
    best run of each side, and the CPU-time slowdown of the best segment (1/20 of the run, at least four
    chunk writes) of each side, which bursts of other load on the machine disturb far less."""
    import shutil
    import tempfile
    from pathlib import Path

    net, sched, steps = build(name, steps)
    traced, _, _ = build(name, steps)
    for g in traced.groups:
        traced.probe(g)
    limits = CoreLimits(max_cx=max_cx or (1024 if name != "B1" else 1000))
    run_local(net, 2, schedule=sched, limits=limits)  # compile / load the kernels
    seg = min(steps, max(4 * TraceOptions().flush_steps, steps // 20))  # a segment spans several chunk writes
    root = Path(tempfile.mkdtemp(prefix="nm-trace-bench-", dir=trace_dir))
    wall: dict[str, list[float]] = {"plain": [], "traced": []}
    cpu_seg: dict[str, list[float]] = {"plain": [], "traced": []}
    trace_bytes = spikes = 0
    try:
        for k in range(repeats):
            for side in ("plain", "traced"):
                marks: list[tuple[int, float]] = []

                def mark(t: int, marks=marks) -> None:  # hooks may see only some steps (a fused actor's blocks)
                    if t >= (len(marks) + 1) * seg:
                        marks.append((t, time.process_time()))

                run_dir = root / f"run{k}"
                kw = {"trace_dir": run_dir} if side == "traced" else {}
                r = run_local(traced if side == "traced" else net, steps, schedule=sched, limits=limits,
                              on_step=mark, **kw)  # fmt: skip
                wall[side].append(r.wall_s)
                m = np.array(marks)
                if len(m) > 1:
                    cpu_seg[side] += (np.diff(m[:, 1]) / np.diff(m[:, 0])).tolist()  # CPU seconds per step
            trace_bytes = sum(f.stat().st_size for f in run_dir.iterdir())
            spikes = sum(len(d.spike_steps) for d in r.probes.values())
            shutil.rmtree(run_dir)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    best = {side: min(v) for side, v in wall.items()}
    best_seg = {side: min(v, default=float("nan")) for side, v in cpu_seg.items()}
    return {
        "name": name,
        "steps": steps,
        "probes": f"spikes of every group ({', '.join(traced.groups)}), traced to files, counters every 100 steps",
        "plain_steps_per_s": round(steps / best["plain"], 1),
        "traced_steps_per_s": round(steps / best["traced"], 1),
        "slowdown_pct": round(100.0 * (best["traced"] / best["plain"] - 1.0), 1),
        "cpu_us_per_step": {side: round(v * 1e6, 2) for side, v in best_seg.items()},
        "cpu_slowdown_pct": round(100.0 * (best_seg["traced"] / best_seg["plain"] - 1.0), 1),
        "repeats": repeats,
        "spikes_recorded": spikes,
        "trace_bytes": trace_bytes,
    }
