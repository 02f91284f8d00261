"""The sensor gateway: encoders against hand-computed spike trains, and its documented input policy."""

import numpy as np
import pytest

from neuromesh.gateway.depth import NO_DATA, DepthBins
from neuromesh.gateway.encoders import PhaseEncoder, SignedRateEncoder, level_neurons
from neuromesh.gateway.gateway import GatewayConfig, GatewayInputError, Pulse, SensorGateway
from neuromesh.gateway.recording import Recording
from neuromesh.network import Network

BINS = DepthBins(n_bins=2, bin_width=np.radians(10), level_edges=(0.5, 1.0, 2.0))


def test_rate_encoder_counts_the_integral():
    # 0.5 rad/s for 1 s at dt = 1 ms, one spike per 0.1 rad: exactly 5 spikes, the k-th when the running
    # integral k * 0.5 ms-rad reaches 0.1 k, i.e. at steps 200, 400, ..., 1000
    enc = SignedRateEncoder(unit=0.1, dt=0.001)
    fired = [t for t in range(1, 1001) if enc.step(0.5) == [0]]
    assert fired == [200, 400, 600, 800, 1000]
    # negative speeds drive the other cell, with their own accumulator
    enc = SignedRateEncoder(unit=0.1, dt=0.001)
    out = [enc.step(-0.25) for _ in range(800)]
    assert sum(o == [1] for o in out) == 2 and not any(o == [0] for o in out)


def test_rate_encoder_rejects_bad_parameters():
    with pytest.raises(ValueError, match="unit"):
        SignedRateEncoder(unit=0, dt=0.001)
    with pytest.raises(ValueError, match="dt"):
        SignedRateEncoder(unit=0.1, dt=float("nan"))
    with pytest.raises(ValueError, match="phase"):
        PhaseEncoder(4, 4)


def test_level_neurons_hand_computed():
    # 3 bins, 2 levels: bin 0 level 1, bin 1 no data, bin 2 free (level 2 == n_levels)
    sensory, inverse = level_neurons(np.array([1, NO_DATA, 2]), 2)
    assert sensory.tolist() == [1]  # bin 0 * 2 + level 1
    assert inverse.tolist() == [0, 4, 5]  # bin 0's other level; both levels of the free bin 2


def _net(n_places=1):
    net = Network()
    net.input("speed", 2)
    net.input("sensory", BINS.n_bins * BINS.n_levels)
    net.input("inverse", BINS.n_bins * BINS.n_levels)
    net.input("place", n_places)
    net.input("init", 3)
    return net


def _rec(**kw):
    args = dict(
        odom_t=np.array([0.0, 0.01, 0.02, 0.03]),
        odom_omega=np.array([1.0, 1.0, 1.0, 1.0]),
        scan_t=np.array([0.0]),
        scans=np.array([[0.7, 1.5, 1.6, 3.0]]),
        ray_bearings=np.radians([-8.0, -2.0, 2.0, 8.0]),
        range_min=0.1,
        range_max=2.5,
    )
    args.update(kw)
    return Recording(**args)


def _gw(rec, **cfg):
    return SensorGateway(_net(), rec, BINS, GatewayConfig(**cfg))


def test_scan_is_encoded_and_held_until_the_next():
    # bin 0 (bearings -8, -2): min 0.7 -> level 0; bin 1 (2, 8): min(1.6, 3.0 beyond range -> inf) -> level 1
    gw = _gw(_rec())
    out = gw.spikes_at(1)
    assert out["sensory"].tolist() == [0, 3]
    assert out["inverse"].tolist() == [1, 2]
    assert gw.counters["depth_far_rays"] == 1
    assert gw.spikes_at(2)["sensory"].tolist() == [0, 3]  # held (zero-order) while fresh


