"""The SLAM gateway as a mesh worker's input source: how a process of its own rebuilds the same gateway.

``neuromesh slam --workers N --gateway-process`` runs the sensor gateway alone in one more worker
process, which encodes the recording and publishes the spikes into the mesh over zenoh, taking part in
the barrier, paced by the wall clock with ``--realtime`` (free-running otherwise). The job names this
module's ``factory``; the worker calls it with the mapping, and it rebuilds the gateway from a
``GatewaySpec`` the launcher passes in the environment variable below (JSON; the recording travels
as a file, so this is for workers on the launcher's host or a shared file system).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass

import numpy as np

from neuromesh.gateway.depth import DepthBins
from neuromesh.gateway.gateway import GatewaySource, SensorGateway
from neuromesh.gateway.recording import Recording
from neuromesh.mapping import Mapping

from .net.build import build_slam_network, correction_windows, gateway_config, prime_speed_encoder
from .net.params import SlamParams

ENV = "NEUROMESH_SLAM_GATEWAY"
FACTORY = f"{__name__}:factory"


@dataclass(frozen=True)
class GatewaySpec:
    """Everything that determines the gateway's spikes (the network is rebuilt from params/visual/seed)."""

    params: dict
    visual: bool
    seed: int
    steps: int
    t0: float
    initial_heading: float
    correct_after: int  # steps of a place's first turn(s), after which the correction is on there
    realtime: bool = False
    block_s: float = 0.01  # paced: the most time one encoded block covers (GatewaySource)
    recording: str | None = None  # path of the saved Recording (worker processes)

    def slam_params(self) -> SlamParams:
        d = dict(self.params)
        d["bins"] = DepthBins(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in d["bins"].items()})
        return SlamParams(**d)

    def gateway(self, net, recording) -> SensorGateway:
        p = self.slam_params()
        place = recording.place_at(self.t0 + p.dt * np.arange(self.steps + 1))
        correct = correction_windows(place, self.correct_after)
        cfg = gateway_config(p, self.steps, initial_heading=self.initial_heading, correct=correct)
        gw = SensorGateway(net, recording, p.bins, cfg, t0=self.t0)
        prime_speed_encoder(gw)
        return gw

    def to_env(self) -> dict[str, str]:
        return {ENV: json.dumps(asdict(self))}

    @staticmethod
    def params_dict(p: SlamParams) -> dict:
        return asdict(p)


def factory(mapping: Mapping) -> GatewaySource:
    spec = GatewaySpec(**json.loads(os.environ[ENV]))
    net = build_slam_network(spec.slam_params(), visual=spec.visual, seed=spec.seed)
    gw = spec.gateway(net, Recording.load(spec.recording))
    return GatewaySource(mapping, net.n_gids, gw, realtime=spec.realtime, block_s=spec.block_s)
