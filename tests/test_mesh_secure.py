"""The secured mesh (deploy/secure: mutual TLS, user/password, ACL): rogue sessions can neither join a
running mesh nor put a spike into it, while an authorised observer can watch but not publish."""

import shutil
import subprocess
import threading
import time
from pathlib import Path

import msgpack
import numpy as np
import pytest
import zenoh

from neuromesh.runtime.launcher import run_processes
from neuromesh.runtime.local import run_local
from neuromesh.transport import keys
from neuromesh.transport.zenoh_config import mesh_config
from tests.meshutil import CHAIN_LIMITS, chain_net, processes_of

SCRIPT = Path(__file__).resolve().parents[1] / "deploy" / "secure" / "make-certs.sh"
STEPS = 4000


def _certs(out: Path) -> Path:
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed: cannot make the secured mesh's certificates")
    subprocess.run(["bash", str(SCRIPT), str(out)], check=True, capture_output=True)
    return out


def _try_join(cfg: zenoh.Config) -> str:
    """'refused' when zenoh cannot open the links, else what the session managed to do."""
    try:
        s = zenoh.open(cfg)
    except zenoh.ZError:
        return "refused"
    try:
        return f"joined {len(s.info.peers_zid())} peers"
    finally:
        s.close()


def test_rogues_cannot_join_or_inject_and_an_observer_only_watches(tmp_path):
    certs = _certs(tmp_path / "certs")
    other = _certs(tmp_path / "other")  # a CA the mesh does not trust
    wrong_pw = tmp_path / "wrong.json5"
    text = (certs / "member.json5").read_text()
    pw = next(
        line.split(":", 1)[1] for line in (certs / "users.txt").read_text().splitlines() if line.startswith("member:")
    )
    wrong_pw.write_text(text.replace(pw, "not-the-password"))
    net = chain_net()
    out: dict = {}

    def attack(info) -> None:
        def go():
            eps = [info.launcher, *info.workers.values()]
            strict = {"connect/timeout_ms": 1500, "connect/exit_on_failure": True}
            tls_only = {**strict, "transport/link/tls/root_ca_certificate": str(certs / "ca.pem")}
            rogues = {
                "plain tcp": mesh_config(connect=[ep.replace("tls/", "tcp/") for ep in eps], extra=strict),
                "tls, no certificate": mesh_config(connect=eps, extra=tls_only),
                "certificate of another CA": mesh_config(connect=eps, base=other / "member.json5", extra=strict),
                "member certificate, wrong password": mesh_config(connect=eps, base=wrong_pw, extra=strict),
            }
            tries = [
                threading.Thread(target=lambda k=k, c=c: out.__setitem__(k, _try_join(c))) for k, c in rogues.items()
            ]
            for t in tries:
                t.start()
            for t in tries:
                t.join()
            # the observer: admitted, hears the envelopes, but its puts are dropped by the members' ACL
            seen = []
            with zenoh.open(mesh_config(connect=eps, base=certs / "observer.json5")) as s:
                sub = s.declare_subscriber(keys.spikes(info.run_id, "*", "*"),
                                           lambda x: seen.append((str(x.key_expr), x.payload.to_bytes())))  # fmt: skip
                deadline = time.monotonic() + 20
                while not any(msgpack.unpackb(d)[4] for _, d in seen[-5:]) and time.monotonic() < deadline:
                    time.sleep(0.01)
                key, data = seen[-1]
                env = msgpack.unpackb(data)
                out["step at forgery"] = env[3]  # the mesh had got this far (and was still stepping)
                env[4] = [[dst, [2, pkt[1], pkt[2], b"", b"", b""]] for dst, pkt in env[4]]  # a well-formed forgery
                for _ in range(5):
                    s.put(key, msgpack.packb(env), congestion_control=zenoh.CongestionControl.BLOCK)
                    s.put(key, b"garbage", congestion_control=zenoh.CongestionControl.BLOCK)
                time.sleep(0.3)
                sub.undeclare()
            out["observer heard"] = len(seen)

        out["thread"] = threading.Thread(target=go, daemon=True)
        out["thread"].start()

    r = run_processes(net, STEPS, workers=3, limits=CHAIN_LIMITS, protocol="tls", config=certs / "member.json5",
                      on_ready=attack)  # fmt: skip
    out["thread"].join(60)
    for rogue in (
        "plain tcp",
        "tls, no certificate",
        "certificate of another CA",
        "member certificate, wrong password",
    ):
        assert out[rogue] == "refused", (rogue, out[rogue])
    assert out["observer heard"] > 0
    assert out["step at forgery"] < STEPS - 200  # the forgeries met a mesh that was still stepping
    assert all(not w["rejected"] for w in r.workers)  # nothing the observer put ever reached a worker
    ref = run_local(net, STEPS, limits=CHAIN_LIMITS)
    for name, d in ref.probes.items():
        np.testing.assert_array_equal(r[name].spike_steps, d.spike_steps, err_msg=name)
        np.testing.assert_array_equal(r[name].spike_ids, d.spike_ids, err_msg=name)
    assert all(ep.startswith("tls/") for ep in r.endpoints.values())
    assert processes_of(r.run_id) == []
