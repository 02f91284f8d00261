"""Assemble the SLAM network and the gateway that feeds it."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from neuromesh.gateway.encoders import FIXED_ONE
from neuromesh.gateway.gateway import GatewayConfig, Pulse, SensorGateway
from neuromesh.network import Network

from .bi import add_bi
from .clock import add_dither
from .dm import add_dm
from .hd import add_hd, initial_bump
from .ol import add_ol
from .params import PERIOD, PHASE_BORDER, PHASE_PLACE, SlamParams
from .rft import add_rft


def build_slam_network(p: SlamParams | None = None, *, visual: bool = True, seed: int = 0) -> Network:
    """The whole network; ``visual=False`` leaves out the visual correction (BI -> HD), for the
    odometry-only comparison (everything else, mapping included, still runs)."""
    p = p or SlamParams()
    net = Network(name="slam", seed=seed)
    add_hd(net, p)
    add_rft(net, p)
    add_dm(net, p)
    add_dither(net, p)
    add_ol(net, p)
    add_bi(net, p, correct=visual)
    return net


def correction_windows(place: np.ndarray, learn_steps: int) -> list[tuple[int, int]]:
    """The steps (first, last, inclusive) at which the visual correction is on: those whose place has been
    the active one on at least ``learn_steps`` earlier steps (counted from step 1, the cores' first).

    Why per place: each place cell has a map of its own, learned during its first turn there. Matching
    the view against a map that is still being learned pulls the bump toward its learned part (docs/slam.md,
    "Heading"), so at a place not yet learned the correction waits, as it waits for the first map at the
    start. In the maze, where each place is visited once, one turn each, this is what keeps the heading
    from being worse than odometry alone. ``place[s]``: the active place at step s, s = 0..steps; with one
    place the window is (learn_steps + 1, steps)."""
    place = np.asarray(place, np.int64)[1:]
    order = np.argsort(place, kind="stable")  # the steps of each place, in time order
    starts = np.flatnonzero(np.r_[True, np.diff(place[order]) != 0])
    earlier = np.empty(len(place), np.int64)  # steps before this one at the same place
    earlier[order] = np.arange(len(place)) - np.repeat(starts, np.diff(np.r_[starts, len(place)]))
    on = np.r_[False, earlier >= learn_steps, False]
    edges = np.flatnonzero(np.diff(on.astype(np.int8)))
    return [(int(a) + 1, int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def gateway_config(p: SlamParams, steps: int, initial_heading: float = 0.0, init_steps: int = 20,
                   correct: Sequence[tuple[int, int]] = ()) -> GatewayConfig:  # fmt: skip
    """``correct``: the windows of steps with the visual correction on (``correction_windows``)."""
    return GatewayConfig(
        dt=p.dt,
        speed_unit=p.hd_step,
        place_period=PERIOD,
        place_phase=PHASE_PLACE,
        # the view is read at phase 2 (likelihood leaves, with the map read-out) and at phase 3 (border
        # leaves; free-space border cells read the inverse neurons), each phase by its own input neurons
        sensory_period=PERIOD,
        sensory_phases=((PHASE_PLACE + 1) % PERIOD, PHASE_BORDER),
        inverse_phases=((PHASE_PLACE + 1) % PERIOD, PHASE_BORDER),
        phase_groups={("sensory", PHASE_BORDER): "sensory_rft", ("inverse", PHASE_BORDER): "inverse_rft"},
        pulses=(
            Pulse("hd_init", initial_bump(p, initial_heading), 1, init_steps),
            *(Pulse("bi_enable", (0,), a, b) for a, b in correct),
            Pulse("dither_start", (0,), 1, 1),
            Pulse("corr_clock_start", (0,), 1, 1),
        ),
    )


def prime_speed_encoder(gateway: SensorGateway) -> None:
    """Start the speed encoder's accumulators at half a unit, so that the ring's count is the integral of
    the rotation *rounded* to 5 degrees rather than floored: the bump leads by 0 +- 2.5 degrees instead of
    lagging by 2.5 on average (a lag the first revolution's map would learn and keep)."""
    gateway.speed.acc = [FIXED_ONE // 2, FIXED_ONE // 2]
