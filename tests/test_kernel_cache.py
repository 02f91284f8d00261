"""numba's on-disk cache across processes, in the order that once made the SLAM demo segfault.

Process 1 steps B1 one core per batch, one step at a time: it compiles and caches kernel.step, which
calls the parallel _parts (a batch on two parts). Process 2 runs B1 as one batch on two parts in fused
blocks: it loads step and _parts from the cache and compiles run_block, a new caller of them. numba
caches that run_block without the hook that starts its thread pool (issue #8578), so process 3, which
loads only run_block, called into a pool never started and died of SIGSEGV, until kernel.py started
the pool at import. Real processes and a private cache directory, so the order is the test's and not
that of whatever ran before.
"""

import os
import subprocess
import sys

CHILD = """
import sys
from neuromesh.bench.workloads import build
from neuromesh.runtime.local import run_local
net, sched, _ = build("B1", steps=20)
r = run_local(net, 20, schedule=sched, batching=sys.argv[1], threads=2)
print(r.counters.sum(axis=0).tolist())
"""


def test_a_caller_compiled_against_cached_kernels_runs_in_a_fresh_process(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"))
    env.pop("NUMBA_NUM_THREADS", None)
    out = []
    for batching in ("core", "worker", "worker"):
        p = subprocess.run([sys.executable, "-c", CHILD, batching], env=env, capture_output=True, text=True,
                           timeout=600)  # fmt: skip
        assert p.returncode == 0, f"{batching}: exit {p.returncode}\n{p.stderr[-2000:]}"
        out.append(p.stdout.split())
    assert out[0] == out[1] == out[2]  # the same counters whichever kernels ran and whence they came
    assert len(list((tmp_path / "numba-cache").rglob("kernel.run_block-*.nbc"))) == 1
