"""The benchmark command and its yardstick, the plain numpy loop of peers.md (bench/numpy_ref.py).

The numpy loop is an independent implementation of the workloads' arithmetic (whole-network arrays,
a CSR gather and a bincount per step), so its spikes must equal the engine's neuron by neuron."""

import json

import pytest

from neuromesh.bench.numpy_ref import run_numpy
from neuromesh.bench.workloads import build
from neuromesh.cli import main
from neuromesh.mapping import CoreLimits
from neuromesh.runtime.local import run_local


@pytest.mark.parametrize("name, steps, groups", [("B1", 1500, 1), ("B1", 600, 3), ("B3", 4000, 1)])
def test_the_numpy_loop_fires_the_same_neurons_as_the_engine(name, steps, groups):
    net, sched, steps = build(name, steps)
    ref = run_numpy(net, sched, steps)
    probe = net.probe("lif")
    limits = CoreLimits(max_cx=1000)
    n_cores = run_local(net, 0, schedule=sched, limits=limits).mapping.n_cores
    groups_of_core = [c * groups // n_cores for c in range(n_cores)]
    r = run_local(net, steps, schedule=sched, limits=limits, worker_of_core=groups_of_core)
    d = r.probes[probe]
    base = net.groups["lif"].base
    engine = sorted(zip(d.spike_steps.tolist(), d.spike_ids.tolist(), strict=True))
    numpy_loop = sorted((t, int(g) - base) for t, fired in enumerate(ref.spikes, start=1) for g in fired)
    assert len(engine) > steps // 10  # the workload is active
    assert engine == numpy_loop
    assert int(r.counters[:, 1].sum()) == ref.syn_events


def test_the_numpy_loop_refuses_what_it_does_not_model():
    net, sched, steps = build("B3", 10)
    net.connect("lif", "lif", w=2, kind="one_to_one", delay=3, name="late")
    with pytest.raises(ValueError, match="delay 0"):
        run_numpy(net, sched, steps)


def test_bench_writes_the_engine_and_the_numpy_loop_side_by_side(tmp_path, capsys):
    out = tmp_path / "b3.json"
    assert main(["bench", "--workload", "B3", "--steps", "3000", "--json", str(out)]) == 0
    (w,) = json.loads(out.read_text())["workloads"]
    assert (w["name"], w["steps"], w["workers"]) == ("B3", 3000, 1)
    ref = w["numpy_ref"]
    assert (ref["spikes"], ref["syn_events"]) == (w["spikes"], w["syn_events"]) and w["spikes"] > 0
    assert w["syn_events_per_s"] == pytest.approx(w["syn_events"] / w["wall_s"], rel=0.05)  # wall_s is rounded
    assert w["vs_numpy_ref"] == pytest.approx(w["steps_per_s"] / ref["steps_per_s"], rel=1e-2)
    assert 0 < w["bytes_per_synapse"] < 64
    assert "same spikes and events" in capsys.readouterr().err
    assert main(["bench", "--workload", "B3", "--steps", "500", "--no-baseline", "--json", str(out)]) == 0
    assert "numpy_ref" not in json.loads(out.read_text())["workloads"][0]


def test_bench_threads_list_measures_each_count_beside_one_numpy_loop(tmp_path, capsys):
    """--threads 1,2: one entry per count, same spikes and events (parts change nothing), the numpy loop
    once, beside the first, and every entry's ratio against it."""
    out = tmp_path / "b1.json"
    assert main(["bench", "--workload", "B1", "--steps", "300", "--threads", "1,2", "--json", str(out)]) == 0
    a, b = json.loads(out.read_text())["workloads"]
    assert (a["threads"], b["threads"]) == (1, 2)
    assert (a["spikes"], a["syn_events"]) == (b["spikes"], b["syn_events"]) and a["spikes"] > 0
    assert "numpy_ref" in a and "numpy_ref" not in b
    assert b["vs_numpy_ref"] == pytest.approx(b["steps_per_s"] / a["numpy_ref"]["steps_per_s"], rel=1e-2)
    with pytest.raises(SystemExit) as e:  # argparse's usage error
        main(["bench", "--workload", "B1", "--threads", "1,x", "--json", str(out)])
    assert e.value.code == 2 and "--threads: expected positive integers" in capsys.readouterr().err
