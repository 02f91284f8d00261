"""Wire fuzz: a real zenoh session joins a running mesh and publishes malformed envelopes under the run's
keys. Each is rejected, counted under its reason, and the results are bit-identical to an undisturbed
run. A well-formed envelope that contradicts one already accepted aborts the run, as documented."""

import threading
import time

import msgpack
import numpy as np
import pytest
import zenoh

from neuromesh.mapping import CoreLimits
from neuromesh.runtime.launcher import MeshError, MeshInfo, run_processes
from neuromesh.runtime.local import run_local
from neuromesh.transport import keys
from neuromesh.transport.envelope import BUNDLE
from neuromesh.transport.zenoh_config import mesh_config
from neuromesh.transport.zenoh_transport import ACK_EVERY
from tests.meshutil import CHAIN_LIMITS, chain_net, processes_of
from tests.netgen import probe_everything, random_network

SEED, WORKERS, STEPS = 7, 3, 4000


def _setup(seed: int = SEED):
    net, sched, _ = random_network(seed)
    probe_everything(net)
    return net, sched, CoreLimits(max_cx=max(g.cx_per_neuron for g in net.groups.values()))


class Intruder(threading.Thread):
    """A zenoh peer linked to every worker: it listens to the real envelopes and publishes its own."""

    def __init__(self, info: MeshInfo, attack, workers: int = WORKERS):
        super().__init__(daemon=True)
        self.info, self.attack, self.workers = info, attack, workers
        self.captured: list[tuple[str, bytes]] = []
        self.sent: dict[str, int] = {}
        self.error: BaseException | None = None
        self.done = threading.Event()

    def run(self) -> None:
        try:
            cfg = mesh_config(connect=[self.info.launcher, *self.info.workers.values()])
            with zenoh.open(cfg) as s:
                sub = s.declare_subscriber(
                    keys.spikes(self.info.run_id, "*", "*"),
                    lambda x: self.captured.append((str(x.key_expr), x.payload.to_bytes())),
                )
                deadline = time.monotonic() + 30
                while len(s.info.peers_zid()) < 1 + self.workers or len(self.captured) < 50:
                    if time.monotonic() > deadline:
                        raise AssertionError("the intruder never saw the mesh's traffic")
                    time.sleep(0.01)
                self.attack(self, s)
                self.step_after = _last_step(self.captured)
                time.sleep(0.3)  # let the last puts arrive before the session closes
                sub.undeclare()
        except BaseException as e:  # reported by the test
            self.error = e
        finally:
            self.done.set()

    def put(self, s: zenoh.Session, reason: str, key: str, payload: bytes, n: int = 1) -> None:
        """``n``: the rejections ``payload`` is due (a bundle's envelopes are each rejected)."""
        s.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)
        self.sent[reason] = self.sent.get(reason, 0) + n


def _last_step(captured: list[tuple[str, bytes]]) -> int:
    """The latest step of the real envelopes heard so far (our own forgeries reuse older steps)."""
    best = -1
    for _, data in captured:
        try:
            env = msgpack.unpackb(data)
        except Exception:
            continue
        if isinstance(env, list) and len(env) == 5 and isinstance(env[3], int) and env[3] <= STEPS:
            best = max(best, env[3])
    return best


