"""The one mechanism behind Ctrl-C handling: a handler for a block, restored after; ignored stays ignored."""

import os
import signal
import subprocess
import sys
import threading

import pytest

from neuromesh.runtime.signals import handling, once_then_interrupt


def test_a_handler_for_the_block_then_the_old_one_again():
    got = []
    before = signal.getsignal(signal.SIGINT)
    with handling(got.append):
        os.kill(os.getpid(), signal.SIGINT)
    assert got == [signal.SIGINT] and signal.getsignal(signal.SIGINT) is before


def test_an_ignored_signal_stays_ignored():
    got = []
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with handling(got.append):
            os.kill(os.getpid(), signal.SIGINT)
        assert got == [] and signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, old)


def test_off_the_main_thread_nothing_changes():
    """signal.signal raises there; a run started from a thread must still run."""
    errors, before = [], signal.getsignal(signal.SIGINT)

    def body():
        try:
            with handling(lambda s: None):
                pass
        except Exception as e:  # noqa: BLE001 - the test reports whatever it was
            errors.append(e)

    t = threading.Thread(target=body)
    t.start()
    t.join()
    assert errors == [] and signal.getsignal(signal.SIGINT) is before


def test_the_second_signal_interrupts():
    first = []
    h = once_then_interrupt(first.append)
    h(signal.SIGTERM)
    assert first == [signal.SIGTERM]
    with pytest.raises(KeyboardInterrupt):
        h(signal.SIGINT)


HAMMER = """
import os, queue, signal, sys, threading, time
from neuromesh.runtime.signals import event_queue
sys.setswitchinterval(1e-4)
events, n = event_queue(), 200
signal.signal(signal.SIGUSR1, lambda s, f: events.put("signal"))

def send():
    for _ in range(n):
        os.kill(os.getpid(), signal.SIGUSR1)
        time.sleep(0.0005)
    events.put("done")

threading.Thread(target=send, daemon=True).start()
got = []
while not got or got[-1] != "done":  # the main thread is inside the queue's get nearly all the time
    try:
        got.append(events.get_nowait())
    except queue.Empty:
        pass
print(len(got) - 1)  # signals that arrive before the handler ran for the last one are merged: <= n
"""


def test_a_signal_handler_can_put_while_the_main_thread_is_inside_get():
    """The launcher's watch loop takes events from the queue its SIGINT handler puts into. With
    queue.Queue this script hangs within its 200 signals (the handler waits for the lock of the get it
    interrupted), 5 times of 5 on this machine; a hang fails the test by its timeout, not the suite."""
    r = subprocess.run([sys.executable, "-c", HAMMER], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and 100 <= int(r.stdout) <= 200, r.stderr[-2000:]
