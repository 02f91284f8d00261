"""Simulate a robot rotating in place with a depth camera and odometry: the Gazebo runs, without Gazebo.

The robot sits at a place of an :class:`~nets.slam.world.geometry.Environment` and turns according to a
commanded speed profile (:mod:`nets.slam.world.profiles`); the sensor models are in
:mod:`nets.slam.world.sensors`. With several places (the double-T maze) it turns ``turns_per_place``
nominal turns at each place in order and is then moved to the next one instantly (a teleport: 1-D SLAM
estimates heading only, so the transit between places carries no information worth simulating); the
heading carries on unchanged across the jump, and after the last place it starts again at place 0.

Every sensor time is a whole number of ``tick`` (default 1 ms, one SNN time step), so sensor events
fall exactly on network steps. Odometry sample k at ``t_k = (k + 1) / rate`` reports the mean rate over
``(t_k - 1/rate, t_k]`` (as differenced wheel ticks do), so summing ``omega * (1/rate)`` reproduces the
heading exactly when the noise is off. Scans are taken at ``t = k / rate`` from 0, ground truth at t = 0
and at every odometry and scan time.

``simulate(env, config, seed)`` is a pure function of its arguments: the noise comes from
``numpy.random.SeedSequence(seed)``, split into one child stream per noise source.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from nets.slam.world.geometry import Environment, load_environment
from nets.slam.world.profiles import make_profile
from nets.slam.world.sensors import DepthCameraConfig, OdometryConfig, measure_depth, measure_odometry
from neuromesh.gateway.recording import Recording, wrap_angle
from neuromesh.machine import physical_memory

PAPER_DURATION = 120.0  # s, the paper's runs
# `neuromesh sim` peaked at 126 MB for 60 s and 556 MB for 6000 s of env 2 (every frame, and arrays on the
# 1 ms tick): ~72 KB per simulated second
SIM_BYTES_PER_S = 75e3
# Order of the child seed streams; append new sources at the end so existing streams keep their draws.
_STREAMS = ("odom_scale", "odom_bias", "odom_noise", "depth_noise", "depth_dropout")


@dataclass(frozen=True)
class SimConfig:
    """Everything that shapes a simulated run except the environment and the seed."""

    # s; None: 120 s with one place (the paper's runs), or every place's turns once with several
    duration: float | None = None
    # "constant", "varying", "pauses" or [(t_start, omega), ...]; see nets.slam.world.profiles
    profile: str | tuple[tuple[float, float], ...] = "constant"
    omega: float = 0.4  # rad/s, nominal speed (CCW positive): ~7.6 turns in 120 s at "constant"
    initial_heading: float = 0.0  # rad, CCW from +x
    turns_per_place: float = 1.0  # with several places: time at each = turns * 2 pi / |omega|
    tick: float = 0.001  # s, the clock every sensor time is a multiple of
    camera: DepthCameraConfig = field(default_factory=DepthCameraConfig)
    odometry: OdometryConfig = field(default_factory=OdometryConfig)

    def __post_init__(self) -> None:
        if not isinstance(self.profile, str):
            object.__setattr__(self, "profile", tuple((float(t), float(w)) for t, w in self.profile))
        if self.duration is not None and not (np.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"SimConfig.duration must be a positive number of seconds or None, got {self.duration}")
        if not np.isfinite(self.omega):
            raise ValueError(f"SimConfig.omega must be finite, got {self.omega}")
        if not np.isfinite(self.initial_heading):
            raise ValueError(f"SimConfig.initial_heading must be finite, got {self.initial_heading}")
        if not (np.isfinite(self.turns_per_place) and self.turns_per_place > 0):
            raise ValueError(f"SimConfig.turns_per_place must be positive, got {self.turns_per_place}")
        if not (np.isfinite(self.tick) and self.tick > 0):
            raise ValueError(f"SimConfig.tick must be a positive number of seconds, got {self.tick}")
        make_profile(self.profile, self.omega, PAPER_DURATION)  # reject a bad profile now, not mid-run
        self.camera.validate()
        self.odometry.validate()
        for name, rate in (("camera.rate", self.camera.rate), ("odometry.rate", self.odometry.rate)):
            self.ticks_per_sample(rate, name)

    def ticks_per_sample(self, rate: float, name: str = "rate") -> int:
        """Ticks between samples of a stream at ``rate`` Hz; the period must be a whole number of ticks."""
        ticks = 1.0 / (rate * self.tick)
        if abs(ticks - round(ticks)) > 1e-6 * ticks or round(ticks) < 1:
            raise ValueError(
                f"SimConfig.{name} = {rate} Hz: the period must be a whole number of ticks of {self.tick} s"
            )
        return int(round(ticks))

    def place_dwell_ticks(self) -> int:
        """Ticks spent at each place when the environment has several: ``turns_per_place`` nominal turns."""
        if self.omega == 0:
            raise ValueError("SimConfig.omega must be non-zero to turn at several places")
        return max(1, int(round(self.turns_per_place * 2 * np.pi / abs(self.omega) / self.tick)))

    def resolved_duration(self, n_places: int) -> float:
        """The run length in seconds (see ``duration``)."""
        if self.duration is not None:
            return float(self.duration)
        return PAPER_DURATION if n_places == 1 else n_places * self.place_dwell_ticks() * self.tick


def simulate(env: Environment | str, config: SimConfig | None = None, seed: int = 0) -> Recording:
    """Simulate one run: odometry, depth scans, ground truth and the place stream, as a Recording."""
    if isinstance(env, str):
        env = load_environment(env)
    cfg = config or SimConfig()
    if not (isinstance(seed, int | np.integer) and seed >= 0):
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    children = np.random.SeedSequence(int(seed)).spawn(len(_STREAMS))
    rngs = {name: np.random.default_rng(child) for name, child in zip(_STREAMS, children, strict=True)}

    duration = cfg.resolved_duration(len(env.places))
    need, have = SIM_BYTES_PER_S * duration, physical_memory()
    if have is not None and need > have:
        raise ValueError(f"SimConfig.duration {duration:g} s: the simulator holds every frame in memory, about "
                         f"{need / 1e9:.1f} GB for this long, and this machine has {have / 1e9:.1f} GB")  # fmt: skip
    n_ticks = int(round(duration / cfg.tick))
    profile = make_profile(cfg.profile, cfg.omega, duration)

    def heading(ticks: np.ndarray) -> np.ndarray:
        return cfg.initial_heading + profile.angle(ticks * cfg.tick)

    # place stream
    dwell = max(n_ticks, 1) if len(env.places) == 1 else cfg.place_dwell_ticks()
    place_ticks = np.arange(0, max(n_ticks, 1), dwell)
    place_id = np.arange(len(place_ticks)) % len(env.places)

    def place_of(ticks: np.ndarray) -> np.ndarray:
        return place_id[np.searchsorted(place_ticks, ticks, side="right") - 1]

    # odometry
    step = cfg.ticks_per_sample(cfg.odometry.rate)
    odom_ticks = np.arange(step, n_ticks + 1, step)
    true_rate = (heading(odom_ticks) - heading(odom_ticks - step)) / (step * cfg.tick)
    omega_meas, scale_error = measure_odometry(
        true_rate, cfg.odometry, (rngs["odom_scale"], rngs["odom_bias"], rngs["odom_noise"])
    )

    # depth scans
    cam = cfg.camera
    scan_ticks = np.arange(0, n_ticks + 1, cfg.ticks_per_sample(cam.rate))
    theta = heading(scan_ticks)
    bearings = cam.bearings()
    origins = env.places[place_of(scan_ticks)] + cam.offset * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    world = theta[:, None] + bearings[None, :]
    true_range = env.raycast(np.broadcast_to(origins[:, None, :], world.shape + (2,)), world)
    scans = measure_depth(true_range, bearings, cam, rngs["depth_noise"], rngs["depth_dropout"])

    gt_ticks = np.union1d(np.union1d([0], odom_ticks), scan_ticks)
    meta = {
        "simulator": __name__,
        "env": env.name,
        "env_source": env.source,
        "places": env.places.tolist(),
        "bounds": list(env.bounds),
        "seed": int(seed),
        "duration": duration,
        "config": asdict(cfg),
        "odom_scale_error": scale_error,
    }
    return Recording(
        odom_t=odom_ticks * cfg.tick,
        odom_omega=omega_meas,
        scan_t=scan_ticks * cfg.tick,
        scans=scans,
        ray_bearings=bearings,
        range_min=cam.range_min,
        range_max=cam.range_max,
        gt_t=gt_ticks * cfg.tick,
        gt_heading=wrap_angle(heading(gt_ticks)),
        gt_xy=env.places[place_of(gt_ticks)],
        place_t=place_ticks * cfg.tick,
        place_id=place_id,
        meta=_plain(meta),
    )


def _plain(obj: Any) -> Any:
    """Numpy scalars to Python ones, so ``repr(meta)`` round-trips through ``ast.literal_eval``."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(_plain(v) for v in obj)
    if isinstance(obj, np.generic):
        return obj.item()
    return obj