def fuzz(intr: Intruder, s: zenoh.Session) -> None:
    run = intr.info.run_id
    real = list(intr.captured)  # before our own puts, which this session hears too
    pairs = sorted({tuple(int(x) for x in key.split("/")[-2:]) for key, _ in real})
    assert pairs
    for dst, src in pairs:
        k = keys.spikes(run, dst, src)
        intr.put(s, "garbage", k, b"\xc1\xff not msgpack")
        intr.put(s, "garbage", k, msgpack.packb([2, run, src, 5, []])[:-3])  # truncated
        intr.put(s, "format", k, msgpack.packb({"step": 3}))
        intr.put(s, "format", k, msgpack.packb([2, run, src]))
        intr.put(s, "format", k, msgpack.packb([2, run, src, -4, []]))
        intr.put(s, "version", k, msgpack.packb([1, run, src, 5, []]))
        intr.put(s, "run", k, msgpack.packb([2, "another-run", src, 5, []]))
        intr.put(s, "sender", k, msgpack.packb([2, run, dst, 5, []]))  # the key says src
        intr.put(s, "sender", keys.spikes(run, dst, 99), msgpack.packb([2, run, 99, 5, []]))
        intr.put(s, "sender", keys.spikes(run, dst, "x"), b"")
        intr.put(s, "step", k, msgpack.packb([2, run, src, 10**9, []]))
        intr.put(s, "format", k, msgpack.packb(["bundle", [b"\xc1"] * (BUNDLE + 1)]))  # too many to look at
        intr.put(s, "garbage", k, msgpack.packb(["bundle", [b"\xc1 x", b"\xc1 y"]]), n=2)  # each one rejected
    # forged copies of real envelopes (same sender and step, so inside the window or just accepted)
    forged = 0
    for key, data in real[-40:]:
        run_, src, step, items = msgpack.unpackb(data)[1:]
        if not items:
            continue
        dst_actor, pkt = items[0]
        zero, one = np.array([0], "<u4").tobytes(), np.array([1], "<u4").tobytes()
        bad = {  # an unknown core; a packet schema version; 3 bytes of axon ids
            "content": [[dst_actor, [2, step, pkt[2], np.array([10**6], "<u4").tobytes(), one, zero]]] + items[1:],
            "version": [[dst_actor, [9, step, pkt[2], b"", b"", b""]]] + items[1:],
            "packet": [[dst_actor, [2, step, pkt[2], zero, one, b"\0\0\0"]]] + items[1:],
        }
        if pkt[5]:  # a packet with spikes: point its first axon id past its core's axons
            axons = np.frombuffer(pkt[5], "<u4").copy()
            axons[0] = 2**31
            bad["content"] = [[dst_actor, pkt[:5] + [axons.tobytes()]]] + items[1:]
        for reason, its in bad.items():
            intr.put(s, reason, key, msgpack.packb([2, run_, src, step, its], use_bin_type=True))
        intr.put(s, "duplicate", key, data)  # a byte-identical replay (or 'step' once it is old)
        intr.put(s, "duplicate", key, msgpack.packb(["bundle", [data, data]]), n=2)  # replayed in a bundle
        forged += 1
    assert forged > 0


def test_malformed_envelopes_are_rejected_and_change_nothing(tmp_path):
    net, sched, limits = _setup()
    box = {}

    def start(info):
        box["intr"] = Intruder(info, fuzz)
        box["intr"].start()

    r = run_processes(net, STEPS, workers=WORKERS, schedule=sched, limits=limits, on_ready=start,
                      out_dir=tmp_path / "run")  # fmt: skip
    intr = box["intr"]
    assert intr.done.wait(30)
    assert intr.error is None, intr.error
    assert intr.step_after < STEPS - 200  # the mesh was still stepping when the last forgery went out
    rejected: dict[str, int] = {}
    for w in r.workers:
        for reason, n in w["rejected"].items():
            rejected[reason] = rejected.get(reason, 0) + n
    for reason in ("garbage", "format", "version", "run", "sender", "step", "content", "packet"):
        assert rejected.get(reason, 0) >= 1, (reason, rejected, intr.sent)
    assert rejected.get("duplicate", 0) + rejected["step"] > intr.sent["step"]  # replays: duplicate or stale
    assert sum(rejected.values()) == sum(intr.sent.values())  # every one of them, and nothing else
    for w in r.workers:  # logged once per sender, however many it sent
        log = (tmp_path / "run" / f"worker-{w['worker']}.log").read_text()
        for sender in w["rejected_by_sender"]:
            assert log.count(f"rejected an envelope from sender {sender!r}") == 1, (sender, log[-2000:])
    ref = run_local(net, STEPS, schedule=sched, limits=limits)
    for name, d in ref.probes.items():
        np.testing.assert_array_equal(r[name].spike_steps, d.spike_steps, err_msg=name)
        np.testing.assert_array_equal(r[name].spike_ids, d.spike_ids, err_msg=name)
        if d.values is not None:
            np.testing.assert_array_equal(r[name].values, d.values, err_msg=name)
    assert processes_of(r.run_id) == []


FLOOD_S = 2.0


def flood(intr: Intruder, s: zenoh.Session) -> None:
    """Garbage as fast as this session can put it, for FLOOD_S, under the key of a real pair of workers
    (the placement decides which pairs are in contact); the real envelopes heard meanwhile show whether
    the mesh went on stepping."""
    key = intr.captured[0][0]
    pub = s.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
    before = _last_step(intr.captured)
    n, t_end = 0, time.monotonic() + FLOOD_S
    while time.monotonic() < t_end:
        for _ in range(100):
            pub.put(b"\xc1 flood")
        n += 100
    intr.sent["garbage"] = n
    intr.progress = _last_step(intr.captured) - before
    pub.undeclare()


