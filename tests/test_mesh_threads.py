"""A mesh worker started by hand with --threads 2, as on a workstation with cores to spare, steps its cores
in parts at once; the run's spikes equal one process's (real worker processes on loopback)."""

import re
import subprocess
import sys

import numpy as np

import neuromesh.trace
from neuromesh import netfile
from neuromesh.bench.workloads import build
from neuromesh.mapping import CoreLimits
from neuromesh.runtime.launcher import run_processes
from neuromesh.runtime.local import run_local
from neuromesh.transport.zenoh_config import free_ports

PY = [sys.executable, "-c", "import sys; from neuromesh.cli import main; sys.exit(main())"]


def test_a_worker_on_two_threads_gives_the_spikes_of_one_process(tmp_path):
    net, sched, _ = build("B1", 300)  # 15k compartments: each worker's half can be cut in two parts
    steps = 300
    for g in net.groups:
        net.probe(g, "spikes")
    netfile.save(net, tmp_path / "net.nmnet")
    arrays = {}
    for g, (st, ids) in sched.spikes.items():
        arrays[f"{g}.steps"], arrays[f"{g}.ids"] = st, ids
    np.savez(tmp_path / "sched.npz", **arrays)
    p_launch, p_worker = free_ports(2, "127.0.0.1")
    launcher = subprocess.Popen(
        [*PY, "run", str(tmp_path / "net.nmnet"), "--workers", "2", "--spawn", "0", "--listen",
         f"tcp/127.0.0.1:{p_launch}", "--run-id", "threads2", "--steps", str(steps), "--out", str(tmp_path / "run"),
         "--schedule", str(tmp_path / "sched.npz"), "--max-cx", "1000", "--gossip"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip
    worker = subprocess.Popen(
        [*PY, "worker", "--run", "threads2", "--worker", "1", "--listen", f"tcp/127.0.0.1:{p_worker}", "--connect",
         f"tcp/127.0.0.1:{p_launch}", "--gossip", "--threads", "2"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip
    try:
        err_a = launcher.communicate(timeout=240)[1].decode()
        err_b = worker.communicate(timeout=60)[1].decode()
    finally:
        for p in (launcher, worker):
            if p.poll() is None:
                p.kill()
                p.wait()
    assert launcher.returncode == 0, err_a[-3000:]
    assert worker.returncode == 0, err_b[-3000:]
    assert re.search(r"parts per batch \{\d+: 2\}", err_b), err_b[-3000:]
    tr = neuromesh.trace.open(tmp_path / "run")
    one = run_local(net, steps, schedule=sched, limits=CoreLimits(max_cx=1000), threads=1)
    fired = 0
    for g in net.groups:
        st, ids = tr.spikes(g)
        d = one[f"{g}:spikes"]
        np.testing.assert_array_equal(st, d.spike_steps, err_msg=g)
        np.testing.assert_array_equal(ids, d.spike_ids, err_msg=g)
        fired += len(st)
    assert fired > 1000


def test_the_launcher_passes_threads_to_the_workers_it_spawns(tmp_path):
    """run_processes(threads=2) (neuromesh run --threads 2): the spawned worker steps in 2 parts, same spikes."""
    net, sched, _ = build("B1", 200)
    steps = 200
    for g in net.groups:
        net.probe(g, "spikes")
    limits = CoreLimits(max_cx=1000)
    r = run_processes(net, steps, workers=1, schedule=sched, limits=limits, out_dir=tmp_path / "run", threads=2)
    log = (tmp_path / "run" / "worker-0.log").read_text()
    assert re.search(r"parts per batch \{\d+: 2\}", log), log[-2000:]
    one = run_local(net, steps, schedule=sched, limits=limits, threads=1)
    for g in net.groups:
        np.testing.assert_array_equal(r[f"{g}:spikes"].spike_steps, one[f"{g}:spikes"].spike_steps, err_msg=g)
        np.testing.assert_array_equal(r[f"{g}:spikes"].spike_ids, one[f"{g}:spikes"].spike_ids, err_msg=g)
