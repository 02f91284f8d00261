"""ROS sensor messages -> values in the Recording's conventions (SI units, REP 103 signs).

The bag reader and the live ROS 2 source both call these functions, so a scan from a bag and the same
scan from the wire become the same numbers. Works on messages deserialised by rosbags from either ROS 1
or ROS 2 definitions (they differ only in field case, e.g. ``CameraInfo.K`` vs ``.k``).

Range policy (REP 117 -> Recording): a return that is NaN, -inf or below ``range_min`` carries no usable
distance and becomes NaN ("dropout"); a return above ``range_max`` or +inf means "nothing within range"
and becomes +inf. Depth-image pixels follow the same rule after their optical-axis depth is turned into a
range along the pixel's ray.

Ray order: every depth source yields rays sorted by ascending bearing (clockwise-most first), bearings
wrapped to [-pi, pi). A LaserScan with a negative ``angle_increment`` or a 0..2pi sweep is reordered;
a depth image is read right-to-left, because image column u grows to the camera's right (clockwise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from neuromesh.gateway.recording import wrap_angle

ODOMETRY = "nav_msgs/msg/Odometry"
IMU = "sensor_msgs/msg/Imu"
LASER_SCAN = "sensor_msgs/msg/LaserScan"
IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE_COV_STAMPED = "geometry_msgs/msg/PoseWithCovarianceStamped"

OMEGA_TYPES = (ODOMETRY, IMU)
DEPTH_TYPES = (LASER_SCAN, IMAGE)
POSE_TYPES = (ODOMETRY, POSE_STAMPED, POSE_COV_STAMPED)

# encoding -> (numpy dtype without byte order, metres per unit); 0 is "no data" in every encoding
DEPTH_ENCODINGS: dict[str, tuple[str, float]] = {"16UC1": ("u2", 1e-3), "mono16": ("u2", 1e-3), "32FC1": ("f4", 1.0)}


class RosInputError(ValueError):
    """ROS input we cannot turn into a Recording; the message names the file, topic and offending value."""


def stamp_ns(msg) -> int:
    """Header stamp in integer nanoseconds (0 means the publisher left it unset)."""
    s = msg.header.stamp
    return int(s.sec) * 1_000_000_000 + int(s.nanosec)


def angular_z(msg, msgtype: str) -> float:
    """Yaw rate (rad/s, CCW positive) from Odometry twist or Imu angular velocity."""
    return float(msg.twist.twist.angular.z if msgtype == ODOMETRY else msg.angular_velocity.z)


def yaw_of_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Yaw of a quaternion, NaN if it is zero or not finite (an unset orientation is not a heading).

    Uses w^2+x^2-y^2-z^2 rather than 1-2(y^2+z^2) so an unnormalised quaternion gives the right yaw.
    """
    if not (np.isfinite([x, y, z, w]).all() and (x * x + y * y + z * z + w * w) > 0):
        return float("nan")
    return float(np.arctan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z))


def pose_yaw_xy(msg, msgtype: str) -> tuple[float, float, float]:
    """(yaw, x, y) of an Odometry, PoseStamped or PoseWithCovarianceStamped."""
    pose = msg.pose if msgtype == POSE_STAMPED else msg.pose.pose
    q = pose.orientation
    return yaw_of_quaternion(q.x, q.y, q.z, q.w), float(pose.position.x), float(pose.position.y)