def test_a_flood_of_garbage_does_not_stall_the_mesh():
    """Garbage at the rate one peer can put it: the mesh keeps stepping through the flood, counts what
    it rejects, and its results are those of the undisturbed run (no genuine envelope lost). On this
    machine one Python peer floods slower than a worker rejects, so this does not exercise the bound on
    a drain (ZenohTransport.drain), only that a flood costs time and nothing else."""
    net, sched, limits = _setup()
    box = {}

    def start(info):
        box["intr"] = Intruder(info, flood)
        box["intr"].start()

    r = run_processes(net, 30000, workers=WORKERS, schedule=sched, limits=limits, on_ready=start)
    intr = box["intr"]
    assert intr.done.wait(30) and intr.error is None, intr.error
    assert intr.step_after < 30000 - 200, "the run ended before the flood did: nothing was shown"
    # Genuine envelopes queue behind the garbage in the worker's channel (4096 deep): when the flood outpaces
    # the rejections (a loaded machine, 20-30 us each) the mesh steps about once per channel's worth, ~10-20
    # steps in the flood's 2 s; alone it makes 100-350. The check is that it never stops.
    assert intr.progress > 3, f"the mesh advanced {intr.progress} steps during a {FLOOD_S} s flood"
    garbage = sum(w["rejected"].get("garbage", 0) for w in r.workers)
    assert 1000 < garbage <= intr.sent["garbage"]  # zenoh may drop what waited past wait_before_close
    ref = run_local(net, 30000, schedule=sched, limits=limits)
    for name, d in ref.probes.items():
        np.testing.assert_array_equal(r[name].spike_steps, d.spike_steps, err_msg=name)
        np.testing.assert_array_equal(r[name].spike_ids, d.spike_ids, err_msg=name)


def conflict(intr: Intruder, s: zenoh.Session) -> None:
    """A well-formed forgery: a real envelope with the spikes taken out (so the bytes differ)."""
    for _ in range(200):
        for key, data in list(intr.captured)[-20:]:
            env = msgpack.unpackb(data)
            if any(pkt[5] for _, pkt in env[4]):
                env[4] = [[dst, [2, pkt[1], pkt[2], b"", b"", b""]] for dst, pkt in env[4]]
                intr.put(s, "forged", key, msgpack.packb(env, use_bin_type=True))
                return
        time.sleep(0.01)
    raise AssertionError("no envelope with spikes went by")


def test_a_conflicting_envelope_aborts_the_run():
    net = chain_net()  # spikes every few steps, so forging a different envelope is easy
    box = {}

    def start(info):
        box["intr"] = Intruder(info, conflict)
        box["intr"].start()

    with pytest.raises(MeshError, match="two different envelopes for worker"):
        run_processes(net, 10**6, workers=WORKERS, limits=CHAIN_LIMITS, on_ready=start)
    assert box["intr"].done.wait(30) and box["intr"].error is None
    assert processes_of(box["intr"].info.run_id) == []


def off_grid(intr: Intruder, s: zenoh.Session) -> None:
    """The tokens to a gateway's worker (worker 2) come every ACK_EVERY steps, each standing for the steps
    since the last: a copy of the newest real one moved to the next step is refused."""
    for _ in range(500):
        acks = [(k, d) for k, d in list(intr.captured) if k.split("/")[-2] == "2"]
        if acks:
            break
        time.sleep(0.01)
    key, data = acks[-1]
    env = msgpack.unpackb(data)
    env[3] += 1
    env[4] = [[dst, [2, env[3], *pkt[2:]]] for dst, pkt in env[4]]
    intr.put(s, "step", key, msgpack.packb(env, use_bin_type=True))


def test_a_token_to_the_gateway_off_the_ack_grid_is_refused(tmp_path):
    net, sched, limits = _setup(20)  # a network with inputs (SEED's has none: no source to feed)
    box = {}

    def start(info):
        box["intr"] = Intruder(info, off_grid, workers=3)
        box["intr"].start()

    r = run_processes(net, STEPS, workers=2, schedule=sched, limits=limits, on_ready=start, gateway_worker=True,
                      out_dir=tmp_path / "run")  # fmt: skip
    intr = box["intr"]
    assert intr.done.wait(30) and intr.error is None, intr.error
    assert intr.step_after < STEPS - 200
    assert r.workers[2]["rejected"] == {"step": 1} and not r.workers[0]["rejected"] and not r.workers[1]["rejected"]
    log = (tmp_path / "run" / "worker-2.log").read_text()
    assert f"sends the source's tokens at every {ACK_EVERY}th step" in log
    ref = run_local(net, STEPS, schedule=sched, limits=limits)
    for name, d in ref.probes.items():
        np.testing.assert_array_equal(r[name].spike_steps, d.spike_steps, err_msg=name)
