"""Evaluate the spiking 1-D SLAM network against GMapping-1D and reference filters (the paper's comparison).

Examples:

    neuromesh report --out runs/report                       # 5 seeds x environments 1-4 x 120 s + the maze
    neuromesh report --out runs/quick --seeds 1 --envs 2 --duration 20 --no-maze

Runs the SNN (with and without visual correction), odometry, the histogram filter, the known-map filter
and GMapping-1D on every environment and seed, in parallel worker processes, and writes to DIR:
report.md (tables and figures), results.json (every number in the tables), heading_env<E>.png (Fig. 4),
maps.png (Fig. 3), bayes.png (Fig. 6), energy.png (Fig. 7) and maze.png (Fig. 5). The SNN's energy is the
Loihi core-only estimate of neuromesh.energy (a lower bound); the baselines' is measured with RAPL where
the machine exposes it, else CPU time x a per-core power figure (the report says which).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import POSITIVE


def _envs(text: str) -> tuple[str, ...]:
    envs = tuple(e.strip() for e in text.split(",") if e.strip())
    if not envs:
        raise argparse.ArgumentTypeError("give at least one environment, e.g. 1,2,3,4")
    return envs


RANGES = {"seeds": 1, "duration": POSITIVE, "jobs": 0, "maze_duration": POSITIVE, "watts_per_core": POSITIVE}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--seeds", type=int, default=5, help="seeds per environment, 0..N-1 (default 5)")
    parser.add_argument("--envs", type=_envs, default=("1", "2", "3", "4"),
                        help="comma-separated environments: 1-4 or .json files (default 1,2,3,4)")  # fmt: skip
    parser.add_argument("--duration", type=float, default=120.0, help="robot seconds per run (default 120)")
    parser.add_argument("--jobs", type=int, default=0, help="worker processes (default: one per CPU)")
    parser.add_argument("--no-maze", action="store_true", help="skip the double-T maze run (Fig. 5)")
    parser.add_argument("--maze-duration", type=float, default=None,
                        help="robot seconds of the maze run (default: one turn at each of its 15 places)")  # fmt: skip
    parser.add_argument(
        "--watts-per-core",
        type=float,
        default=None,
        help="CPU power per busy core when RAPL is unavailable (default 11.75: i7-4850HQ TDP/4)",
    )
    parser.add_argument("--no-rapl", action="store_true", help="do not read RAPL even where it is exposed")
    parser.add_argument("--methods", type=_envs, default=None,
                        help="comma-separated subset of snn,snn_novis,odometry,histogram,known_map,gmapping "
                             "(default: all)")  # fmt: skip


def run(args: argparse.Namespace) -> int:
    from nets.slam.report import ReportConfig, run_report
    from nets.slam.world.envfile import InvalidEnvironment

    try:
        cfg = ReportConfig(out=args.out, seeds=args.seeds, envs=args.envs, duration=args.duration, jobs=args.jobs,
                           maze=not args.no_maze, maze_duration=args.maze_duration,
                           watts_per_core=args.watts_per_core, use_rapl=not args.no_rapl,
                           **({} if args.methods is None else {"methods": args.methods}))  # fmt: skip
    except (InvalidEnvironment, OSError, ValueError) as e:
        print(f"neuromesh report: {e}", file=sys.stderr)
        return 2
    run_report(cfg)
    return 0
