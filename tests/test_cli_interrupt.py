"""Ctrl-C during a one-process SLAM run: the first ends it early, scored and written as usual (a live
robot session keeps what it ran); a second aborts with one line and exit 130. Either way the trace it
was writing is closed and its manifest says how it ended."""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np

from neuromesh import trace


def _start(out, *extra):
    cmd = [sys.executable, "-c", "import sys; from neuromesh.cli import main; sys.exit(main())", "slam",
           "--duration", "300", "--trace", "--out", str(out), *extra]  # fmt: skip
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    err, stepping = [], threading.Event()

    def read():
        while ch := proc.stderr.read(1):
            err.append(ch)
            if "steps/s" in "".join(err[-8:]):  # the second progress report: stepping for a while
                stepping.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    assert stepping.wait(120), "".join(err)
    return proc, err, reader


def test_ctrl_c_ends_the_run_early_and_keeps_it(tmp_path):
    out = tmp_path / "run"
    proc, err, reader = _start(out)
    try:
        os.kill(proc.pid, signal.SIGINT)
        assert proc.wait(120) == 0, "".join(err)[-2000:]
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(10)
    text = "".join(err)
    assert "Traceback" not in text and "stopped early (Ctrl-C)" in text, text[-2000:]
    m = json.loads((out / "metrics.json").read_text())
    assert 1000 <= m["steps"] < 300_000 and m["heading_error_mean_deg"] < 10
    assert (out / "heading.png").exists()
    tr = trace.open(out)
    assert tr.status == "stopped" and tr.end_step == m["steps"] and all(f.closed for f in tr.files)
    steps, _ = tr.spikes("hd")
    assert steps.size > 0 and steps.max() <= tr.end_step


def test_a_second_ctrl_c_aborts_in_one_line(tmp_path):
    out = tmp_path / "run"
    proc, err, reader = _start(out)
    try:
        os.kill(proc.pid, signal.SIGINT)
        # the second once the first was seen: two SIGINTs that arrive while a compiled block runs reach
        # Python as one (its handler runs between bytecodes), and a slow machine's blocks last ~0.2 s
        deadline = time.monotonic() + 60
        while "Ctrl-C again to abort" not in "".join(err) and time.monotonic() < deadline:
            time.sleep(0.005)
        os.kill(proc.pid, signal.SIGINT)
        rc = proc.wait(120)
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(10)
    text = "".join(err)
    assert rc == 130 and "Traceback" not in text and text.rstrip().endswith("neuromesh slam: interrupted"), text
    tr = trace.open(out)  # closed on the way out, stopped or interrupted depending on where the second one hit
    assert tr.status in ("stopped", "failed") and all(f.closed for f in tr.files)


def test_ctrl_c_on_a_mesh_keeps_what_every_worker_ran(tmp_path):
    """Ctrl-C in a terminal reaches the launcher and its workers (one process group): the launcher aborts
    the mesh, every worker reports what it completed, and the run is scored and written up to the last
    step they all completed, as in one process."""
    out = tmp_path / "mesh"
    cmd = [sys.executable, "-c", "import sys; from neuromesh.cli import main; sys.exit(main())", "slam",
           "--duration", "40", "--workers", "2", "--trace", "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, start_new_session=True)
    err, stepping = [], threading.Event()

    def read():
        while ch := proc.stderr.read(1):
            err.append(ch)
            if "".join(err).count("steps/s") >= 2:
                stepping.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert stepping.wait(180), "".join(err)
        os.killpg(proc.pid, signal.SIGINT)
        assert proc.wait(120) == 0, "".join(err)[-2000:]
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    reader.join(10)
    text = "".join(err)
    assert "Traceback" not in text and "stopped early (Ctrl-C)" in text, text[-2000:]
    m = json.loads((out / "metrics.json").read_text())
    assert 500 <= m["steps"] < 40_000 and np.isfinite(m["heading_error_mean_deg"])
    assert (out / "heading.png").exists() and (out / "raster.png").exists()
    tr = trace.open(out)  # the mesh's record: aborted at the launcher, complete up to where every worker got
    assert tr.status == "failed" and "interrupted by SIGINT" in tr.manifest["error"]
    assert tr.end_step >= m["steps"] and all(f.closed for f in tr.files)


def test_after_an_abort_only_asyncio_s_unraisable_exceptions_are_dropped():
    """A second Ctrl-C that lands while the event loop closes leaves it half closed; at exit its __del__
    raised "Invalid file descriptor: -1" under the one line (seen once in CI). Only asyncio's are dropped."""
    import asyncio
    import types

    from neuromesh.cli import _quiet_asyncio

    seen = []
    hook = _quiet_asyncio(seen.append)
    loop_del = types.SimpleNamespace(object=asyncio.BaseEventLoop.__del__, exc_value=ValueError("fd -1"))
    other = types.SimpleNamespace(object=test_ctrl_c_ends_the_run_early_and_keeps_it, exc_value=ValueError("x"))
    hook(loop_del)
    hook(other)
    assert seen == [other]
