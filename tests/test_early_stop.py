"""EarlyStop: a run asked to end early stops at one step every actor reaches, with exactly the spikes and
counters of a run that long, fused blocks and per-step actors alike, and a trace that says 'stopped'."""

import numpy as np
import pytest

from neuromesh import trace
from neuromesh.runtime.actor import EarlyStop
from neuromesh.runtime.local import run_local
from tests.meshutil import CHAIN_LIMITS, chain_net


@pytest.mark.parametrize("batching", ["worker", "core"])  # one fused batch; three per-step actors
def test_a_stopped_run_equals_a_shorter_one(tmp_path, batching):
    net = chain_net()
    stop = EarlyStop()
    r = run_local(net, 5000, limits=CHAIN_LIMITS, batching=batching, stop=stop, trace_dir=tmp_path / "run",
                  on_step=lambda t: stop.request() if t >= 1000 else None)  # fmt: skip
    assert 1000 < r.steps < 5000 and r.steps == stop.at
    ref = run_local(net, r.steps, limits=CHAIN_LIMITS, batching=batching)
    assert sum(r[f"g{k}:spikes"].spike_steps.size for k in range(3)) > 100
    for k in range(3):
        a, b = r[f"g{k}:spikes"], ref[f"g{k}:spikes"]
        np.testing.assert_array_equal(a.spike_steps, b.spike_steps)
        np.testing.assert_array_equal(a.spike_ids, b.spike_ids)
    np.testing.assert_array_equal(r.counters, ref.counters)
    tr = trace.open(tmp_path / "run")
    assert tr.status == "stopped" and tr.end_step == r.steps and tr.manifest["last_step"] == r.steps


def test_not_asked_it_runs_to_the_end():
    stop = EarlyStop()
    r = run_local(chain_net(), 300, limits=CHAIN_LIMITS, stop=stop)
    assert r.steps == 300 and stop.at is None
