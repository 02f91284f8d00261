"""Sensor models: a Kinect-like depth scanline and a drifting odometry gyro.

Gazebo's TurtleBot sensors are nearly perfect, which would make the SNN's visual correction of
odometry untestable; these models add the errors real ones have (see the notes, section 7):

  * depth: axial noise sigma(z) = a + b (z - z0)^2 m (Nguyen, Izadi & Lovell 2012) on the depth z along
    the optical axis, random dropouts (NaN), no return below ``range_min`` (NaN) and ``+inf`` for no
    hit or beyond ``range_max``; values are ranges along each ray, as in a ROS LaserScan;
  * odometry: omega_meas = (1 + eps_s) omega + b(t) + n with a per-run scale error eps_s ~ U(-scale, scale),
    a bias random walk b and white noise n.

Each noise source draws from its own generator, so changing one model's parameters (or the number of
rays) leaves the other streams' draws unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DepthCameraConfig:
    """A depth camera reduced to one scanline of ``n_rays`` pinhole columns, or (``rays="uniform"``) a
    scanner whose rays are evenly spaced over the same field of view, as a LaserScan carries them."""

    fov_deg: float = 60.0  # horizontal field of view (the lab's Gazebo TurtleBot Kinect)
    n_rays: int = 64  # columns kept from the (e.g. 640-wide) image
    rate: float = 20.0  # Hz (the Gazebo sensor update rate)
    range_min: float = 0.3  # m; closer returns are lost (NaN), as on a Kinect
    range_max: float = 6.0  # m; farther returns read +inf
    noise_a: float = 0.0012  # m, axial noise at z0
    noise_b: float = 0.0019  # m / m^2, growth of the axial noise away from z0
    noise_z0: float = 0.4  # m
    dropout: float = 0.01  # probability that a ray returns nothing (NaN)
    offset: float = 0.0  # m, camera ahead of the rotation centre along the heading (TurtleBot ~0.1)
    rays: str = "pinhole"  # "pinhole": uniform in tan(bearing), image columns; "uniform": uniform in bearing

    def validate(self) -> None:
        _positive("camera.fov_deg", self.fov_deg)
        if not self.fov_deg < 180.0:
            raise ValueError(f"SimConfig.camera.fov_deg must be < 180 for a pinhole camera, got {self.fov_deg}")
        if self.rays not in ("pinhole", "uniform"):
            raise ValueError(f"SimConfig.camera.rays must be 'pinhole' or 'uniform', got {self.rays!r}")
        if not (isinstance(self.n_rays, int) and self.n_rays >= 1):
            raise ValueError(f"SimConfig.camera.n_rays must be an integer >= 1, got {self.n_rays!r}")
        _positive("camera.rate", self.rate)
        _positive("camera.range_max", self.range_max)
        if not (0.0 <= self.range_min < self.range_max):
            raise ValueError(
                f"SimConfig.camera needs 0 <= range_min < range_max, got {self.range_min}, {self.range_max}"
            )
        for name in ("noise_a", "noise_b", "offset"):
            _non_negative(f"camera.{name}", getattr(self, name))
        _finite("camera.noise_z0", self.noise_z0)
        if not (0.0 <= self.dropout <= 1.0):
            raise ValueError(f"SimConfig.camera.dropout must be a probability in [0, 1], got {self.dropout}")

    def bearings(self) -> np.ndarray:
        """Egocentric bearing of each ray (rad, CCW positive, ascending), at the centres of ``n_rays`` equal
        cells across the field of view: for a pinhole camera the cells are pixel columns, so the spacing is
        uniform in tan(bearing), not in bearing."""
        u = (2 * np.arange(self.n_rays) + 1) / self.n_rays - 1.0
        half = np.radians(self.fov_deg) / 2
        return np.arctan(np.tan(half) * u) if self.rays == "pinhole" else half * u

    def sigma(self, z: np.ndarray) -> np.ndarray:
        """Axial depth noise standard deviation (m) at axial depth z (m)."""
        return self.noise_a + self.noise_b * (np.asarray(z) - self.noise_z0) ** 2


@dataclass(frozen=True)
class OdometryConfig:
    """A gyro / wheel-odometry angular-rate sensor with scale error, bias drift and white noise."""

    rate: float = 100.0  # Hz
    scale: float = 0.03  # eps_s ~ U(-scale, scale), drawn once per run
    bias_walk: float = 0.002  # rad/s/sqrt(s): b grows like bias_walk * sqrt(t), from b(0) = 0
    noise: float = 0.005  # rad/s, white noise standard deviation per sample

    def validate(self) -> None:
        _positive("odometry.rate", self.rate)
        for name in ("scale", "bias_walk", "noise"):
            _non_negative(f"odometry.{name}", getattr(self, name))


def measure_depth(
    true_range: np.ndarray,
    bearings: np.ndarray,
    cam: DepthCameraConfig,
    noise_rng: np.random.Generator,
    dropout_rng: np.random.Generator,
) -> np.ndarray:
    """Noisy ranges (m) for true ranges ``(n_scans, n_rays)`` (inf = no hit) along egocentric ``bearings``."""
    r = np.asarray(true_range, dtype=np.float64)
    cos_b = np.cos(bearings)
    z = r * cos_b
    xi = noise_rng.standard_normal(r.shape)  # drawn for every ray, hit or not, so the stream stays aligned
    hit = np.isfinite(z)
    out = np.full(r.shape, np.inf)
    out[hit] = ((z + cam.sigma(np.where(hit, z, 0.0)) * xi) / cos_b)[hit]
    out[out > cam.range_max] = np.inf
    out[out < cam.range_min] = np.nan
    out[dropout_rng.random(r.shape) < cam.dropout] = np.nan
    return out


def measure_odometry(
    true_omega: np.ndarray,
    odo: OdometryConfig,
    rngs: tuple[np.random.Generator, np.random.Generator, np.random.Generator],
) -> tuple[np.ndarray, float]:
    """Measured rates for true (interval-mean) rates sampled at ``odo.rate``; also returns eps_s.

    ``rngs`` are the scale, bias and white-noise generators.
    """
    scale_rng, bias_rng, noise_rng = rngs
    w = np.asarray(true_omega, dtype=np.float64)
    eps = float(scale_rng.uniform(-odo.scale, odo.scale))
    bias = np.cumsum(bias_rng.standard_normal(w.shape)) * odo.bias_walk * np.sqrt(1.0 / odo.rate)
    return (1.0 + eps) * w + bias + odo.noise * noise_rng.standard_normal(w.shape), eps


def _finite(name: str, v: float) -> None:
    if not np.isfinite(v):
        raise ValueError(f"SimConfig.{name} must be finite, got {v}")


def _positive(name: str, v: float) -> None:
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"SimConfig.{name} must be a positive finite number, got {v}")


def _non_negative(name: str, v: float) -> None:
    if not (np.isfinite(v) and v >= 0):
        raise ValueError(f"SimConfig.{name} must be a finite number >= 0, got {v}")
