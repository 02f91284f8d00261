"""Simulate a robot rotating in place in a 2-D world: depth scans, odometry and ground truth to an .npz.

Examples:

    neuromesh sim --env 3 --seed 1 --out runs/env3_s1.npz --plot runs/env3_s1.png
    neuromesh sim --env maze --profile pauses --out runs/maze.npz
    neuromesh sim --env my_room.json --duration 60 --out runs/room.npz
    neuromesh sim --env 2 --duration 30 --out runs/e2.npz --to-bag runs/e2.bag --format ros1

The output is a ``neuromesh.gateway.recording.Recording``; the environment file format is described
in docs/environments.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from nets.slam.world.profiles import NAMES

from . import POSITIVE

RANGES = {"seed": 0, "duration": POSITIVE}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("--env", required=True, help="1, 2, 3, 4, maze, or the path of an environment .json file")
    parser.add_argument("--seed", type=int, default=0, help="noise seed (default 0); same seed, same recording")
    parser.add_argument(
        "--duration", type=float, default=None, help="seconds (default 120; the maze: one turn at every place)"
    )
    parser.add_argument("--profile", choices=NAMES, default="constant", help="rotation speed profile")
    parser.add_argument("--out", required=True, help="recording to write (.npz)")
    parser.add_argument("--plot", default=None, help="also write a PNG of the environment and the run")
    parser.add_argument("--to-bag", default=None, help="also write the run as a ROS bag (replayable in ROS tools)")
    parser.add_argument("--format", choices=("ros1", "sqlite3", "mcap"), default=None,
                        help="with --to-bag: the bag format (default ros1)")  # fmt: skip
    parser.add_argument("--depth-as", choices=("image", "scan"), default=None,
                        help="with --to-bag: depth as a one-row depth Image + CameraInfo (the simulated pinhole "
                             "camera, the default) or a LaserScan (the simulator then models a scanner: the "
                             "same field of view, rays evenly spaced)")  # fmt: skip


def run(args: argparse.Namespace) -> int:
    from nets.slam.world import InvalidEnvironment, SimConfig, load_environment, simulate
    from nets.slam.world.sensors import DepthCameraConfig

    if not args.to_bag and (args.format or args.depth_as):
        print("neuromesh sim: error: --format and --depth-as describe the bag: give --to-bag too", file=sys.stderr)
        return 2
    fmt, depth_as = args.format or "ros1", args.depth_as or "image"
    try:
        env = load_environment(args.env)
        camera = DepthCameraConfig(rays="uniform" if depth_as == "scan" else "pinhole")
        config = SimConfig(duration=args.duration, profile=args.profile, camera=camera)
        rec = simulate(env, config, seed=args.seed)
    except (InvalidEnvironment, ValueError) as e:
        print(f"neuromesh sim: error: {e}", file=sys.stderr)
        return 2
    if args.to_bag:  # first: a refused bag leaves no .npz behind
        from neuromesh.gateway.ros import RosInputError, write_bag

        try:
            path = write_bag(rec, args.to_bag, format=fmt, depth_as=depth_as)
        except (RosInputError, ValueError, FileExistsError) as e:
            print(f"neuromesh sim: error: {e}", file=sys.stderr)
            return 2
        print(
            f"wrote {path} ({fmt}, depth as {depth_as}; the ground truth is the /odom pose: neuromesh slam "
            f"--bag {path} --gt-topic /odom scores against it)"
        )
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    rec.save(args.out)
    dt = np.diff(rec.odom_t, prepend=0.0)
    drift = np.degrees(np.sum(rec.odom_omega * dt) - (np.unwrap(rec.gt_heading)[-1] - rec.gt_heading[0]))
    print(
        f"wrote {args.out}: environment {env.name}, {rec.duration:.1f} s, {len(rec.scan_t)} scans x "
        f"{rec.scans.shape[1]} rays, {len(rec.odom_t)} odometry samples, {len(env.places)} place(s); "
        f"odometry drift at the end {drift:+.1f} deg"
    )
    if args.plot:
        from nets.slam.world.plot import plot_environment

        Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
        plot_environment(env, args.plot, rec)
        print(f"wrote {args.plot}")
    return 0
