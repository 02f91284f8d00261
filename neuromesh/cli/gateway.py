"""Feed the SLAM network from live ROS 2 topics (rmw_zenoh), in real time, and score what it did.

Examples:

    neuromesh gateway --ros2 --duration 60 --out runs/live                      # peer beside the robot
    neuromesh gateway --ros2 --mode client --connect tcp/10.0.0.5:7447 --duration 60 --out runs/live
    neuromesh gateway --ros2 --odom-topic /imu --odom-type sensor_msgs/msg/Imu --scan-topic /scan ...

The gateway subscribes to odometry (or IMU) and depth (LaserScan, or a depth Image + CameraInfo), declares
the liveliness tokens a ROS 2 graph needs to list it as a subscriber, encodes the samples on the mesh's
1 ms step clock paced by the wall clock, and runs the network for --duration seconds. DIR receives
metrics.json (gateway and ROS drop counters included) and the heading / raster / Bayes plots; with
--truth-topic the heading is scored against it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..jsonfile import write_json
from . import POSITIVE, check_out_dir

RANGES = {"duration": POSITIVE, "domain": 0, "block_ms": POSITIVE}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("--ros2", action="store_true", required=True, help="read live ROS 2 topics over zenoh")
    parser.add_argument("--duration", type=float, required=True, help="seconds of wall-clock time to run")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--domain", type=int, default=0, help="ROS_DOMAIN_ID (default 0)")
    parser.add_argument("--mode", choices=("peer", "client"), default="peer",
                        help="peer beside the robot's nodes (default) or client of an rmw_zenohd router")  # fmt: skip
    parser.add_argument("--connect", action="append", default=None,
                        help="zenoh endpoint of the router (repeatable; default tcp/127.0.0.1:7447)")  # fmt: skip
    parser.add_argument("--odom-topic", default="/odom")
    parser.add_argument("--odom-type", default="nav_msgs/msg/Odometry")
    parser.add_argument("--scan-topic", default="/scan")
    parser.add_argument("--scan-type", default="sensor_msgs/msg/LaserScan")
    parser.add_argument("--truth-topic", default=None, help="a pose topic to score the heading against")
    parser.add_argument("--truth-type", default="nav_msgs/msg/Odometry")
    parser.add_argument("--no-visual", action="store_true", help="odometry only: no visual correction")
    parser.add_argument("--block-ms", type=float, default=10.0,
                        help="the most milliseconds of steps encoded and stepped at once (default 10): the input's "
                             "latency, against the cost paid once a block")  # fmt: skip


def run(args: argparse.Namespace) -> int:
    from nets.slam.plots import write_all
    from nets.slam.run import check_duration, run_slam
    from neuromesh.cli.interrupt import ctrl_c_stops
    from neuromesh.cli.progress import Progress, lag_line
    from neuromesh.gateway.ros.live import ROUTER_ENDPOINT, Ros2LiveSource
    from neuromesh.gateway.streams import LiveStreams
    from neuromesh.runtime.actor import EarlyStop

    streams = LiveStreams()
    try:
        check_duration(args.duration)
        check_out_dir(args.out)
        source = Ros2LiveSource(
            on_odom=streams.push_odom,
            on_scan=streams.push_scan,
            on_truth=streams.push_truth if args.truth_topic else None,
            odom_topic=args.odom_topic,
            odom_type=args.odom_type,
            scan_topic=args.scan_topic,
            scan_type=args.scan_type,
            truth_topic=args.truth_topic or "/ground_truth",
            truth_type=args.truth_type,
            domain=args.domain,
            mode=args.mode,
            connect=tuple(args.connect or (ROUTER_ENDPOINT,)),
        )
    except (ValueError, OSError) as e:
        print(f"neuromesh gateway: {e}", file=sys.stderr)
        return 2
    progress = Progress(int(round(args.duration / 0.001)))
    stop = EarlyStop()
    with source, ctrl_c_stops(stop, "neuromesh gateway"):
        print(f"neuromesh gateway: listening on ROS 2 domain {args.domain} ({args.mode}), running "
              f"{args.duration:g} s (Ctrl-C ends it early and keeps what ran)", file=sys.stderr)  # fmt: skip
        run_ = run_slam(None, duration=args.duration, live=streams, visual=not args.no_visual, record_all=True,
                        on_step=progress, stop=stop, block_s=args.block_ms / 1000)  # fmt: skip
        ros = {"delivered": dict(source.delivered), "drops": source.drops}
    progress.done()
    args.out.mkdir(parents=True, exist_ok=True)
    run_.metrics["ros"] = ros
    write_json(args.out / "metrics.json", run_.metrics)
    write_all(run_, args.out)
    if stop.at is not None:
        print(f"  stopped early (Ctrl-C) after {run_.steps * 0.001:.1f} s of {args.duration:g}", file=sys.stderr)
    print(f"  {ros['delivered']} messages, drops {ros['drops']}; {lag_line(run_.metrics['gateway'])}; wrote "
          f"{args.out}", file=sys.stderr)  # fmt: skip
    return 0
