"""Control messages (the job, results, commands) refuse malformed input by field, with ControlError."""

from __future__ import annotations

import hashlib

import msgpack
import numpy as np
import pytest

from neuromesh import netfile
from neuromesh.transport.control import ControlError, Job, WorkerResult, command, parse_command
from tests.netgen import random_network


def _job() -> Job:
    net, sched, steps = random_network(4)
    nb = netfile.to_bytes(net)
    return Job(run="r1", n_workers=2, steps=steps, network=nb, network_hash=hashlib.sha256(nb).hexdigest(),
               placement=[0, 1, 0], inputs=sched.gids_by_step(net, steps))  # fmt: skip


def _with(job: Job, **fields) -> bytes:
    d = msgpack.unpackb(job.encode(), strict_map_key=False)
    d.update(fields)
    return msgpack.packb(d, use_bin_type=True)


def test_a_job_round_trips():
    job = _job()
    got = Job.decode(job.encode())
    assert (got.run, got.n_workers, got.steps, got.network, got.placement) == (
        job.run, job.n_workers, job.steps, job.network, job.placement)  # fmt: skip
    assert all(np.array_equal(a, b) for a, b in zip(got.inputs, job.inputs, strict=True))


@pytest.mark.parametrize(
    "fields, msg",
    [
        (dict(n_workers={}), r"n_workers must be int, got dict"),
        (dict(steps=[1, 2]), r"steps must be int, got list"),
        (dict(run=7), r"run must be str, got int"),
        (dict(network=None), r"network must be bytes, got NoneType"),
        (dict(barrier_only=1), r"barrier_only must be bool, got int"),
        (dict(source_worker=True), r"source_worker must be int, got bool"),
        (dict(step_timeout_s=None), r"step_timeout_s must be int or float, got NoneType"),
        (dict(step_timeout_s=float("nan")), r"step_timeout_s must be a positive number"),
        (dict(barrier_timeout_s=0), r"barrier_timeout_s must be a positive number, got 0"),
        (dict(barrier_timeout_s="600"), r"barrier_timeout_s must be int or float, got str"),
        (dict(source=1.5), r"source must be str or null, got float"),
        (dict(n_workers=0), r"out of range"),
        (dict(source_worker=2), r"out of range"),
        (dict(placement=[0, 2, 0]), r"placement must list a worker in \[0, 2\)"),
        (dict(limits={"max_cx": 1, "bogus": 2}), r"job: limits: .*bogus"),
        (dict(extra=1), r"unknown field 'extra'"),
        (dict(version=True), r"version must be 2"),
        (dict(network_hash="0" * 64), r"does not match its sha256"),
    ],
)
def test_a_malformed_job_names_the_field(fields, msg):
    with pytest.raises(ControlError, match=msg):
        Job.decode(_with(_job(), **fields))


def test_only_control_errors_escape_any_mutated_job():
    """Every field replaced, in turn, by values of every other shape: a job decodes or is refused, never
    fails some other way (a worker maps ControlError to a clean 'no job' exit)."""
    job = _job()
    odd = [None, -1, 2**40, 1.5, float("nan"), "x", [], {}, b"\x00", True, [1, "a"], {"a": 1}]
    fields = msgpack.unpackb(job.encode(), strict_map_key=False)
    refused = 0
    for name in fields:
        for v in odd:
            try:
                Job.decode(_with(job, **{name: v}))
            except ControlError:
                refused += 1
    assert refused > len(fields) * len(odd) // 2


def test_results_and_commands_refuse_garbage():
    good = WorkerResult(1, True, None, 5, [], np.zeros((3, 8), np.int64), 10, {"pid": 1})
    got = WorkerResult.decode(good.encode())
    assert (got.worker, got.ok, got.last_step, got.stats) == (1, True, 5, {"pid": 1})
    idle = WorkerResult(0, False, "stopped", -1, [], np.zeros((3, 8), np.int64))  # a source that never stepped
    assert WorkerResult.decode(idle.encode()).last_step == -1
    d = msgpack.unpackb(good.encode(), strict_map_key=False)
    for field, v, msg in (("worker", True, "worker must be int, got bool"), ("ok", [1], "ok must be bool"),
                          ("error", {}, "error must be str or null"), ("last_step", -2, "last_step >= -1"),
                          ("parts", 3, "parts must be list"), ("nope", 1, "unknown field 'nope'"),
                          ("stats", {"wall_s": "1.5"}, "stats wall_s must be a number, got str"),
                          ("stats", {"cpu_s": True}, "stats cpu_s must be a number, got bool"),
                          ("stats", {"host": b"\x00"}, "stats cannot be written to mesh.json")):  # fmt: skip
        with pytest.raises(ControlError, match=f"result of worker .*{msg}"):
            WorkerResult.decode(msgpack.packb(d | {field: v}, use_bin_type=True))
    assert parse_command(command("abort", "why")) == ("abort", "why")
    for bad in (b"\xc1", msgpack.packb({"cmd": "reboot"}), msgpack.packb([1, 2])):
        with pytest.raises(ControlError):
            parse_command(bad)
