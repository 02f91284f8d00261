"""A robot turning in place, in an OS process of its own, for tests/test_cli_gateway.py.

It publishes ``/odom`` (100 Hz), ``/truth`` (100 Hz) and ``/scan`` (20 Hz) the way an rmw_zenoh node
does (tests.test_ros_live.FakeNode), at rest until told to turn. A thread of the pytest process did this
before, and shared that process's GIL and garbage collector: a 10 ms sleep loop there overslept by up
to 150 ms during the suite's first 52 tests. A gap in odometry longer than the gateway's 200 ms timeout
loses the turn made in it (ω counts as 0); the one failure seen, a 47° mean error in a full local run
on 2026-12-21, fits a gap of about a second early in the turn.

    python -m tests.fake_robot ENDPOINT OMEGA

prints ``listening`` once its session listens on ENDPOINT, then ``matched`` once a subscriber has
matched each topic; the stdin line ``turn`` starts the turn at OMEGA rad/s; end of stdin stops it.
"""

from __future__ import annotations

import sys
import threading
import time

import zenoh

from neuromesh.gateway.ros.live import zenoh_config
from tests.test_ros_live import ODOM, POSE, SCAN, FakeNode, _odom, _pose_stamped, _scan

TOPICS = (("/odom", ODOM), ("/scan", SCAN), ("/truth", POSE))


def main(endpoint: str, omega: float) -> None:
    with zenoh.open(zenoh_config("peer", listen=[endpoint])) as session:
        node = FakeNode(session)
        print("listening", flush=True)
        for topic, ty in TOPICS:
            k = node.key(topic, ty)
            node.pubs[k] = pub = session.declare_publisher(k)
            deadline = time.monotonic() + 120
            while not pub.matching_status.matching:
                if time.monotonic() > deadline:
                    sys.exit(f"no subscriber on {k} after 120 s")
                time.sleep(0.02)
        print("matched", flush=True)
        turning, done = threading.Event(), threading.Event()

        def commands():
            for line in sys.stdin:
                if line.strip() == "turn":
                    turning.set()
            done.set()

        threading.Thread(target=commands, daemon=True).start()
        yaw, last, n = 0.0, time.time(), 0
        while not done.is_set():
            now = time.time()
            w = omega if turning.is_set() else 0.0
            yaw += w * (now - last)
            last = now
            stamp = time.time_ns()
            node.publish("/odom", ODOM, _odom(stamp, w))
            node.publish("/truth", POSE, _pose_stamped(stamp, yaw))
            n += 1
            if n % 5 == 0:
                node.publish("/scan", SCAN, _scan(stamp, [1.0, 1.1, 1.2]))
            time.sleep(0.01)


if __name__ == "__main__":
    main(sys.argv[1], float(sys.argv[2]))
