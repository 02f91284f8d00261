"""compile_lock: a second process waits until the first leaves the lock (real processes), so only one of
them writes numba's cache at a time."""

import subprocess
import sys
import time

from neuromesh.runtime.compile_lock import lock_path

HOLD = """
import sys, time
from neuromesh.runtime.compile_lock import compile_lock
with compile_lock():
    print("in", time.time(), flush=True)
    time.sleep(float(sys.argv[1]))
    print("out", time.time(), flush=True)
"""


def test_a_second_process_waits_for_the_first():
    first = subprocess.Popen([sys.executable, "-c", HOLD, "1.5"], stdout=subprocess.PIPE, text=True)
    assert first.stdout.readline().startswith("in")  # the first holds the lock now
    t_start = time.time()
    second = subprocess.Popen([sys.executable, "-c", HOLD, "0"], stdout=subprocess.PIPE, text=True)
    out_first = float(first.communicate(timeout=30)[0].split()[1])
    lines = second.communicate(timeout=30)[0].split()
    in_second = float(lines[1])
    assert first.returncode == 0 and second.returncode == 0
    assert in_second >= out_first > t_start  # it entered only once the first had left
    assert lock_path().exists()
