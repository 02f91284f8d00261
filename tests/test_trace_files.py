"""Trace files: frames, torn ends, corruption, and a reader that says where a file stops."""

import struct
import time

import numpy as np
import pytest

import neuromesh.trace as nt
from neuromesh.trace.frames import MAGIC, TraceFormatError, encode_frame, pack_array, scan, unpack_array
from tests.test_trace_util import assert_same_probes, traced_run

SEED = 4  # several groups, learning, 7 cores


def _frame_starts(data: bytes) -> list[int]:
    """Byte offsets of every frame (walking the length prefixes)."""
    pos, out = len(MAGIC), []
    while pos < len(data):
        out.append(pos)
        pos += 8 + struct.unpack_from("<I", data, pos)[0]
    assert pos == len(data)
    return out


def test_arrays_roundtrip_exactly():
    for a in (np.arange(5, dtype=np.int16), np.array([[2**40, -3]], np.int64), np.zeros((0, 3), np.int32),
              np.array([0.25, np.nan])):  # fmt: skip
        b = unpack_array(pack_array(a), "here")
        assert b.dtype == a.dtype and b.shape == a.shape
        np.testing.assert_array_equal(a, b)


def test_an_array_with_a_shape_that_is_not_sizes_is_refused():
    d = pack_array(np.arange(6).reshape(2, 3))
    for shape in (None, [-1], [2, -3], [True, 6], "23"):
        with pytest.raises(TraceFormatError, match=r"here: bad array \(shape must be a list of sizes"):
            unpack_array({**d, "shape": shape}, "here")


def test_every_cut_of_the_last_frame_is_a_torn_end():
    frames = [encode_frame({"kind": "x", "i": i, "pad": b"a" * i}) for i in range(3)]
    data = MAGIC + b"".join(frames)
    whole = len(data) - len(frames[-1])
    for cut in range(whole + 1, len(data)):
        s = scan(data[:cut], "f")
        assert [f["i"] for f in s.frames] == [0, 1] and s.torn_bytes == cut - whole
    assert scan(data, "f").torn_bytes == 0 and len(scan(data, "f").frames) == 3
    assert scan(MAGIC[:5], "f").torn_bytes == 5  # killed while writing the magic


def test_a_bad_frame_in_the_middle_is_corruption_not_a_torn_end():
    frames = [encode_frame({"kind": "x", "i": i}) for i in range(3)]
    data = bytearray(MAGIC + b"".join(frames))
    mid = len(MAGIC) + len(frames[0]) + 10
    data[mid] ^= 0xFF
    with pytest.raises(TraceFormatError, match=f"frame at byte {len(MAGIC) + len(frames[0])} fails its checksum"):
        scan(bytes(data), "f")
    # the same damage in the final frame is indistinguishable from a torn write: ignored and counted
    last = bytearray(MAGIC + b"".join(frames))
    last[-2] ^= 0xFF
    s = scan(bytes(last), "f")
    assert len(s.frames) == 2 and s.torn_bytes == len(frames[2])
    with pytest.raises(TraceFormatError, match="not a neuromesh trace file"):
        scan(b"PK\x03\x04 something else", "f")


