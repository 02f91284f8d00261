"""A worker that dies (SIGKILL) or goes silent (SIGSTOP) mid-run: the others stop in bounded time with an
error naming it, its cores and the last completed step; the launcher fails; no process is left; the
probe data up to the last completed step are kept and correct."""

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

from neuromesh import netfile
from neuromesh.network import Network
from neuromesh.runtime.launcher import MeshError, run_processes
from neuromesh.runtime.local import run_local
from tests.meshutil import CHAIN_LIMITS as LIMITS
from tests.meshutil import chain_net, processes_of

LEASE_MS = 1000
STEPS = 10**6  # far more than a test lets run: the fault always comes mid-run


CLI = [sys.executable, "-c", "import sys; from neuromesh.cli import main; sys.exit(main())"]


def _wait_stepping(log: Path, launcher: subprocess.Popen | None = None, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if launcher is not None and launcher.poll() is not None:
            raise AssertionError(f"the launcher exited early: {launcher.communicate()[1].decode()[-2000:]}")
        if log.exists() and b"stepping" in log.read_bytes():
            return
        time.sleep(0.02)
    raise AssertionError(f"{log} never said it was stepping")


def _check_partial(net: Network, err: MeshError, victim: int) -> None:
    r = err.result
    assert 0 < r.steps < STEPS
    survivors = [w for w in r.workers if w["worker"] != victim]
    assert len(survivors) == 2
    for w in survivors:  # every other worker stopped with the documented error
        assert not w["ok"] and f"worker {victim} (cores {victim}) lost" in w["error"]
        assert "last completed step here" in w["error"]
        assert w["last_step"] >= r.steps
    ref = run_local(net, r.steps, limits=LIMITS)
    for k in range(3):  # probe data up to the last completed step, exactly as one process computes it
        d = r[f"g{k}:spikes"]
        if k == victim:
            assert d.spike_steps.size == 0  # held by the lost worker (its trace file has them)
            continue
        np.testing.assert_array_equal(d.spike_steps, ref[f"g{k}:spikes"].spike_steps)
        np.testing.assert_array_equal(d.spike_ids, ref[f"g{k}:spikes"].spike_ids)
        assert d.spike_steps.size > 0 and d.spike_steps.max() <= r.steps


def test_sigkill_of_a_worker(tmp_path):
    net = chain_net()
    info = {}

    def kill_when_stepping(i):
        info["mesh"] = i

        def go():
            _wait_stepping(tmp_path / "run" / "worker-1.log")
            time.sleep(0.5)
            info["t_kill"] = time.monotonic()
            os.kill(i.pids[1], signal.SIGKILL)

        threading.Thread(target=go, daemon=True).start()

    with pytest.raises(MeshError) as ei:
        run_processes(net, STEPS, workers=3, limits=LIMITS, out_dir=tmp_path / "run", lease_ms=LEASE_MS,
                      on_ready=kill_when_stepping)  # fmt: skip
    took = time.monotonic() - info["t_kill"]
    assert took < 5.0, f"the run took {took:.1f} s to stop after the kill"
    msg = str(ei.value)
    assert "worker 1 (cores 1) lost" in msg and "failed after step" in msg
    assert processes_of(info["mesh"].run_id) == []
    _check_partial(net, ei.value, victim=1)
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["status"] == "failed" and manifest["last_step"] == ei.value.result.steps


def test_sigstop_of_a_worker_through_the_cli(tmp_path):
    """SIGSTOP keeps the socket open: only the lease can tell. The CLI launcher must exit 1 within about
    one lease of the stop and leave nothing behind (it SIGKILLs the stopped worker)."""
    net = chain_net()
    netfile.save(net, tmp_path / "chain.nmnet")
    out = tmp_path / "run"
    cmd = [*CLI, "run", str(tmp_path / "chain.nmnet"), "--workers", "3",
           "--steps", str(STEPS), "--out", str(out), "--max-cx", "4", "--lease-ms", str(LEASE_MS)]  # fmt: skip
    launcher = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        _wait_stepping(out / "worker-2.log", launcher)
        mesh = json.loads((out / "mesh.json").read_text())
        time.sleep(0.5)
        t_stop = time.monotonic()
        os.kill(mesh["pids"]["2"], signal.SIGSTOP)
        _, err = launcher.communicate(timeout=30)
        took = time.monotonic() - t_stop
    finally:
        if launcher.poll() is None:
            launcher.kill()
    err = err.decode()
    assert launcher.returncode == 1, err[-2000:]
    assert "worker 2 (cores 2) lost" in err and "failed after step" in err
    assert took < LEASE_MS / 1000 + 3.0, f"{took:.1f} s from SIGSTOP to the launcher's exit"
    assert processes_of(mesh["run_id"]) == []
    doc = json.loads((out / "mesh.json").read_text())
    assert not doc["ok"] and doc["steps"] > 0
    for w in doc["workers"]:
        assert "worker 2 (cores 2) lost" in w["error"]


def test_a_killed_launcher_leaves_no_worker_behind(tmp_path):
    """The workers watch the launcher's liveliness token too: SIGKILL the launcher and they all leave."""
    netfile.save(chain_net(), tmp_path / "chain.nmnet")
    out = tmp_path / "run"
    cmd = [*CLI, "run", str(tmp_path / "chain.nmnet"), "--workers", "3", "--steps", str(STEPS), "--out", str(out),
           "--max-cx", "4", "--lease-ms", str(LEASE_MS)]  # fmt: skip
    launcher = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        _wait_stepping(out / "worker-0.log", launcher)
        run_id = json.loads((out / "mesh.json").read_text())["run_id"]
        assert len(processes_of(run_id)) == 3
        launcher.kill()
        launcher.wait()
        deadline = time.monotonic() + LEASE_MS / 1000 + 5.0
        while processes_of(run_id) and time.monotonic() < deadline:
            time.sleep(0.05)
        left = processes_of(run_id)
    finally:
        if launcher.poll() is None:
            launcher.kill()
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert left == [], "workers outlived their launcher"
    for k in range(3):
        assert "the launcher is gone" in (out / f"worker-{k}.log").read_text()


def test_the_launcher_hears_worker_0s_progress():
    """Worker 0 reports its last completed step about twice a second; the launcher passes each report to
    on_step, then the final count once the run is in: the progress line of `neuromesh run` and `slam`."""
    seen = []
    steps = 20000  # several seconds at the barrier's pace on two workers
    r = run_processes(chain_net(), steps, workers=2, limits=LIMITS, on_step=seen.append)
    assert r.ok and seen[-1] == steps
    assert seen == sorted(seen) and all(0 <= t <= steps for t in seen)
    assert any(0 < t < steps for t in seen), seen  # reports while stepping, not only the end


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_or_kill_of_the_launcher_aborts_and_keeps_the_record(tmp_path, sig):
    """Ctrl-C (or a plain kill) at the launcher alone: the workers are told to stop, report what they have
    and close their traces; the manifest says the run failed and why; nothing is left running."""
    from neuromesh import trace

    netfile.save(chain_net(), tmp_path / "chain.nmnet")
    out = tmp_path / "run"
    cmd = [*CLI, "run", str(tmp_path / "chain.nmnet"), "--workers", "2", "--steps", str(STEPS), "--out", str(out),
           "--max-cx", "4", "--quiet"]  # fmt: skip
    launcher = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        _wait_stepping(out / "worker-1.log", launcher)
        time.sleep(0.5)
        os.kill(launcher.pid, sig)
        _, err = launcher.communicate(timeout=30)
    finally:
        if launcher.poll() is None:
            launcher.kill()
    err = err.decode()
    assert launcher.returncode == 1 and "Traceback" not in err, err[-3000:]
    assert f"interrupted by {sig.name} at the launcher" in err
    tr = trace.open(out)
    assert tr.status == "failed" and f"interrupted by {sig.name}" in tr.manifest["error"]
    assert tr.end_step > 0 and all(f.closed for f in tr.files)
    assert processes_of(tr.run_id) == []
