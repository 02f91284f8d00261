"""Run a network file on N worker processes over a zenoh mesh (loopback by default) and write the run directory.

Examples:

    neuromesh run net.nmnet --workers 4 --steps 10000 --out runs/r1
    neuromesh run net.nmnet --workers 2 --steps 1000 --out runs/r2 --placement placement.json --batching core
    neuromesh run net.nmnet --workers 4 --steps 0 --out runs/r3 --dry-run        # resource report only
    # across hosts (docs/deploy.md): spawn worker 0 here, wait for worker 1 from another host
    neuromesh run net.nmnet --workers 2 --spawn 0 --host 10.0.0.1 --listen tcp/10.0.0.1:7447 --gossip \\
        --run-id demo --steps 1000 --out runs/r4

Input spikes come from --schedule FILE.npz (arrays "<group>.steps" and "<group>.ids" per input group).
The run directory gets the resource report (report.txt, report.json), the placement
(placement.json), the trace (manifest.json, network.nmnet, one worker-K.nmtrace per worker: read it
with `neuromesh trace` or neuromesh.trace.open) and mesh.json (endpoints, per-worker statistics,
errors). Exit status 0 when every worker finished every step, 1 when the run failed (the message
names the worker, its cores and the last completed step), 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import numpy as np

from ..jsonfile import write_json
from ..transport.zenoh_config import DEFAULT_LEASE_MS
from . import POSITIVE
from .progress import Progress

RANGES = {"workers": 1, "steps": 0, "max_cx": 1, "lease_ms": 1, "step_timeout": POSITIVE, "startup_timeout": POSITIVE,
          "ready_timeout": POSITIVE, "threads": 1}  # fmt: skip


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("netfile", type=Path, help="a network file (neuromesh.netfile.save)")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--steps", type=int, required=True)
    parser.add_argument("--quiet", action="store_true", help="no progress line")
    parser.add_argument("--out", type=Path, required=True, help="the run directory (created; must not hold a run)")
    parser.add_argument(
        "--placement",
        type=Path,
        default=None,
        help='JSON {"workers": [[cores of worker 0], ...]} (default: balanced automatically)',
    )
    parser.add_argument(
        "--batching",
        choices=["worker", "core"],
        default="worker",
        help="one actor per worker (default) or one per core",
    )
    parser.add_argument("--max-cx", type=int, default=None, help="compartments per core (default 1024)")
    parser.add_argument("--schedule", type=Path, default=None, help="input spikes (.npz, see above)")
    parser.add_argument("--lease-ms", type=int, default=DEFAULT_LEASE_MS, help="zenoh lease (failure detection)")
    parser.add_argument("--run-id", default=None, help="the run id (default: time-stamped and random)")
    parser.add_argument("--host", default="127.0.0.1", help="address the spawned workers listen on")
    parser.add_argument("--protocol", default="tcp", choices=["tcp", "tls"], help="link protocol of the endpoints")
    parser.add_argument("--listen", default=None, help="the launcher's endpoint (default: a free port on --host)")
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT", help="extra peers to connect to")
    parser.add_argument("--spawn", default=None, help="comma-separated workers to start here (default: all)")
    parser.add_argument("--gossip", action="store_true", help="zenoh gossip on (workers joining from other hosts)")
    parser.add_argument("--config", default=None, help="zenoh JSON5 config for every session (deploy/secure/)")
    parser.add_argument("--no-shm", action="store_true", help="no zenoh shared memory")
    parser.add_argument("--tap", action="store_true", help="publish a live tap (neuromesh trace tap)")
    parser.add_argument("--threads", type=int, default=1,
                        help="threads per spawned worker (default 1: the workers share this host's cores)")  # fmt: skip
    parser.add_argument("--step-timeout", type=float, default=30.0, help="abort when no step completes for this long")
    parser.add_argument("--startup-timeout", type=float, default=60.0,
                        help="abort when a worker has not got the job after this long (default 60 s)")  # fmt: skip
    parser.add_argument("--ready-timeout", type=float, default=600.0,
                        help="then abort when it has not built its cores after this many more (default 600: the "
                             "first run after an install compiles the kernels)")  # fmt: skip
    parser.add_argument("--dry-run", action="store_true", help="write the report and placement, run nothing")


def load_schedule(path: Path, net):
    from ..inputs import SpikeSchedule

    sched = SpikeSchedule()
    try:
        z = np.load(path)
    except (OSError, ValueError) as e:  # numpy's word for a file that is not .npy/.npz speaks of pickles
        why = e.strerror if isinstance(e, OSError) and e.strerror else "not a .npz archive"
        raise ValueError(f"{path}: cannot read the schedule ({why})") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise ValueError(f"{path}: a schedule is a .npz archive of '<group>.steps' and '<group>.ids' arrays")
    with z:
        for g in sorted({k.rsplit(".", 1)[0] for k in z.files}):
            if f"{g}.steps" not in z.files or f"{g}.ids" not in z.files:
                raise ValueError(f"{path}: group {g!r} needs both '{g}.steps' and '{g}.ids'")
            try:
                sched.add(net, g, z[f"{g}.steps"], z[f"{g}.ids"])
            except ValueError as e:
                raise ValueError(f"{path}: {e}") from None
    return sched


def run(args: argparse.Namespace) -> int:
    from .. import netfile
    from ..mapping import CoreLimits, map_network
    from ..placement import auto_placement, load_placement, save_placement
    from ..report import format_report, resource_report
    from ..runtime.launcher import Launcher, MeshError
    from ..trace.run import check_new_run_dir

    logging.basicConfig(level=logging.INFO, format="%(asctime)s launcher %(levelname)s %(message)s")
    try:
        net = netfile.load(args.netfile)
        limits = CoreLimits(max_cx=args.max_cx) if args.max_cx else CoreLimits()
        sched = load_schedule(args.schedule, net) if args.schedule else None
        from ..flat import flatten

        mapping = map_network(flatten(net), limits)
        if args.placement is not None:
            placement = load_placement(args.placement, mapping)
            if placement.max() + 1 != args.workers:
                raise ValueError(f"{args.placement} places {placement.max() + 1} workers, --workers is {args.workers}")
        else:
            placement = auto_placement(mapping, args.workers)
        if args.spawn is not None and not all(x.strip().isdecimal() for x in args.spawn.split(",") if x):
            raise ValueError(f"--spawn must list worker numbers separated by commas, got {args.spawn!r}")
        spawn = None if args.spawn is None else [int(x) for x in args.spawn.split(",") if x]
        # the launcher checks its config, host, spawn list and the run directory: before the reports below
        # are written, which would overwrite an earlier run's (a dry run checks the directory alone)
        progress = Progress(args.steps, enabled=not args.quiet)
        launcher = None if args.dry_run else Launcher(
            net, args.steps, workers=args.workers, schedule=sched, placement=placement, batching=args.batching,
            limits=limits, out_dir=args.out, run_id=args.run_id, lease_ms=args.lease_ms, host=args.host,
            protocol=args.protocol, listen=args.listen, connect=tuple(args.connect), spawn=spawn, gossip=args.gossip,
            config=args.config, shm=not args.no_shm, tap=args.tap, step_timeout_s=args.step_timeout,
            startup_timeout_s=args.startup_timeout, ready_timeout_s=args.ready_timeout,
            threads=args.threads, on_step=progress,
            on_ready=lambda info: print(f"run {info.run_id}: launcher on {info.launcher}, workers "
                                        f"{info.workers} (pids {info.pids})", file=sys.stderr, flush=True),
        )  # fmt: skip
        if launcher is None:
            check_new_run_dir(args.out)
        args.out.mkdir(parents=True, exist_ok=True)
        rep = resource_report(net, mapping, placement)
        write_json(args.out / "report.json", rep, indent=1)
        (args.out / "report.txt").write_text(format_report(rep) + "\n")
        save_placement(args.out / "placement.json", placement)
        print(format_report(rep), file=sys.stderr)
        if launcher is None:
            return 0
    except (ValueError, OSError) as e:
        print(f"neuromesh run: {e}", file=sys.stderr)
        return 2
    try:
        r = launcher.run()
    except MeshError as e:
        progress.done()
        print(f"neuromesh run: {e}", file=sys.stderr)
        for err in e.result.errors[1:]:
            print(f"  also: {err}", file=sys.stderr)
        return 1
    progress.done()
    cpu_ms = 1000 * r.cpu_s / max(1, r.steps)
    print(f"run {r.run_id}: {r.steps} steps in {r.wall_s:.2f} s ({r.steps_per_s:.0f} steps/s, {cpu_ms:.3f} ms CPU per "
          f"step over {len(r.workers)} workers); trace in {args.out}", file=sys.stderr)  # fmt: skip
    return 0
