"""The delayed loopback link of the gateway bench (neuromesh/bench/delay_link.py), and the bench itself:
a mesh whose input source sits across a slow link gives the spikes of one process."""

import json
import socket
import threading
import time

import pytest

from neuromesh.bench.delay_link import DelayLink
from neuromesh.bench.workloads import build
from neuromesh.cli import main
from neuromesh.mapping import CoreLimits
from neuromesh.runtime.local import run_local


def _echo_server() -> tuple[socket.socket, int]:
    srv = socket.create_server(("127.0.0.1", 0))

    def serve():
        conn, _ = srv.accept()
        with conn:
            while data := conn.recv(65536):
                conn.sendall(data)

    threading.Thread(target=serve, daemon=True).start()
    return srv, srv.getsockname()[1]


def _round_trip(link: DelayLink, payload: bytes) -> tuple[bytes, float]:
    with socket.create_connection(("127.0.0.1", link.port)) as c:
        t0 = time.monotonic()
        c.sendall(payload)
        got = b""
        while len(got) < len(payload):
            got += c.recv(65536)
        return got, time.monotonic() - t0


@pytest.mark.parametrize("delay_s, back_s, least", [(0.05, None, 0.1), (0.0, 0.08, 0.08), (0.08, 0.0, 0.08)])
def test_the_link_holds_every_byte_for_its_delay_each_way_in_order(delay_s, back_s, least):
    srv, port = _echo_server()
    payload = bytes(range(256)) * 1000  # several chunks
    with srv, DelayLink(("127.0.0.1", port), delay_s, back_s) as link:
        got, rtt = _round_trip(link, payload)
    assert got == payload
    assert rtt >= least  # held on the way there and on the way back (a lower bound by construction)
    assert link.bytes == 2 * len(payload)


def test_a_negative_delay_is_refused_by_name():
    with pytest.raises(ValueError, match=r"back_s must be >= 0, got -0.1"):
        DelayLink(("127.0.0.1", 1), 0.0, -0.1)


def test_the_gateway_bench_runs_the_source_across_the_link_with_the_spikes_of_one_process(tmp_path, capsys):
    out = tmp_path / "link.json"
    steps = 600
    assert main(["bench", "--workload", "B3", "--steps", str(steps), "--workers", "1", "--gateway-delay-ms", "0,4",
                 "--json", str(out)]) == 0  # fmt: skip
    doc = json.loads(out.read_text())
    entries = doc["workloads"]
    assert [e["gateway_delay_ms"] for e in entries] == [0, 4]
    assert entries[1]["lead_bound_steps_per_s"] == entries[1]["source_lead_steps"] / 0.008
    net, sched, _ = build("B3", steps)
    ref = run_local(net, steps, schedule=sched, limits=CoreLimits(max_cx=1024))
    for e in entries:
        assert e["processes"] == 2 and e["steps"] == steps
        # the source's envelopes (one a step to the one worker) and the worker's tokens (every 16th step)
        assert e["envelopes_per_step"] == round((steps + steps // 16 + 1) / steps, 2)
        assert 0 < e["messages_per_step"] <= e["envelopes_per_step"]
        assert (e["spikes"], e["syn_events"]) == (int(ref.counters[:, 0].sum()), int(ref.counters[:, 1].sum()))
    assert "4 ms one way" in capsys.readouterr().err


def test_the_gateway_bench_wants_one_worker_count(tmp_path, capsys):
    assert main(["bench", "--workload", "B3", "--workers", "1,2", "--gateway-delay-ms", "1",
                 "--json", str(tmp_path / "x.json")]) == 2  # fmt: skip
    assert "--gateway-delay-ms needs --workers N" in capsys.readouterr().err
