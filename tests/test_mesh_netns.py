"""Two hosts for real: Linux network namespaces joined by a veth pair, nothing else routable.

Host A runs the launcher and worker 0, host B runs worker 1 by hand (`neuromesh worker --connect` to
the launcher's rendezvous endpoint, gossip on, shared memory off as between real hosts): recipe (b)
of docs/deploy.md. The namespaces, the veth pair and their addresses exist only for the test.
"""

import json
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import neuromesh.trace
from neuromesh import netfile
from tests.meshutil import chain_net
from tests.netgen import probe_everything, random_network
from tests.test_engine_vs_reference import assert_matches_reference

PY = [sys.executable, "-c", "import sys; from neuromesh.cli import main; sys.exit(main())"]
A_IP, B_IP, PORT = "10.231.7.1", "10.231.7.2", 7447
LEASE_MS = 1000


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check)


@pytest.fixture
def hosts():
    tag = f"{os.getpid() % 100000}"
    a, b, va, vb = f"nm{tag}a", f"nm{tag}b", f"nmv{tag}a", f"nmv{tag}b"
    made = _ip("netns", "add", a, check=False)
    if made.returncode != 0:
        pytest.skip(f"cannot create network namespaces here (ip netns add: {made.stderr.strip()})")
    try:
        _ip("netns", "add", b)
        _ip("link", "add", va, "type", "veth", "peer", "name", vb)
        _ip("link", "set", va, "netns", a)
        _ip("link", "set", vb, "netns", b)
        _ip("-n", a, "addr", "add", f"{A_IP}/30", "dev", va)
        _ip("-n", b, "addr", "add", f"{B_IP}/30", "dev", vb)
        for ns, dev in ((a, va), (b, vb)):
            _ip("-n", ns, "link", "set", dev, "up")
            _ip("-n", ns, "link", "set", "lo", "up")
        yield {"a": a, "b": b, "vb": vb}
    finally:
        for ns in (a, b):
            _ip("netns", "del", ns, check=False)
        assert a not in _ip("netns", "list").stdout and b not in _ip("netns", "list").stdout


def _start(
    hosts: dict, tmp, net, steps: int, run_id: str, extra: list[str]
) -> tuple[subprocess.Popen, subprocess.Popen]:
    netfile.save(net, tmp / "net.nmnet")
    launcher = subprocess.Popen(
        ["ip", "netns", "exec", hosts["a"], *PY, "run", str(tmp / "net.nmnet"), "--workers", "2", "--spawn", "0",
         "--host", A_IP, "--listen", f"tcp/{A_IP}:{PORT}", "--gossip", "--no-shm", "--run-id", run_id,
         "--steps", str(steps), "--out", str(tmp / "run"), "--lease-ms", str(LEASE_MS), *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip
    worker = subprocess.Popen(
        ["ip", "netns", "exec", hosts["b"], *PY, "worker", "--run", run_id, "--worker", "1", "--listen",
         f"tcp/{B_IP}:{PORT + 1}", "--connect", f"tcp/{A_IP}:{PORT}", "--gossip", "--no-shm", "--lease-ms",
         str(LEASE_MS)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip
    return launcher, worker


def _finish(*procs: subprocess.Popen, timeout: float = 60) -> list[str]:
    out = []
    for p in procs:
        try:
            out.append(p.communicate(timeout=timeout)[1].decode())
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()
    return out


def _ends(procs: list[subprocess.Popen], t0: float, timeout: float) -> list[tuple[float, str]]:
    """(seconds from ``t0`` to its exit, its stderr) of each process, each read in a thread of its own so
    that none waits on a full pipe while another is read."""
    out: list = [(float(timeout), "")] * len(procs)

    def read(i: int, p: subprocess.Popen) -> None:
        try:
            err = p.communicate(timeout=timeout)[1].decode()
            out[i] = (round(time.monotonic() - t0, 2), err)
        except subprocess.TimeoutExpired:
            pass

    threads = [threading.Thread(target=read, args=(i, p)) for i, p in enumerate(procs)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return out


class _ByName:
    """The reader's probes, indexed like a RunResult (what assert_matches_reference takes)."""

    def __init__(self, tr):
        self.tr = tr

    def __getitem__(self, name):
        return self.tr.probe(name)


def test_two_hosts_match_the_reference(hosts, tmp_path):
    net, sched, steps = random_network(4)  # 13 cores with the smallest max_cx, three plastic connections
    probe_everything(net)
    arrays = {}
    for g, (st, ids) in sched.spikes.items():
        arrays[f"{g}.steps"], arrays[f"{g}.ids"] = st, ids
    np.savez(tmp_path / "sched.npz", **arrays)
    max_cx = str(max(g.cx_per_neuron for g in net.groups.values()))
    launcher, worker = _start(hosts, tmp_path, net, steps, "nshosts",
                              ["--schedule", str(tmp_path / "sched.npz"), "--max-cx", max_cx])  # fmt: skip
    err_a, err_b = _finish(launcher, worker)
    assert launcher.returncode == 0, err_a[-3000:]
    assert worker.returncode == 0, err_b[-3000:]
    doc = json.loads((tmp_path / "run" / "mesh.json").read_text())
    assert doc["ok"] and len(doc["workers"]) == 2
    assert all(w["envelopes_received"] > 0 for w in doc["workers"])  # spikes crossed the veth both ways
    tr = neuromesh.trace.open(tmp_path / "run")  # worker 1's file was written by the launcher from its result
    assert tr.complete
    assert_matches_reference(net, sched, steps, _ByName(tr))


def test_link_down_stops_both_sides_within_the_lease(hosts, tmp_path):
    launcher, worker = _start(hosts, tmp_path, chain_net(), 10**6, "nslinkdown", ["--max-cx", "4"])
    try:
        deadline = time.monotonic() + 60
        log = tmp_path / "run" / "worker-0.log"
        while not (log.exists() and b"stepping" in log.read_bytes()):
            assert time.monotonic() < deadline and launcher.poll() is None and worker.poll() is None
            time.sleep(0.02)
        time.sleep(0.5)
        t_down = time.monotonic()
        _ip("-n", hosts["b"], "link", "set", hosts["vb"], "down")
        (took_a, err_a), (took_b, err_b) = _ends([launcher, worker], t_down, timeout=30)
        exited = {"launcher": took_a, "worker": took_b}
        took = max(took_a, took_b)
    finally:
        _finish(launcher, worker, timeout=1)
    assert launcher.returncode == 1, err_a[-3000:]
    assert "worker 1 (cores 1-2) lost" in err_a or "worker 1 (cores 2) lost" in err_a, err_a[-3000:]
    assert worker.returncode == 1, err_b[-3000:]
    assert "lost" in err_b or "launcher is gone" in err_b, err_b[-3000:]
    assert took < LEASE_MS / 1000 + 6.0, (f"{took:.1f} s from link down to both sides' exit ({exited}); "
                                          f"launcher: {err_a[-1500:]}\nworker: {err_b[-1500:]}")  # fmt: skip
