"""The SLAM run split over worker processes (a real loopback zenoh mesh) spikes exactly as in one, with
the gateway's spikes shipped in the job or encoded live by a gateway process of its own."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from nets.slam.run import run_slam
from neuromesh import trace
from neuromesh.cli import main
from neuromesh.cli.progress import lag_line


@pytest.fixture(scope="module")
def one():
    return run_slam("2", 0, 3.0, correct_after_s=1.5)


@pytest.mark.parametrize("gateway_process, threads", [(False, 2), (True, None)])
def test_workers_give_the_same_spikes_as_one_process(one, gateway_process, threads):
    t = time.perf_counter()
    two = run_slam("2", 0, 3.0, correct_after_s=1.5, workers=2, gateway_process=gateway_process, threads=threads)
    # each worker's batch stepped in as many parts as it was given threads (one by default)
    assert max(max(w["parts"]) for w in two.result.workers) == (threads or 1)
    total = time.perf_counter() - t
    assert two.result.mapping.n_cores > 1
    # speed is the slowest worker's stepping time, as in one process; starting the mesh is counted apart
    assert two.wall_s == max(w["wall_s"] for w in two.result.workers)
    assert two.setup_s > 0 and two.wall_s + two.setup_s <= total
    assert two.metrics["steps_per_s"] == round(two.steps / two.wall_s, 1)
    if gateway_process:
        plan = two.result.plan
        assert plan.actor_worker[plan.source] == 2  # the gateway ran in a third process, alone
    for g in ("hd", "ol", "bi"):
        a, b = one.result[f"{g}:spikes"], two.result[f"{g}:spikes"]
        assert len(a.spike_steps) > 100, g  # not vacuous
        np.testing.assert_array_equal(a.spike_steps, b.spike_steps, err_msg=g)
        np.testing.assert_array_equal(a.spike_ids, b.spike_ids, err_msg=g)
    np.testing.assert_array_equal(one.result["place->map:w"].values, two.result["place->map:w"].values)
    assert one.metrics["heading_error_mean_deg"] == two.metrics["heading_error_mean_deg"]
    # the input checks of the gateway that ran (in its own process: counted there, sent with its result)
    assert two.metrics["gateway"] == one.metrics["gateway"] and one.metrics["gateway"]["depth_nan_rays"] > 0


def test_realtime_pacing_follows_the_clock_and_changes_nothing():
    free = run_slam("2", 0, 1.2, correct_after_s=0.3)
    done = [0]  # the last step of each block the one process stepped
    paced = run_slam("2", 0, 1.2, correct_after_s=0.3, realtime=True, on_step=done.append)
    assert paced.wall_s >= 1.2 * 0.98  # one step per millisecond of wall clock, no faster
    assert free.metrics["gateway"]["realtime_lag_max_ms"] == 0  # not paced: nothing measured
    assert paced.metrics["gateway"]["realtime_lag_end_ms"] < 100
    # paced, the gateway and the network still take blocks (fused) of at most 10 ms of steps; the weight
    # probe, sampled every 12 steps, cuts every other one to 2
    assert done[-1] == 1200 and set(np.diff(done)) == {10, 2}, done
    done = [0]  # blocks of 4 ms asked for, cut by the weight probe sampled every 5 steps
    run_slam("2", 0, 0.5, correct_after_s=0.3, realtime=True, on_step=done.append, block_s=0.004)
    assert done[-1] == 500 and set(np.diff(done)) == {4, 1}, done

    # a mesh slower than real time (here 3 ms a step over 300 steps) ends ~0.6 s behind the clock
    def slow_mesh(t, last=[0]):  # noqa: B006 (the steps of the block just stepped, at 3 ms each)
        time.sleep(0.003 * (t - last[0]))
        last[0] = t

    slow = run_slam("2", 0, 0.3, correct_after_s=0.3, realtime=True, on_step=slow_mesh)
    g = slow.metrics["gateway"]
    assert 500 < g["realtime_lag_end_ms"] <= g["realtime_lag_max_ms"] and lag_line(g).startswith("behind real time")
    assert lag_line(paced.metrics["gateway"]).startswith("kept real time")
    for g in ("hd", "ol", "bi"):
        np.testing.assert_array_equal(free.result[f"{g}:spikes"].spike_steps, paced.result[f"{g}:spikes"].spike_steps)
        np.testing.assert_array_equal(free.result[f"{g}:spikes"].spike_ids, paced.result[f"{g}:spikes"].spike_ids)


def test_a_paced_run_steps_on_one_thread_unless_told(monkeypatch):
    """Paced by the clock, a second thread would only spin between blocks (docs/ros.md, "Pacing")."""
    import nets.slam.run as run_module

    seen, real = [], run_module.run_local
    monkeypatch.setattr(run_module, "run_local", lambda *a, **kw: seen.append(kw["threads"]) or real(*a, **kw))
    for kw in ({"realtime": True}, {"realtime": True, "threads": 2}, {}):
        run_slam("2", 0, 0.2, correct_after_s=0.1, **kw)
    assert seen == [1, 2, None]


def test_realtime_on_workers_is_paced_by_a_gateway_process(tmp_path, capsys):
    """A plain mesh run ships the gateway's spikes with the job and has no clock, so realtime there needs the
    gateway's own process; the library refuses the combination, the command switches it on and is paced."""
    with pytest.raises(ValueError, match="realtime on worker processes needs gateway_process"):
        run_slam("2", 0, 0.5, workers=2, realtime=True)
    assert main(["slam", "--duration", "1.5", "--workers", "2", "--realtime", "--quiet", "--out", str(tmp_path)]) == 0
    assert "pacing the mesh" in capsys.readouterr().err
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["steps"] == 1500 and m["wall_s"] >= 1.5 * 0.98, m  # one step per millisecond, no faster


