"""The one mechanism behind Ctrl-C handling: a handler for a block, restored after; ignored stays ignored."""

import os
import signal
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