def test_depth_policy_counts_nan_negative_and_far():
    gw = _gw(_rec(scans=np.array([[np.nan, -1.0, 0.05, np.inf]])))
    out = gw.spikes_at(1)
    # bin 0 has a NaN and an invalid ray -> no data; bin 1 has a too-close ray (invalid) and +inf -> free
    assert "sensory" not in out  # nothing observed within range: no sensory neuron fires
    assert out["inverse"].tolist() == [2, 3]
    c = gw.counters
    assert (c["depth_nan_rays"], c["depth_invalid_rays"], c["depth_far_rays"]) == (1, 2, 1)


def test_wrong_scan_length_is_a_clear_error():
    gw = _gw(_rec())
    with pytest.raises(GatewayInputError, match="3 rays, the camera has 4 bearings"):
        gw.levels_of(np.ones(3))


def test_nonfinite_omega_is_dropped_and_the_previous_value_holds():
    rec = _rec(odom_omega=np.array([1.0, np.nan, np.inf, 1.0]))
    gw = _gw(rec, speed_unit=0.001)  # one spike per mrad: at 1 rad/s and dt = 1 ms, one spike every step
    spikes = [gw.spikes_at(t)["speed"].tolist() for t in range(1, 31)]
    assert all(s == [0] for s in spikes)  # never lost the 1 rad/s although two samples were NaN / inf
    assert gw.counters["odom_nonfinite"] == 2


def test_backwards_stamps_are_dropped_not_reordered():
    rec = _rec(odom_t=np.array([0.0, 0.01, 0.005, 0.02]), odom_omega=np.array([1.0, 1.0, -50.0, 1.0]))
    gw = _gw(rec, speed_unit=0.001)
    spikes = [gw.spikes_at(t).get("speed", np.zeros(0)).tolist() for t in range(1, 25)]
    assert gw.counters["odom_backwards"] == 1
    assert not any(s == [1] for s in spikes)  # the out-of-order -50 rad/s never acted


def test_a_nan_or_infinite_stamp_is_dropped_and_the_stream_goes_on():
    """A NaN stamp used to stop its stream for good (``NaN <= now`` is never true): odometry went stale for
    the rest of the run, counted only as stale steps."""
    rec = _rec(odom_t=np.array([np.nan, 0.0, 0.01, np.inf, 0.02, 0.03]),
               odom_omega=np.array([-50.0, 1.0, 1.0, -50.0, 1.0, 1.0]))  # fmt: skip
    assert (rec.start, rec.duration) == (0.0, 0.03)  # the span ignores them too
    gw = _gw(rec, speed_unit=0.001)
    spikes = [gw.spikes_at(t).get("speed", np.zeros(0)).tolist() for t in range(1, 200)]
    assert all(s == [0] for s in spikes)  # 1 rad/s throughout: neither -50 acted, nothing went stale
    assert gw.counters["odom_bad_stamp"] == 2 and gw.counters["odom_stale_steps"] == 0


def test_stale_streams_after_a_gap():
    # odometry stops at 0.03 s: after the 0.2 s timeout omega counts as 0 (no more spikes), counted per step
    gw = _gw(_rec(), speed_unit=0.001, scan_timeout=0.1)
    spikes = [gw.spikes_at(t) for t in range(1, 301)]
    assert all(s["speed"].tolist() == [0] for s in spikes[:230])
    assert all(len(s.get("speed", [])) == 0 for s in spikes[234:])
    assert gw.counters["odom_stale_steps"] >= 60
    assert len(spikes[150].get("sensory", [])) == 0 and gw.counters["scan_stale_steps"] > 0  # the scan went stale


def test_place_and_pulse_and_phases():
    rec = _rec(place_t=np.array([0.0, 0.0025]), place_id=np.array([0, 2]))
    net = _net(n_places=3)
    cfg = GatewayConfig(place_period=4, place_phase=1, sensory_period=4, sensory_phases=(2,), inverse_phases=(3,),
                        pulses=(Pulse("init", (0, 2), 2, 3),))  # fmt: skip
    gw = SensorGateway(net, rec, BINS, cfg)
    out = [gw.spikes_at(t) for t in range(1, 9)]
    assert [t for t, o in enumerate(out, 1) if "place" in o] == [1, 5]
    assert out[0]["place"].tolist() == [0] and out[4]["place"].tolist() == [2]  # place 2 from 2.5 ms on
    assert [t for t, o in enumerate(out, 1) if "sensory" in o] == [2, 6]
    assert [t for t, o in enumerate(out, 1) if "inverse" in o] == [3, 7]
    assert [t for t, o in enumerate(out, 1) if "init" in o] == [2, 3]