def test_a_lost_worker_ends_the_command_in_one_message_and_keeps_the_trace(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-c", "import sys; from neuromesh.cli import main; sys.exit(main())", "slam",
           "--duration", "60", "--workers", "2", "--trace", "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while not ((out / "worker-1.log").exists() and b"stepping" in (out / "worker-1.log").read_bytes()):
            assert proc.poll() is None and time.monotonic() < deadline, "the mesh never stepped"
            time.sleep(0.05)
        time.sleep(1.0)
        os.kill(json.loads((out / "mesh.json").read_text())["pids"]["1"], signal.SIGKILL)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    err = err.decode()
    assert proc.returncode == 1 and "Traceback" not in err, err[-3000:]
    assert "neuromesh slam: run " in err and "worker 1 " in err and "lost" in err, err[-3000:]
    assert f"the trace up to the failure is in {out}" in err
    tr = trace.open(out)
    assert tr.status == "failed" and 0 < tr.end_step < 60000
    steps, _ = tr.spikes("hd")
    assert len(steps) > 0 and steps.max() <= tr.end_step


def test_more_workers_than_cores_is_refused_before_any_process_starts(tmp_path, capsys):
    assert main(["slam", "--workers", "30", "--duration", "1", "--quiet", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--workers 30: cannot place 30 workers on 25 cores" in err and "Traceback" not in err, err
    assert not (tmp_path / "metrics.json").exists()


def test_the_gateway_process_encodes_the_blocks_it_is_given(tmp_path, monkeypatch):
    """block_s travels to the gateway's process with the rest of its spec (--block-ms on a mesh)."""
    from nets.slam.gateway_process import ENV, GatewaySpec, factory
    from nets.slam.net.build import build_slam_network
    from nets.slam.net.params import SlamParams
    from nets.slam.world.sim import SimConfig, simulate
    from neuromesh.flat import flatten
    from neuromesh.mapping import map_network

    simulate("2", SimConfig(duration=1.0), seed=0).save(tmp_path / "r.npz")
    p = SlamParams()
    spec = GatewaySpec(GatewaySpec.params_dict(p), True, 0, 1000, 0.0, 0.0, 500, realtime=True, block_s=0.004,
                       recording=str(tmp_path / "r.npz"))  # fmt: skip
    monkeypatch.setenv(ENV, spec.to_env()[ENV])
    src = factory(map_network(flatten(build_slam_network(p))))
    assert src.realtime and src.max_block == 4
