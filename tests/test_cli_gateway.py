"""`neuromesh gateway --ros2` as a user runs it: its own OS process, fed by a node publishing the way an
rmw_zenoh node does, scored against the node's ground-truth pose topic."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from tests.test_ros_live import POSE, _endpoint

OMEGA, DURATION = 1.0, 4.0


ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("ctrl_c", [False, True])
def test_gateway_command_runs_live_topics_and_scores_the_heading(tmp_path, ctrl_c):
    """ctrl_c: the user ends the session early; what ran is scored and written all the same. The robot
    is a process of its own (tests/fake_robot.py), as on a real system."""
    ep, out = _endpoint(), tmp_path / "live"
    cmd = [sys.executable, "-c", "import sys; from neuromesh.cli import main; sys.exit(main(sys.argv[1:]))",
           "gateway", "--ros2", "--connect", ep, "--duration", str(DURATION), "--out", str(out), "--no-visual",
           "--truth-topic", "/truth", "--truth-type", POSE]  # fmt: skip
    robot = subprocess.Popen([sys.executable, "-m", "tests.fake_robot", ep, str(OMEGA)], cwd=ROOT,
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)  # fmt: skip
    proc = None
    try:
        assert robot.stdout.readline().strip() == "listening"
        proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
        assert robot.stdout.readline().strip() == "matched"  # the gateway subscribed to its three topics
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
        robot.stdin.write("turn\n")
        robot.stdin.flush()
        if ctrl_c:
            time.sleep(1.5)
            os.kill(proc.pid, signal.SIGINT)
        assert proc.wait(timeout=120) == 0, "".join(err)
        reader.join(10)
    finally:
        robot.stdin.close()  # the robot stops
        robot.wait(timeout=30)
        if proc is not None and proc.poll() is None:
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
    why = {k: m[k] for k in ("heading_error_mean_deg", "heading_error_final_deg", "steps_per_s", "gateway")}
    assert np.isfinite(m["heading_error_mean_deg"]) and m["heading_error_mean_deg"] < 10, why
    assert m["heading_error_final_deg"] < 15, why
    for png in ("heading.png", "raster.png"):
        assert (out / png).stat().st_size > 10_000