def test_phase_groups_send_each_phase_to_its_own_input_group():
    rec = _rec()
    net = _net()
    net.input("sensory_b", BINS.n_bins * BINS.n_levels)
    cfg = GatewayConfig(sensory_period=4, sensory_phases=(2, 3), inverse_phases=(2,),
                        phase_groups={("sensory", 3): "sensory_b"})  # fmt: skip
    out = [SensorGateway(net, rec, BINS, cfg).spikes_at(t) for t in range(1, 9)]
    assert [t for t, o in enumerate(out, 1) if "sensory" in o] == [2, 6]
    assert [t for t, o in enumerate(out, 1) if "sensory_b" in o] == [3, 7]
    assert out[2]["sensory_b"].tolist() == out[1]["sensory"].tolist() == [0, 3]  # the same view, another group
    with pytest.raises(ValueError, match="does not fire at phase 1"):
        GatewayConfig(sensory_period=4, sensory_phases=(2,), phase_groups={("sensory", 1): "sensory_b"})
    with pytest.raises(ValueError, match="role 'speed'"):
        GatewayConfig(sensory_phases=(0,), phase_groups={("speed", 0): "sensory_b"})
    with pytest.raises(ValueError, match="needs an input group 'nope'"):
        SensorGateway(net, rec, BINS, GatewayConfig(sensory_phases=(0,), phase_groups={("inverse", 0): "nope"}))
    net.input("small", 2)
    with pytest.raises(ValueError, match="'small' .inverse at phase 0. must have 4 neurons, has 2"):
        SensorGateway(net, rec, BINS, GatewayConfig(sensory_phases=(0,), phase_groups={("inverse", 0): "small"}))


def test_unknown_place_and_wrong_groups_are_clear_errors():
    rec = _rec(place_t=np.array([0.0]), place_id=np.array([5]))
    gw = _gw(rec)
    with pytest.raises(GatewayInputError, match="place 5 has no place cell"):
        gw.spikes_at(1)
    net = Network()
    net.input("speed", 3)
    with pytest.raises(ValueError, match="needs an input group 'sensory'"):
        SensorGateway(net, _rec(), BINS)


def test_gateway_gids_follow_the_network_layout():
    net = _net()
    gw = SensorGateway(net, _rec(), BINS)
    g = gw.gids_at(1)
    # step 1: no speed spike yet (1 mrad of the 87 mrad unit), the scan, and the place cell (phase 1 of 4)
    expect = np.concatenate([net.groups["sensory"].gids(None, [0, 3]), net.groups["inverse"].gids(None, [1, 2]),
                             net.groups["place"].gids(None, [0])])  # fmt: skip
    np.testing.assert_array_equal(g, np.sort(expect))


def test_blocks_equal_single_steps_on_a_simulated_run():
    """A free-running mesh asks for whole blocks, a live one for single steps: same spikes, same counters."""
    from nets.slam.net.build import build_slam_network, gateway_config
    from nets.slam.net.params import SlamParams
    from nets.slam.world.sim import SimConfig, simulate

    p = SlamParams()
    rec = simulate("3", SimConfig(duration=1.5), seed=2)
    net = build_slam_network(p)
    cfg = gateway_config(p, 1500, correct=[(300, 700), (1000, 1500)])  # two windows: two pulses on one group
    a, b = SensorGateway(net, rec, p.bins, cfg), SensorGateway(net, rec, p.bins, cfg)
    single = [a.gids_at(t) for t in range(1, 1501)]
    rng = np.random.default_rng(0)
    blocked, t = [], 1
    while t <= 1500:
        n = int(min(rng.integers(1, 300), 1501 - t))
        ptr, gids = b.gids_block(t, n)
        blocked += [gids[ptr[s] : ptr[s + 1]] for s in range(n)]
        t += n
    assert sum(len(g) for g in single) > 5000
    for s, (x, y) in enumerate(zip(single, blocked, strict=True)):
        np.testing.assert_array_equal(x, y, err_msg=f"step {s + 1}")
    assert a.counters == b.counters


