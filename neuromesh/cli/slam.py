"""Run the spiking 1-D SLAM network of Tang et al. (IROS 2019) in a simulated world, score and plot it.

Examples:

    neuromesh slam --env 2 --seed 0 --duration 30 --out runs/slam
    neuromesh slam --env 4 --duration 120 --out runs/env4 --trace
    neuromesh slam --env my_room.json --no-visual --out runs/odometry_only
    neuromesh slam --bag robot.bag --odom-topic /odom --scan-topic /scan --out runs/robot   # a recorded run
    neuromesh slam --env 3 --workers 2 --gateway-process --realtime --out runs/split  # 3 processes, 1 kHz

Writes to DIR: metrics.json (heading error mean/std/final, BI vs the optimal Gaussian product, map IoU,
steps, wall time, resources), heading.png, map.png, bayes.png, raster.png, and with --trace the spike
trace of every group (read it with neuromesh.trace.open(DIR) or `neuromesh trace info DIR`).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from pathlib import Path

from nets.slam.world.profiles import NAMES as PROFILES

from ..jsonfile import write_json
from ..runtime.actor import EarlyStop
from . import NONZERO, POSITIVE, check_out_dir
from .interrupt import ctrl_c_stops
from .progress import Progress, lag_line

RANGES = {
    "seed": 0,
    "duration": POSITIVE,
    "workers": 1,
    "threads": 1,
    "omega": NONZERO,
    "block_ms": POSITIVE,
    "turns_per_place": POSITIVE,
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("--env", default=None,
                        help="1, 2, 3, 4, maze, or an environment .json (default 2; with --bag: the world the bag "
                             "was recorded in, if known, to score the map)")  # fmt: skip
    parser.add_argument("--seed", type=int, default=0, help="simulator noise seed (default 0)")
    parser.add_argument("--duration", type=float, default=None,
                        help="seconds of robot time (default 120; with --bag: its first seconds, default all of "
                             "it)")  # fmt: skip
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--profile", choices=PROFILES, default="constant",
                        help="simulated rotation speed profile (pauses: stops and reversals; "
                             "nets/slam/world/profiles.py)")  # fmt: skip
    parser.add_argument("--omega", type=float, default=None,
                        help="simulated nominal rotation speed, rad/s, counter-clockwise positive (default "
                             "SimConfig's, 0.4; -0.4 turns clockwise)")  # fmt: skip
    parser.add_argument(
        "--turns-per-place",
        type=float,
        default=None,
        help="simulated, with several places (the maze): nominal turns at each (default 1; a "
        "place is corrected only after its first, so 2 shows the correction at every place)",
    )
    parser.add_argument("--no-visual", action="store_true", help="odometry only: no visual correction")
    parser.add_argument("--workers", type=int, default=1,
                        help="worker processes on a loopback zenoh mesh (default 1: this process)")  # fmt: skip
    parser.add_argument("--threads", type=int, default=None,
                        help="threads stepping the network in this process (default: numba's thread count, i.e. "
                             "this machine's cores; 1 with --realtime) or, with --workers, in each worker (default "
                             "1); same results whatever the count")  # fmt: skip
    parser.add_argument("--block-ms", type=float, default=10.0,
                        help="with --realtime: the most milliseconds of steps the gateway encodes at once (and, in "
                             "one process, steps at once; default 10: the input's latency, against the cost paid "
                             "once a block)")  # fmt: skip
    parser.add_argument("--gateway-process", action="store_true",
                        help="run the sensor gateway in a process of its own, publishing into the mesh")  # fmt: skip
    parser.add_argument("--realtime", action="store_true",
                        help="pace the gateway by the wall clock (1 ms per step), as for a live robot; with "
                             "--workers it implies --gateway-process, whose gateway paces the mesh")  # fmt: skip
    parser.add_argument("--trace", action="store_true", help="record the spikes of every group into DIR")
    parser.add_argument("--quiet", action="store_true", help="no progress line")
    bag = parser.add_argument_group("recorded data (ROS 1 .bag, ROS 2 sqlite3 / mcap) instead of the simulator")
    bag.add_argument("--bag", type=Path, default=None, help="read odometry and depth from this bag")
    for role in ("odom", "scan", "image", "info", "gt"):
        bag.add_argument(f"--{role}-topic", default=None, help=f"the {role} topic (default: found by type)")
    bag.add_argument("--depth-range", type=float, nargs=2, metavar=("MIN", "MAX"), default=None,
                     help="depth image range limits in metres (images carry none)")  # fmt: skip


def _read_bag(args: argparse.Namespace):
    from neuromesh.gateway.ros import DepthImageOptions, read_bag

    opts = {}
    if args.depth_range is not None:
        opts["image_options"] = DepthImageOptions(range_min=args.depth_range[0], range_max=args.depth_range[1])
    return read_bag(args.bag, odom_topic=args.odom_topic, scan_topic=args.scan_topic, image_topic=args.image_topic,
                    info_topic=args.info_topic, gt_topic=args.gt_topic, **opts)  # fmt: skip


def run(args: argparse.Namespace) -> int:
    from nets.slam.plots import write_all
    from nets.slam.run import check_duration, run_slam
    from nets.slam.world.envfile import InvalidEnvironment
    from nets.slam.world.geometry import load_environment
    from nets.slam.world.sim import SimConfig
    from neuromesh.placement import PlacementError
    from neuromesh.runtime.launcher import MeshError
    from neuromesh.trace.run import check_new_run_dir

    recording = None
    duration = args.duration
    try:
        env = args.env or (None if args.bag is not None else "2")
        world = None if env is None else load_environment(env)
        check_out_dir(args.out)
        if args.trace:  # the metrics and plots may be written again, a trace may not
            check_new_run_dir(args.out)
        if args.bag is not None:
            recording = _read_bag(args)
        sim = SimConfig(
            duration=duration,
            profile=args.profile,
            omega=args.omega or SimConfig.omega,
            turns_per_place=args.turns_per_place or SimConfig.turns_per_place,
        )
        if recording is not None and duration is not None and duration < recording.duration:
            recording = recording.first(duration)
        robot_s = recording.duration if recording is not None else (
            sim.resolved_duration(len(world.places)))  # fmt: skip
        check_duration(robot_s)
        args.out.mkdir(parents=True, exist_ok=True)
    except (InvalidEnvironment, OSError, ValueError) as e:  # FileExistsError is an OSError
        print(f"neuromesh slam: {e}", file=sys.stderr)
        return 2
    print(f"neuromesh slam: {'bag ' + str(args.bag) if args.bag else 'environment ' + env}, seed {args.seed}, "
          f"{'odometry only' if args.no_visual else 'visual correction on'}", file=sys.stderr)  # fmt: skip
    if recording is not None and duration is not None and duration > recording.duration:
        print(f"  the bag holds {recording.duration:.1f} s, less than --duration {duration:g}: all of it runs",
              file=sys.stderr)  # fmt: skip
    if args.realtime and args.workers > 1 and not args.gateway_process:
        args.gateway_process = True
        print("  the gateway runs in a process of its own, pacing the mesh (--realtime)", file=sys.stderr)
    steps_hint = int(round(robot_s / 0.001))
    progress = Progress(steps_hint, enabled=not args.quiet)
    one_process = args.workers == 1 and not args.gateway_process
    if not args.quiet:  # the first run after an install compiles the kernels: 50-65 s here, twice that at times
        print("  loading the compiled kernels (the first run after an install compiles them: a minute or two)"
              if one_process else f"  starting {args.workers + args.gateway_process} worker processes (after an "
              "install the first compiles the kernels: a minute or two)", file=sys.stderr, flush=True)  # fmt: skip
    # Ctrl-C ends the run early, scored up to there: in one process at a step every actor reaches; on a mesh
    # the launcher's own handling aborts the workers, and what every one of them completed is kept
    stop = EarlyStop()
    try:
        with ctrl_c_stops(stop, "neuromesh slam") if one_process else contextlib.nullcontext():
            run_ = run_slam(env, args.seed, duration, sim=sim, visual=not args.no_visual, record_all=True,
                            recording=recording, trace_dir=args.out if args.trace else None, on_step=progress,
                            workers=args.workers, gateway_process=args.gateway_process, realtime=args.realtime,
                            threads=args.threads, stop=stop, block_s=args.block_ms / 1000)  # fmt: skip
    except PlacementError as e:  # more workers than the network has cores: refused before any process starts
        progress.done()
        print(f"neuromesh slam: --workers {args.workers}: {e}", file=sys.stderr)
        return 2
    except MeshError as e:  # a worker died or was cut off: what its trace holds stays readable
        progress.done()
        print(f"neuromesh slam: {e}", file=sys.stderr)
        for err in e.result.errors[1:]:
            print(f"  also: {err}", file=sys.stderr)
        if args.trace:
            print(f"  the trace up to the failure is in {args.out} (neuromesh trace info {args.out})", file=sys.stderr)
        return 1
    progress.done()
    write_json(args.out / "metrics.json", run_.metrics)
    paths = write_all(run_, args.out)
    m = run_.metrics
    heading = (f"heading error mean {m['heading_error_mean_deg']:.2f} deg (std {m['heading_error_std_deg']:.2f}, "
               f"final {m['heading_error_final_deg']:.2f})" if "heading_error_mean_deg" in m
               else "heading not scored (no ground truth: --gt-topic names a bag's)")  # fmt: skip
    world = ("map not scored (no world: --env names it)" if run_.env is None
             else f"map IoU {m['map_iou']:.2f}" if math.isfinite(m["map_iou"])
             else "map IoU undefined (no occupied cell within reach, none learned)")  # fmt: skip
    bayes = (f"BI vs optimal: mean {m['bi_mean_diff_deg']:.2f} deg, std {m['bi_std_diff_deg']:.2f} deg"
             if math.isfinite(m["bi_mean_diff_deg"]) else "BI vs optimal: no Bayesian spikes to compare")  # fmt: skip
    print(f"  {heading}; {world}; {bayes}; "
          f"{m['steps_per_s']:.0f} steps/s ({m['realtime_factor']:.1f}x real time; {m['setup_s']:.1f} s to start)",
          file=sys.stderr)  # fmt: skip
    if args.realtime:
        print(f"  {lag_line(m['gateway'])}", file=sys.stderr)
    if stop.at is not None:
        print(f"  stopped early (Ctrl-C): {m['steps']} of {steps_hint} steps ran and were scored", file=sys.stderr)
    print(f"  wrote {args.out / 'metrics.json'} and {', '.join(p.name for p in paths)}", file=sys.stderr)
    return 0
