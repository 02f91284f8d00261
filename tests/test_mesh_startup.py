"""Starting a mesh: a worker slow to build its actors is waited for, one that never arrives or is stuck
building fails the run once, by name, in bounded time, and says where it was.

The launcher's two deadlines (startup: until a worker has the job; ready: until it has built its actors)
are what keep a first run after an install, whose first worker compiles the kernels for a minute or
more, from failing as 'did not join'.
"""

import time

import pytest

from neuromesh.runtime.launcher import MeshError, run_processes
from tests.meshutil import processes_of
from tests.test_engine_vs_reference import assert_matches_reference
from tests.test_mesh_equivalence import _setup

SLOW = "tests.meshutil:slow_seed4_source"  # worker 0 hosts the source: it sleeps in its build
# long enough for a worker that is not held up to get the job (~1.3 s here; a slow phase of the VM and a
# busy machine take a few times that), short enough for the tests to be quick
STARTUP_S = 8.0


def test_a_worker_building_longer_than_the_startup_timeout_is_waited_for():
    net, sched, steps, limits = _setup(4)
    r = run_processes(net, steps, workers=2, source=SLOW, limits=limits, startup_timeout_s=STARTUP_S,
                      env={"NEUROMESH_TEST_BUILD_S": str(STARTUP_S + 3)})  # fmt: skip
    assert r.ok and r.steps == steps
    assert_matches_reference(net, sched, steps, r)


def test_a_worker_that_never_arrives_fails_the_run_once_by_name():
    net, _, steps, limits = _setup(4)
    t0 = time.monotonic()
    with pytest.raises(MeshError) as e:  # worker 1 is nobody's to start
        run_processes(net, steps, workers=2, spawn=[0], limits=limits, startup_timeout_s=STARTUP_S, lease_ms=1000)
    took = time.monotonic() - t0
    errors = e.value.result.errors
    assert errors[0].startswith("worker 1 did not get the job of run") and f"within {STARTUP_S} s" in errors[0], errors
    assert [x for x in errors if x.startswith("worker 1")] == errors[:1], errors  # once, not at every turn
    assert errors[1:] == [f"worker 0: stopped by the launcher: {errors[0]}; last completed step here: -1"], errors
    assert took < STARTUP_S + 15, f"{took:.1f} s"
    assert processes_of(e.value.result.run_id) == []


def test_a_worker_stuck_building_is_given_up_with_its_stack():
    net, _, steps, limits = _setup(4)
    t0 = time.monotonic()
    with pytest.raises(MeshError) as e:
        run_processes(net, steps, workers=2, source=SLOW, limits=limits, startup_timeout_s=STARTUP_S,
                      ready_timeout_s=3.0, lease_ms=1000, env={"NEUROMESH_TEST_BUILD_S": "300"})  # fmt: skip
    took = time.monotonic() - t0
    first = e.value.result.errors[0]
    assert first.startswith("worker 0 got the job of run") and "not ready within 3.0 s more" in first, first
    assert "in slow_seed4_source" in first, first  # its stack, from its log: where it was stuck
    assert took < STARTUP_S + 30, f"{took:.1f} s"
    assert processes_of(e.value.result.run_id) == []  # killed after the grace


@pytest.mark.parametrize("name", ["step_timeout_s", "startup_timeout_s", "ready_timeout_s"])
@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), float("inf"), True, "60"])
def test_a_timeout_that_is_not_a_positive_number_is_refused_before_any_worker_starts(name, bad):
    net, _, steps, limits = _setup(4)
    with pytest.raises(ValueError, match=f"{name} must be a positive number of seconds, got"):
        run_processes(net, steps, workers=2, limits=limits, **{name: bad})