@pytest.mark.parametrize("where", ["payload", "length", "crc"])
def test_truncated_file_reads_up_to_its_last_whole_frame(tmp_path, where):
    r, full = traced_run(tmp_path / "run", SEED, workers=2, flush_steps=5)
    path = tmp_path / "run" / "worker-1.nmtrace"
    data = path.read_bytes()
    starts = _frame_starts(data)
    k = len(starts) - 4  # cut inside a chunk frame some way before the end
    cut = starts[k] + {"length": 2, "crc": 6, "payload": 8 + (starts[k + 1] - starts[k] - 8) // 2}[where]
    path.write_bytes(data[:cut])
    t = nt.open(tmp_path / "run")
    info = t.files[1]
    assert info.torn_bytes == cut - starts[k] and not info.closed and info.frames == k
    assert not t.complete and t.files[0].closed
    assert t.end_step == info.last_step < r.steps
    assert "torn final frame" in info.describe() and f"through step {info.last_step}" in info.describe()
    assert_same_probes(t.probes, full.probes, upto=t.end_step)
    assert (t.counters.steps <= t.end_step).all()


def test_data_past_the_common_end_is_cut(tmp_path):
    """A file that stops early bounds the whole trace: no step is shown half-recorded."""
    r, full = traced_run(tmp_path / "run", SEED, workers=2, flush_steps=5)
    path = tmp_path / "run" / "worker-0.nmtrace"
    data = path.read_bytes()
    starts = _frame_starts(data)
    path.write_bytes(data[: starts[len(starts) // 2]])
    t = nt.open(tmp_path / "run")
    assert t.files[0].last_step < t.files[1].last_step == r.steps
    assert t.end_step == t.files[0].last_step
    assert_same_probes(t.probes, full.probes, upto=t.end_step)


def test_writer_refuses_to_overwrite_and_marks_a_clean_end(tmp_path):
    path = tmp_path / "w.nmtrace"
    with nt.TraceWriter(path, worker=0, run_id="r1", probes=[]) as w:
        pass
    frames = scan(path.read_bytes(), str(path)).frames
    assert [f["kind"] for f in frames] == ["header", "end"] and frames[0]["format"] == "neuromesh-trace"
    assert w.frames == 2
    with pytest.raises(FileExistsError):
        nt.TraceWriter(path, worker=0, run_id="r1", probes=[])


def test_files_of_another_run_are_refused(tmp_path):
    traced_run(tmp_path / "a", SEED)
    traced_run(tmp_path / "b", SEED)
    (tmp_path / "b" / "worker-0.nmtrace").write_bytes((tmp_path / "a" / "worker-0.nmtrace").read_bytes())
    with pytest.raises(TraceFormatError, match="belongs to run"):
        nt.open(tmp_path / "b")


def test_the_run_network_is_read_back_only_if_its_hash_matches(tmp_path, capsys):
    from neuromesh import netfile
    from neuromesh.cli import main
    from tests.test_trace_util import probed_network

    traced_run(tmp_path / "r", SEED)
    net = probed_network(SEED)[0]
    t = nt.open(tmp_path / "r")
    assert netfile.to_bytes(t.network()) == netfile.to_bytes(net)
    assert main(["trace", "info", str(tmp_path / "r")]) == 0
    assert "network file network.nmnet: sha256 matches the manifest" in capsys.readouterr().out
    other = probed_network(SEED + 1)[0]
    netfile.save(other, tmp_path / "r" / "network.nmnet")  # a valid file, but not this run's network
    with pytest.raises(nt.TraceError, match=r"network.nmnet: sha256 \w{12} is not the manifest's \w{12}"):
        t.network()
    assert main(["trace", "info", str(tmp_path / "r")]) == 0  # the traces themselves are still readable
    assert "was changed or corrupted after the run" in capsys.readouterr().out
    (tmp_path / "r" / "network.nmnet").unlink()
    with pytest.raises(nt.TraceError, match="cannot read the run's network file"):
        t.network()


def test_missing_worker_file_leaves_no_step_known(tmp_path):
    traced_run(tmp_path / "r", SEED, workers=2)
    (tmp_path / "r" / "worker-1.nmtrace").unlink()
    t = nt.open(tmp_path / "r")
    assert t.files[1].missing and t.end_step == 0 and not t.complete
    assert "worker-1.nmtrace is missing" in t.ends()[1]
    assert all(len(d.spike_steps) == 0 for d in t.probes.values())


def _chunk_spans(path) -> dict[int, list[tuple[int, int]]]:
    spans: dict[int, list] = {}
    for f in scan(path.read_bytes(), str(path)).frames:
        if f["kind"] == "chunk":
            spans.setdefault(f["actor"], []).append((f["t0"], f["t1"]))
    return spans


def test_chunks_are_cut_every_flush_steps(tmp_path):
    r, _ = traced_run(tmp_path / "r", SEED, flush_steps=5, flush_s=3600.0)
    spans = _chunk_spans(tmp_path / "r" / "worker-0.nmtrace")
    assert len(spans) == 2  # the cores' batch and the input source
    for s in spans.values():
        assert [b - a + 1 for a, b in s[:-1]] == [5] * (len(s) - 1) and 1 <= s[-1][1] - s[-1][0] + 1 <= 5
        assert all(s[k + 1][0] == s[k][1] + 1 for k in range(len(s) - 1))  # contiguous, in order
        assert s[-1][1] == r.steps


def test_chunks_are_cut_every_flush_s(tmp_path):
    """A slow run still hands its record to the OS at least every flush_s seconds."""
    traced_run(tmp_path / "r", SEED, steps=24, on_step=lambda t: time.sleep(0.02), flush_steps=10**6, flush_s=0.05)
    for s in _chunk_spans(tmp_path / "r" / "worker-0.nmtrace").values():
        # 0.05 s spans 3 steps of 0.02 s; the check runs once a step and the barrier lets an actor lead by one
        assert len(s) >= 5 and max(b - a + 1 for a, b in s) <= 5


def test_a_run_that_raises_is_marked_failed_and_keeps_its_record(tmp_path):
    def boom(t: int) -> None:
        if t == 12:
            raise RuntimeError("hook failed at 12")

    with pytest.raises(BaseExceptionGroup) as e:  # the actors' task group
        traced_run(tmp_path / "r", SEED, on_step=boom, flush_steps=5)
    assert e.group_contains(RuntimeError, match="hook failed at 12")
    t = nt.open(tmp_path / "r")
    assert t.status == "failed" and "hook failed at 12" in t.manifest["error"] and not t.complete
    assert t.manifest["ended"] is not None and t.manifest["last_step"] is None
    assert 10 <= t.end_step <= 12  # everything recorded before the failure was kept
    _, full = traced_run(tmp_path / "full", SEED)
    assert_same_probes(t.probes, full.probes, upto=t.end_step)