def test_a_live_scan_whose_ranges_do_not_match_its_bearings_is_dropped_and_counted():
    """Otherwise the gateway would only find out steps later, inside the run, with a GatewayInputError."""
    from neuromesh.gateway.streams import LiveStreams

    s = LiveStreams()
    bearings = np.radians([-8.0, -2.0, 2.0, 8.0])
    s.push_scan(0.0, [1.0, 1.0, 1.0], bearings, 0.1, 2.5)  # three ranges for four bearings
    s.push_scan(0.01, [[1.0] * 4], bearings, 0.1, 2.5)  # a 2-D scan
    assert s.counters["scan_wrong_layout"] == 2 and s.ray_bearings is None and not s.scans
    s.push_scan(0.02, [1.0, 1.2, 1.4, 3.0], bearings, 0.1, 2.5)
    assert len(s.scans) == len(s.scan_t) == 1 and s.ray_bearings is not None


def test_assemble_against_a_plain_loop():
    """The compiled expansion of a block (assemble) against sets built per step in Python: speed and place
    cells, the held scan's neurons per phase rule, pulses that overlap them and each other."""
    from neuromesh.gateway.assemble import assemble

    rng = np.random.default_rng(3)
    for _ in range(50):
        n, period, slots = int(rng.integers(1, 40)), int(rng.integers(1, 5)), int(rng.integers(0, 4))
        speed = np.where(rng.random(n) < 0.3, rng.integers(0, 2, n), -1)
        place = np.where(rng.random(n) < 0.3, rng.integers(2, 5, n), -1)
        view_slot = rng.integers(-1, slots, n) if slots else np.full(n, -1)
        phase = np.arange(n) % period
        rules = [
            [(int(r), int(rng.integers(0, 3)) * 10) for r in range(2) if rng.random() < 0.6] for _ in range(period)
        ]
        enc = [[rng.choice(8, int(rng.integers(0, 5)), replace=False) for _ in range(2)] for _ in range(slots)]
        pulses = [(int(rng.integers(-5, n)), int(rng.integers(-5, n + 5)), rng.choice(40, int(rng.integers(0, 4))))
                  for _ in range(int(rng.integers(0, 4)))]  # fmt: skip
        want = []
        for s in range(n):
            got = {int(speed[s])} - {-1} | {int(place[s])} - {-1}
            if view_slot[s] >= 0:
                got |= {base + int(i) for role, base in rules[phase[s]] for i in enc[view_slot[s]][role]}
            got |= {int(i) for first, last, ids in pulses if first <= s <= last for i in ids}
            want.append(sorted(got))
        flat = [a for e in enc for a in e]
        ptr, gids = assemble(
            speed.astype(np.int64), place.astype(np.int64), view_slot.astype(np.int64), phase.astype(np.int64),
            np.cumsum([0] + [len(r) for r in rules]).astype(np.int64),
            np.array([x for r in rules for x in r], np.int64).reshape(-1, 2),
            np.cumsum([0] + [len(a) for a in flat]).astype(np.int64),
            np.concatenate(flat + [np.zeros(0, int)]).astype(np.int64),
            np.array([(f, last) for f, last, _ in pulses], np.int64).reshape(-1, 2),
            np.cumsum([0] + [len(ids) for *_, ids in pulses]).astype(np.int64),
            np.concatenate([ids for *_, ids in pulses] + [np.zeros(0, int)]).astype(np.int64),
        )  # fmt: skip
        assert [gids[ptr[s] : ptr[s + 1]].tolist() for s in range(n)] == want
