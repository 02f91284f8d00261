"""The gateway paced by the wall clock (GatewaySource(realtime=True)) against a fake clock: a block is
encoded once its last step is due and not before, blocks are at most ``block_s`` long, the lag counters
say how late a slow mesh encoded; the spikes are those of the free-running gateway."""

import numpy as np
import pytest

import neuromesh.gateway.gateway as gateway_module
from neuromesh.flat import flatten
from neuromesh.gateway.gateway import GatewayConfig, GatewaySource, SensorGateway
from neuromesh.mapping import map_network
from tests.test_gateway import BINS, _net, _rec

DT = 0.001


class FakeClock:
    """time.monotonic / time.time / time.sleep of the gateway module: sleeping advances the clock."""

    def __init__(self):
        self.now, self.slept = 1000.0, []

    def monotonic(self) -> float:
        return self.now

    def time(self) -> float:
        return 1.7e9 + self.now

    def sleep(self, s: float) -> None:
        self.slept.append(s)
        self.now += s


@pytest.fixture
def clock(monkeypatch):
    c = FakeClock()
    monkeypatch.setattr(gateway_module, "time", c)
    return c


def _source(realtime=True, **kw):
    net = _net()
    rec = _rec(odom_t=np.arange(0, 0.06, 0.01), odom_omega=np.full(6, 2.0))
    gw = SensorGateway(net, rec, BINS, GatewayConfig(dt=DT))
    return GatewaySource(map_network(flatten(net)), net.n_gids, gw, realtime=realtime, **kw)


def test_a_block_waits_for_its_last_step_and_the_lag_is_counted(clock):
    src, free = _source(), _source(realtime=False)
    assert src.max_block == 10 and free.max_block is None
    assert src.paced and not free.paced  # a paced source's envelopes are never held for bundles (zenoh_transport)
    t0 = clock.now
    got = [src.block(1, 10)]  # the first block starts the clock: step 10 is due now
    assert clock.slept == []
    got.append(src.block(11, 10))  # step 20 is due 10 ms later
    assert clock.slept == [pytest.approx(0.010)] and clock.now == pytest.approx(t0 + 0.010)
    assert src.stats()["realtime_lag_max_ms"] == 0
    clock.now += 0.050  # the mesh took 50 ms over the next block: step 30 is encoded 40 ms late
    got.append(src.block(21, 10))
    assert len(clock.slept) == 1
    assert (src.stats()["realtime_lag_end_ms"], src.stats()["realtime_lag_max_ms"]) == (40, 40)
    got.append(src.block(31, 5))  # due 5 ms after step 30, encoded at once: 35 ms late
    assert (src.stats()["realtime_lag_end_ms"], src.stats()["realtime_lag_max_ms"]) == (35, 40)
    want = [free.block(t, n) for t, n in ((1, 10), (11, 10), (21, 10), (31, 5))]
    assert sum(len(ids) for _, ids in want) > 10  # not vacuous: the speed cells fire
    for (p, ids), (q, jds) in zip(got, want, strict=True):
        np.testing.assert_array_equal(p, q)
        np.testing.assert_array_equal(ids, jds)


def test_a_mesh_asking_step_by_step_is_served_from_paced_blocks(clock):
    """spikes_for(t) encodes the block t .. t + 9 once its last step is due, serves the next 9 steps from it,
    and stops at the run's last step; the spikes are the free-running gateway's, step by step."""
    src, free = _source(), _source(realtime=False)
    src.last = 24
    t0 = clock.now
    got = [src.spikes_for(t) for t in range(1, 11)]  # one block: the first call starts the clock
    assert clock.slept == []
    got.append(src.spikes_for(11))  # block 11..20: step 20 is due 10 ms later
    assert clock.slept == [pytest.approx(0.010)]
    got += [src.spikes_for(t) for t in range(12, 21)]
    assert len(clock.slept) == 1
    got += [src.spikes_for(t) for t in range(21, 25)]  # the last block is cut at step 24
    assert clock.slept == [pytest.approx(0.010), pytest.approx(0.004)] and clock.now == pytest.approx(t0 + 0.014)
    want = [free.gateway.gids_at(t) for t in range(1, 25)]
    assert sum(len(g) for g in want) > 5  # not vacuous: the speed cells fire
    for t, (a, b) in enumerate(zip(got, want, strict=True), 1):
        np.testing.assert_array_equal(a, b, err_msg=f"step {t}")


def test_free_running_blocks_stop_at_the_last_step():
    """Free-running, blocks of MESH_BLOCK steps, the last one cut at ``last``: the same spikes and the same
    counters as one step at a time (a block past the end would count its steps as stale)."""
    src, single = _source(realtime=False), _source(realtime=False)
    src.last = 400  # the odometry ends at 50 ms and is stale from 250 ms on
    got = [src.spikes_for(t) for t in range(1, 401)]
    want = [single.gateway.gids_at(t) for t in range(1, 401)]
    for t, (a, b) in enumerate(zip(got, want, strict=True), 1):
        np.testing.assert_array_equal(a, b, err_msg=f"step {t}")
    assert src.stats() == single.stats() and src.stats()["odom_stale_steps"] > 0


def test_the_block_length_follows_block_s_and_bad_values_are_refused():
    assert _source(block_s=0.025).max_block == 25
    assert _source(block_s=0.0001).max_block == 1
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="block_s must be a positive number of seconds"):
            _source(block_s=bad)


def test_on_processes_the_lag_is_the_receivers_not_the_encodings(clock):
    """On worker processes the source leads the mesh, so it may encode on time while its receivers fall
    behind: the lag counts the last step they are known to have completed, as each block is encoded and
    once more when the run ends (caught_up)."""
    src = _source()
    src.last, done = 30, [0]
    src.receivers_done = lambda: done[0]
    t0 = clock.now
    [src.spikes_for(t) for t in range(1, 11)]  # starts the clock: step 10 is due now, the receivers are at 0
    assert (src.stats()["realtime_lag_end_ms"], src.stats()["realtime_lag_max_ms"]) == (10, 10)
    done[0] = 9
    [src.spikes_for(t) for t in range(11, 21)]  # asked 10 ms early (t0 - 10 ms + 9 ms is step 9's time): 1 ms
    assert clock.now == pytest.approx(t0 + 0.010)
    assert (src.stats()["realtime_lag_end_ms"], src.stats()["realtime_lag_max_ms"]) == (1, 10)
    clock.now += 0.050  # the receivers stall at step 12; the block 21..30 is encoded at once, 40 ms late
    done[0] = 12
    [src.spikes_for(t) for t in range(21, 31)]
    assert (src.stats()["realtime_lag_end_ms"], src.stats()["realtime_lag_max_ms"]) == (58, 58)  # 70 - 12 ms
    clock.now += 0.005
    done[0] = 30
    src.caught_up()  # the last token arrives 75 ms after the start: 45 ms after step 30's time
    assert (src.stats()["realtime_lag_end_ms"], src.stats()["realtime_lag_max_ms"]) == (45, 58)
