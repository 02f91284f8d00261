"""`neuromesh gateway --ros2` as a user runs it: its own OS process, fed by a node publishing the way an
rmw_zenoh node does, scored against the node's ground-truth pose topic."""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import zenoh

from neuromesh.gateway.ros.live import zenoh_config
from tests.test_ros_live import ODOM, POSE, SCAN, FakeNode, _endpoint, _odom, _pose_stamped, _scan

OMEGA, DURATION = 1.0, 4.0


def _wait_matched(node: FakeNode, topic: str, ros_type: str, timeout: float) -> None:
    """Declare the topic's publisher and wait for the gateway's subscriber (its process starts slowly)."""
    k = node.key(topic, ros_type)
    node.pubs[k] = pub = node.session.declare_publisher(k)
    deadline = time.monotonic() + timeout
    while not pub.matching_status.matching:
        assert time.monotonic() < deadline, f"no subscriber on {k} after {timeout} s"
        time.sleep(0.02)


@pytest.mark.parametrize("ctrl_c", [False, True])
def test_gateway_command_runs_live_topics_and_scores_the_heading(tmp_path, ctrl_c):
    """ctrl_c: the user ends the session early; what ran is scored and written all the same."""
    ep, out = _endpoint(), tmp_path / "live"
    cmd = [sys.executable, "-c", "import sys; from neuromesh.cli import main; sys.exit(main(sys.argv[1:]))",
           "gateway", "--ros2", "--connect", ep, "--duration", str(DURATION), "--out", str(out), "--no-visual",
           "--truth-topic", "/truth", "--truth-type", POSE]  # fmt: skip
    with zenoh.open(zenoh_config("peer", listen=[ep])) as session:
        node = FakeNode(session)
        proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
        try:
            for topic, ty in (("/odom", ODOM), ("/scan", SCAN), ("/truth", POSE)):
                _wait_matched(node, topic, ty, timeout=120)
            rotating, stop = threading.Event(), threading.Event()
            published = []

            def robot():
                """At rest until the run has stepped (its first progress line), then turning at OMEGA."""
                yaw, last = 0.0, time.time()
                while not stop.is_set():
                    now = time.time()
                    w = OMEGA if rotating.is_set() else 0.0
                    yaw += w * (now - last)
                    last = now
                    stamp = time.time_ns()
                    node.publish("/odom", ODOM, _odom(stamp, w))
                    node.publish("/truth", POSE, _pose_stamped(stamp, yaw))
                    published.append(w)
                    if len(published) % 5 == 0:
                        node.publish("/scan", SCAN, _scan(stamp, [1.0, 1.1, 1.2]))
                    time.sleep(0.01)

            thread = threading.Thread(target=robot, daemon=True)
            thread.start()
            err, stepping = [], threading.Event()

            def read_stderr():
                while ch := proc.stderr.read(1):
                    err.append(ch)
                    if not stepping.is_set() and any(w in "".join(err[-9:]) for w in ("step ", "Error")):
                        stepping.set()  # the progress line, written once 500 steps have run (or a failure)

            reader = threading.Thread(target=read_stderr, daemon=True)
            reader.start()
            stepping.wait(timeout=120)
            assert "step " in "".join(err), f"the gateway did not step: {''.join(err)}"
            rotating.set()
            if ctrl_c:
                time.sleep(1.5)
                os.kill(proc.pid, signal.SIGINT)
            assert proc.wait(timeout=120) == 0, "".join(err)
            reader.join(10)
        finally:
            stop.set()
            if proc.poll() is None:
                proc.kill()
    m = json.loads((out / "metrics.json").read_text())
    ran = m["steps"] / 1000
    if ctrl_c:
        assert 0.5 < ran < DURATION - 0.5 and "stopped early (Ctrl-C)" in "".join(err)
    else:
        assert m["steps"] == int(DURATION * 1000)
    delivered = m["ros"]["delivered"]
    # ~100 odometry messages a second reached it for the whole run, and one scan in five
    assert delivered["/odom"] > 50 * ran and delivered["/scan"] > 10 * ran, delivered
    assert m["ros"]["drops"] == {}
    # path integration of the published turn (~200 degrees over the run) against the published truth:
    # within a few degrees (the 100 ms decoding window, 5-degree cells, some ms of latency)
    assert np.isfinite(m["heading_error_mean_deg"]) and m["heading_error_mean_deg"] < 10, m
    assert m["heading_error_final_deg"] < 15, m
    for png in ("heading.png", "raster.png"):
        assert (out / png).stat().st_size > 10_000
