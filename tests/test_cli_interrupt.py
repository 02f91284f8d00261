"""Ctrl-C during a one-process run: one line, exit 130, and the trace it was writing closed and marked."""

import os
import signal
import subprocess
import sys
import threading

from neuromesh import trace


def test_ctrl_c_closes_the_trace_and_says_so(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-c", "import sys; from neuromesh.cli import main; sys.exit(main())", "slam",
           "--duration", "300", "--trace", "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    err, stepping = [], threading.Event()

    def read():
        while ch := proc.stderr.read(1):
            err.append(ch)
            if "steps/s" in "".join(err[-8:]):  # the second progress report: stepping for a while
                stepping.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert stepping.wait(120), "".join(err)
        os.kill(proc.pid, signal.SIGINT)
        assert proc.wait(60) == 130
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(10)
    text = "".join(err)
    assert "Traceback" not in text and text.rstrip().endswith("neuromesh slam: interrupted"), text[-2000:]
    tr = trace.open(out)
    assert tr.status == "failed" and tr.manifest["error"] == "interrupted (Ctrl-C)"
    assert all(f.closed for f in tr.files) and 500 <= tr.end_step < 300_000
    steps, _ = tr.spikes("hd")
    assert steps.size > 0 and steps.max() <= tr.end_step
