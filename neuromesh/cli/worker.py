"""Host part of a run in this process: join a run's zenoh mesh as worker K (spawned by `neuromesh run`, or by hand).

Examples:

    # on host B, joining a run whose launcher listens on host A (docs/deploy.md, recipe b)
    neuromesh worker --run demo --worker 1 --listen tcp/10.0.0.2:7448 --connect tcp/10.0.0.1:7447 --gossip

The worker fetches the network and its settings from the launcher (key neuromesh/<run>/job), waits
for every member, steps its cores, reports to the launcher and leaves when told to. Exit status: 0
done, 1 the run failed (the reason is logged), 2 no job (no launcher, or a job this build cannot run).
"""

from __future__ import annotations

import argparse
import faulthandler
import logging
import os
import signal
import sys

from ..transport.zenoh_config import DEFAULT_LEASE_MS
from . import POSITIVE, run_checked

RANGES = {"worker": 0, "lease_ms": 1, "startup_timeout": POSITIVE, "threads": 1}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("--run", required=True, help="the run id (key space neuromesh/<run>/...)")
    parser.add_argument("--worker", required=True, type=int, help="this worker's index (0..N-1)")
    parser.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to listen on, e.g. tcp/10.0.0.2:7448 (repeatable)",
    )
    parser.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint of the launcher or another member, e.g. tcp/10.0.0.1:7447 (repeatable)",
    )
    parser.add_argument(
        "--lease-ms",
        type=int,
        default=DEFAULT_LEASE_MS,
        help=f"zenoh lease: a silent member is declared lost after this (default {DEFAULT_LEASE_MS})",
    )
    parser.add_argument(
        "--gossip",
        action="store_true",
        help="let zenoh gossip find the other members (multi-host runs through one rendezvous)",
    )
    parser.add_argument("--config", default=None, help="zenoh JSON5 config laid under the mesh settings (deploy/)")
    parser.add_argument("--no-shm", action="store_true", help="no zenoh shared memory (imitate separate hosts)")
    parser.add_argument("--trace-dir", default=None, help="write this worker's trace file here (default: the job's)")
    parser.add_argument("--startup-timeout", type=float, default=60.0,
                        help="seconds to reach the launcher and get the job (default 60)")  # fmt: skip
    parser.add_argument("--threads", type=int, default=1,
                        help="threads stepping its cores (default 1; more on a host with spare cores)")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Entry point of spawned workers: imports only what a worker needs (the ``neuromesh`` dispatcher
    imports every command module, which costs seconds when four workers start on two cores)."""
    parser = argparse.ArgumentParser(prog="neuromesh worker", description=__doc__)
    add_arguments(parser)
    return run_checked(parser.parse_args(argv), sys.modules[__name__], "neuromesh worker")


def run(args: argparse.Namespace) -> int:
    """Runs the worker, then leaves the process with ``os._exit``: the worker has reported and closed
    its session (within a bound, transport/session.py), and nothing may keep it alive after that."""
    from ..runtime.worker import WorkerOptions, run_worker
    from ..transport.zenoh_config import read_config

    if args.config is not None:
        try:
            read_config(args.config)
        except ValueError as e:
            print(f"neuromesh worker: {e}", file=sys.stderr)
            return 2

    logging.basicConfig(level=logging.INFO, format=f"%(asctime)s worker {args.worker} %(levelname)s %(message)s")
    # SIGUSR1 writes every thread's stack to stderr (the worker's log): the launcher asks a worker that is
    # late to join for it, so the failure says where it was stuck
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    code = run_worker(
        WorkerOptions(
            run=args.run,
            worker=args.worker,
            listen=args.listen,
            connect=args.connect,
            lease_ms=args.lease_ms,
            gossip=args.gossip,
            config=args.config,
            shm=not args.no_shm,
            startup_timeout_s=args.startup_timeout,
            trace_dir=args.trace_dir,
            threads=args.threads,
        )
    )
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    sys.exit(main())
