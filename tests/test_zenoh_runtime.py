"""The sessions a run opens put zenoh's runtimes on one thread pool, unless the user configures them.

Each case runs in a fresh OS process: zenoh starts its runtimes once per process, at the first session.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

# what opens the session: a mesh member, and the ROS 2 live source (its own config, peer on loopback)
OPENERS = {
    "mesh": """
from neuromesh.transport.session import session
from neuromesh.transport.zenoh_config import free_ports, mesh_config
opened = session(mesh_config(listen=[f"tcp/127.0.0.1:{free_ports(1)[0]}"], connect=[]))
""",
    "ros2": """
from neuromesh.gateway.ros.live import Ros2LiveSource
opened = Ros2LiveSource(on_odom=lambda *a: None, connect=[])
""",
}
PROBE = """
import json, os, time
with opened:
    time.sleep(0.3)
    names = [open(f"/proc/self/task/{t}/comm").read().strip() for t in os.listdir("/proc/self/task")]
print(json.dumps({"threads": names, "runtime": os.environ.get("ZENOH_RUNTIME")}))
"""


def _threads(env_runtime: str | None, opener: str = "mesh") -> dict:
    env = {k: v for k, v in __import__("os").environ.items() if k != "ZENOH_RUNTIME"}
    if env_runtime is not None:
        env["ZENOH_RUNTIME"] = env_runtime
    code = OPENERS[opener] + PROBE
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def _pools(names: list[str]) -> set[str]:
    return {n.split("-")[0] for n in names if "-" in n and n.split("-")[-1].isdigit()}


@pytest.mark.parametrize("opener", sorted(OPENERS))
def test_a_session_runs_every_zenoh_runtime_on_the_app_pool(opener):
    got = _threads(None, opener)
    assert _pools(got["threads"]) == {"app"}, got
    assert "handover: app" in got["runtime"]


def test_a_runtime_the_user_configures_is_left_alone():
    got = _threads("(rx: (worker_threads: 1))")
    assert got["runtime"] == "(rx: (worker_threads: 1))"
    assert {"net", "acc"} <= _pools(got["threads"]), got  # (rx and tx start with the first link)
