"""Measure the engine on the benchmark workloads (B1 SLAM-sized, B2 large, B3 tiny) and write JSON.

Examples:

    neuromesh bench --json runs/bench.json                      # B1, B2, B3 at full length
    neuromesh bench --workload B1 --steps 20000 --json b1.json
    neuromesh bench --workload B1 --batching core --json b1_core.json
    neuromesh bench --workload B1 --trace --json b1_trace.json  # + recording overhead (spike probes, files)
    neuromesh bench --workload B1 --steps 20000 --workers 1,2,4 --json b1_mesh.json   # worker processes
    neuromesh bench --workload B1 --steps 20000 --threads 1,2 --json b1_threads.json  # one process, 1 and 2 threads
    neuromesh bench --workload B1 --workers 2 --gateway-delay-ms 0,5,20 --json link.json  # source across a slow link

Output: {"workloads": [{"name", "workers", "cores", "steps", "steps_per_s", "syn_events_per_s",
"peak_rss_mb", "bytes_per_synapse", "numpy_ref": {"steps_per_s", "syn_events_per_s", "spikes", "syn_events"},
"vs_numpy_ref", ...}, ...], "machine": {...}}, with --trace also "trace_overhead":
[{"name", "plain_steps_per_s", "traced_steps_per_s", "slowdown_pct", "cpu_slowdown_pct", ...}]. Figures
are measured, never asserted: compare ratios from one run, the machine is noisy. With --workers the
workloads run on that many worker processes over zenoh (neuromesh/bench/mesh.py); each entry adds
"barrier_floor_steps_per_s" (the same mesh with empty packets only, measured in the same run),
"floor_ratio", "cpu_ms_per_step", "envelopes_per_step" and "messages_per_step" (zenoh messages: fewer
where the gateway's worker bundles its envelopes). In one process, "numpy_ref" is the plain numpy
loop of peers.md (neuromesh/bench/numpy_ref.py) on the same workload, run right after the engine: the
targets are quoted against it, and the VM's speed drifts too much for a figure from another hour.
Its spikes and synaptic events equal the engine's (same network, same input); --no-baseline skips it.
With --gateway-delay-ms the input source runs on one more worker process whose every link crosses a
loopback proxy with that one-way delay (neuromesh/bench/delay_link.py); each entry adds "gateway_delay_ms",
"source_lead_steps" and "lead_bound_steps_per_s", the most a link of that delay allows.
In one process each entry says its "threads": how many parts of a batch may step at once (default
numba's thread count; --threads lists several, measured one after the other, the numpy loop once).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
from pathlib import Path

from ..bench.run import bench_local, bench_trace_overhead
from ..bench.workloads import WORKLOADS
from ..jsonfile import write_json
from . import counts

RANGES = {"steps": 1, "max_cx": 1, "repeats": 1}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("--json", required=True, type=Path, help="where to write the results")
    parser.add_argument("--workload", choices=[*WORKLOADS, "all"], default="all")
    parser.add_argument("--steps", type=int, default=None, help="override the workload's step count")
    parser.add_argument("--batching", choices=["worker", "core"], default="worker",
                        help="one actor per worker (default) or one actor per core")  # fmt: skip
    parser.add_argument("--max-cx", type=int, default=None, help="compartments per core (default 1000 for B1)")
    parser.add_argument("--threads", default=None, metavar="N[,N...]", type=counts,
                        help="in one process: threads per batch (default numba's thread count)")  # fmt: skip
    parser.add_argument("--workers", default=None, metavar="N[,N...]", type=counts,
                        help="worker processes over zenoh, e.g. 1,2,4 (each with its barrier floor)")  # fmt: skip
    parser.add_argument("--gateway-delay-ms", default=None, metavar="D[,D...]", type=delays,
                        help="with --workers N: the input source on a worker of its own, behind links of these "
                             "one-way delays (ms)")  # fmt: skip
    parser.add_argument("--repeats", type=int, default=1, help="with --workers: runs per figure, best kept")
    parser.add_argument("--no-baseline", action="store_true", help="skip the plain numpy loop run beside the engine")
    parser.add_argument("--trace", action="store_true",
                        help="also measure the recording overhead (spike probes on every group, to files)")  # fmt: skip


def delays(text: str) -> list[float]:
    """``--gateway-delay-ms``: comma-separated finite delays >= 0 (argparse type)."""
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        values = []
    if not values or not all(0 <= v < 10_000 for v in values):
        raise argparse.ArgumentTypeError(f"expected delays in ms (0 to 10000) separated by commas, got {text!r}")
    return values


def run(args: argparse.Namespace) -> int:
    names = list(WORKLOADS) if args.workload == "all" else [args.workload]
    results = []
    if args.gateway_delay_ms is not None:
        return _run_link(args, names)
    if args.workers:
        return _run_processes(args, names)
    for name in names:
        ref = None
        for threads in args.threads or [None]:
            print(f"bench {name} ...", file=sys.stderr, flush=True)
            r = bench_local(name, args.steps, args.batching, args.max_cx, baseline=not args.no_baseline and ref is None,
                            threads=threads)  # fmt: skip
            ref = r.get("numpy_ref", ref)
            if ref is not None and "numpy_ref" not in r:  # the numpy loop ran once, beside the first entry
                r["vs_numpy_ref"] = round(r["steps_per_s"] / ref["steps_per_s"], 3)
            print(f"  {r['steps_per_s']:.0f} steps/s, {r['syn_events_per_s']:.3g} syn events/s, {r['cores']} cores, "
                  f"{r['threads']} threads", file=sys.stderr)  # fmt: skip
            if "numpy_ref" in r:
                same = (ref["spikes"], ref["syn_events"]) == (r["spikes"], r["syn_events"])
                why = ("same spikes and events" if same else "different spikes and events: the numpy loop keeps int32 "
                       "state without Loihi's 24-bit wrap and saturation, so it parts from the engine once the state "
                       "outgrows them, as B2's does (neuromesh/bench/numpy_ref.py)")  # fmt: skip
                print(f"  numpy loop: {ref['steps_per_s']:.0f} steps/s, {ref['syn_events_per_s']:.3g} syn events/s "
                      f"(engine {r['vs_numpy_ref']:.2f}x; {why})", file=sys.stderr)  # fmt: skip
            results.append(r)
    doc = {"workloads": results}
    if args.trace:
        doc["trace_overhead"] = []
        for name in names:
            print(f"trace overhead {name} ...", file=sys.stderr, flush=True)
            o = bench_trace_overhead(name, args.steps, max_cx=args.max_cx)
            print(f"  {o['plain_steps_per_s']:.0f} -> {o['traced_steps_per_s']:.0f} steps/s traced "
                  f"({o['slowdown_pct']:+.1f} % wall, {o['cpu_slowdown_pct']:+.1f} % CPU)",
                  file=sys.stderr)  # fmt: skip
            doc["trace_overhead"].append(o)
    return _write(args.json, doc)


def _run_link(args: argparse.Namespace, names: list[str]) -> int:
    from ..bench.mesh import bench_gateway_link

    if not args.workers or len(args.workers) != 1:
        print("neuromesh bench: --gateway-delay-ms needs --workers N (one count: the cores' workers)", file=sys.stderr)
        return 2
    (n,) = args.workers
    results = []
    for name in names:
        print(f"bench {name} on {n} workers, the source on one more behind delayed links ...", file=sys.stderr,
              flush=True)  # fmt: skip
        try:
            entries = bench_gateway_link(name, args.steps, n, args.gateway_delay_ms, args.batching, args.max_cx,
                                         args.repeats)  # fmt: skip
        except ValueError as e:
            print(f"neuromesh bench: {name} on {n} workers: {e}", file=sys.stderr)
            return 2
        for r in entries:
            bound = r["lead_bound_steps_per_s"]
            print(f"  {r['gateway_delay_ms']:g} ms one way: {r['steps_per_s']:.0f} steps/s"
                  + ("" if bound is None else f" (a {r['source_lead_steps']}-step lead allows {bound:.0f})"),
                  file=sys.stderr)  # fmt: skip
        results += entries
    return _write(args.json, {"workloads": results})


def _run_processes(args: argparse.Namespace, names: list[str]) -> int:
    from ..bench.mesh import bench_processes

    results = []
    for name in names:
        for n in args.workers:
            print(f"bench {name} on {n} worker processes ...", file=sys.stderr, flush=True)
            try:
                r = bench_processes(name, args.steps, n, args.batching, args.max_cx, args.repeats)
            except ValueError as e:  # e.g. more workers than the workload has cores
                print(f"neuromesh bench: {name} on {n} workers: {e}", file=sys.stderr)
                return 2
            floor = r["barrier_floor_steps_per_s"]
            print(f"  {r['steps_per_s']:.0f} steps/s (barrier floor {floor:.0f}, ratio {r['floor_ratio']}), "
                  f"{r['cpu_ms_per_step']:.3f} ms CPU per step", file=sys.stderr)  # fmt: skip
            results.append(r)
    return _write(args.json, {"workloads": results})


def _write(path: Path, doc: dict) -> int:
    doc["machine"] = {"python": platform.python_version(), "cpus": os.cpu_count(), "platform": platform.platform()}
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json(path, doc)
    return 0