def classify_ranges(r, range_min: float, range_max: float) -> np.ndarray:
    """Apply the range policy of the module docstring."""
    r = np.array(r, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        r[r > range_max] = np.inf
        r[~(r >= range_min)] = np.nan  # NaN compares False, so NaN, -inf and short returns all land here
    return r


@dataclass(frozen=True)
class ScanGeometry:
    """What fixes a LaserScan's rays; a bag's scans must all share one (a Recording has one bearing set)."""

    n: int
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float

    @classmethod
    def of(cls, msg) -> ScanGeometry:
        return cls(
            len(msg.ranges),
            float(msg.angle_min),
            float(msg.angle_increment),
            float(msg.range_min),
            float(msg.range_max),
        )

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """(ascending bearings, index order that puts the message's ranges into that order)."""
        b = wrap_angle(self.angle_min + self.angle_increment * np.arange(self.n))
        order = np.argsort(b, kind="stable")
        return b[order], order


def scan_ranges(msg, geometry: ScanGeometry, order: np.ndarray) -> np.ndarray:
    return classify_ranges(np.asarray(msg.ranges)[order], geometry.range_min, geometry.range_max)


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics that map image columns to bearings (only what a scanline needs)."""

    width: int
    height: int
    fx: float
    cx: float
    cy: float

    @classmethod
    def from_info(cls, msg) -> Camera:
        """From a CameraInfo; refuses uncalibrated (K = 0), binned or ROI-cropped cameras, whose K does
        not describe the image columns as delivered."""
        k = np.asarray(msg.k if hasattr(msg, "k") else msg.K, dtype=np.float64)
        if len(k) != 9 or not np.isfinite(k).all() or k[0] <= 0:
            raise RosInputError(f"CameraInfo K = {k.tolist()} is not a calibrated pinhole camera (fx must be > 0)")
        if max(msg.binning_x, msg.binning_y) > 1 or msg.roi.width or msg.roi.height:
            raise RosInputError(
                f"CameraInfo with binning ({msg.binning_x}, {msg.binning_y}) or ROI "
                f"({msg.roi.width}x{msg.roi.height}) is not supported"
            )
        return cls(int(msg.width), int(msg.height), float(k[0]), float(k[2]), float(k[5]))

    def column_tan(self) -> np.ndarray:
        """(u - cx) / fx per column: the ray's rightward slope in the camera frame."""
        return (np.arange(self.width) - self.cx) / self.fx

    def bearings(self) -> np.ndarray:
        """Ascending bearings of the columns read right-to-left. Camera x points right, so a column right
        of cx (positive slope) looks clockwise: alpha = -atan((u - cx) / fx)."""
        return -np.arctan(self.column_tan())[::-1]


@dataclass(frozen=True)
class DepthImageOptions:
    """How a depth image becomes one scanline, as depthimage_to_laserscan does it (same default range).

    ``rows`` is the band [start, stop) of image rows whose minimum valid range per column is taken;
    None means the single row through the principal point (round(cy)).
    """

    rows: tuple[int, int] | None = None
    range_min: float = 0.45
    range_max: float = 10.0

    def band(self, camera: Camera) -> tuple[int, int]:
        lo, hi = self.rows if self.rows is not None else (round(camera.cy), round(camera.cy) + 1)
        if not 0 <= lo < hi <= camera.height:
            raise RosInputError(f"depth row band [{lo}, {hi}) is outside the image's {camera.height} rows")
        return lo, hi


DEFAULT_DEPTH_IMAGE = DepthImageOptions()


def depth_image_metres(msg) -> np.ndarray:
    """(height, width) optical-axis depth in metres, NaN where the pixel has no data; honours ``step``
    (row padding) and ``is_bigendian``, which rosbags-image and naive reshapes ignore."""
    if msg.encoding not in DEPTH_ENCODINGS:
        raise RosInputError(f"unsupported depth image encoding {msg.encoding!r}; supported: {sorted(DEPTH_ENCODINGS)}")
    kind, scale = DEPTH_ENCODINGS[msg.encoding]
    dtype = np.dtype(kind).newbyteorder(">" if msg.is_bigendian else "<")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8)
    if step < w * dtype.itemsize or len(data) < h * step:
        raise RosInputError(
            f"{msg.encoding} image {w}x{h}: step {step} and {len(data)} data bytes are too short "
            f"(need step >= {w * dtype.itemsize} and {h * step} bytes)"
        )
    rows = data[: h * step].reshape(h, step)[:, : w * dtype.itemsize]
    with np.errstate(invalid="ignore"):  # a signalling NaN in a 32FC1 image warns when cast; it is no data
        z = rows.copy().view(dtype).reshape(h, w).astype(np.float64) * scale
    z[(z == 0) | np.isnan(z) | (z == -np.inf)] = np.nan
    return z


def image_ranges(msg, camera: Camera, options: DepthImageOptions) -> np.ndarray:
    """Scanline of ranges (ascending bearing order, see Camera.bearings) from one depth image.

    Each pixel's depth z is turned into the range along its ray, z * sqrt(1 + ((u - cx)/fx)^2), classified
    by the range policy, and each column keeps its nearest valid return over the row band (+inf only if
    all valid returns are beyond range, NaN if none is valid).
    """
    if (int(msg.width), int(msg.height)) != (camera.width, camera.height):
        raise RosInputError(
            f"depth image is {msg.width}x{msg.height} but its CameraInfo says {camera.width}x{camera.height}"
        )
    lo, hi = options.band(camera)
    z = depth_image_metres(msg)[lo:hi]
    r = classify_ranges(z * np.sqrt(1.0 + camera.column_tan() ** 2), options.range_min, options.range_max)
    return np.fmin.reduce(r, axis=0)[::-1]
