"""A recorded sensor stream: odometry, depth scanlines and (optionally) ground truth.

This is the one data shape every sensor source produces and every consumer reads: the simulator
writes it, ROS bag readers produce it, the spike encoders and the baselines consume it. Keeping it a
plain bundle of numpy arrays (saved as one ``.npz``) means a user can build one from any logger.

Conventions (the same as ROS REP 103, so bags map over without sign flips):
  * times are seconds, monotonically non-decreasing within each stream;
  * heading (yaw) is radians, counter-clockwise positive from the world +x axis, wrapped to [-pi, pi);
  * angular velocity is rad/s, counter-clockwise positive;
  * ray bearings are egocentric radians relative to the heading, counter-clockwise (left) positive;
  * depth is metres along each ray; NaN marks a dropout / no return; +inf means "beyond range";
  * the optional place stream says which place cell is active from each time on (the robot's location
    is given, not estimated, in 1-D SLAM; the double-T maze visits several places).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FORMAT = "neuromesh-recording"
VERSION = 1


def wrap_angle(a):
    """Wrap radians to [-pi, pi)."""
    return (np.asarray(a, dtype=np.float64) + np.pi) % (2 * np.pi) - np.pi


def stamp_span(*streams) -> tuple[float, float]:
    """(first, last) finite stamp over the streams, (0, 0) if none. A NaN or infinite stamp cannot be
    placed in time: the gateway drops that sample (``*_bad_stamp``), and it must not move the span."""
    t = np.concatenate([np.asarray(a, np.float64).ravel() for a in streams]) if streams else np.zeros(0)
    t = t[np.isfinite(t)]
    return (float(t.min()), float(t.max())) if t.size else (0.0, 0.0)


@dataclass
class Recording:
    odom_t: np.ndarray  # (n_odom,) s
    odom_omega: np.ndarray  # (n_odom,) rad/s, as measured (noisy)
    scan_t: np.ndarray  # (n_scan,) s
    scans: np.ndarray  # (n_scan, n_rays) m; NaN = dropout
    ray_bearings: np.ndarray  # (n_rays,) rad, egocentric, CCW positive
    range_min: float
    range_max: float
    gt_t: np.ndarray | None = None  # (n_gt,) s
    gt_heading: np.ndarray | None = None  # (n_gt,) rad, wrapped
    gt_xy: np.ndarray | None = None  # (n_gt, 2) m, robot position in the world frame
    place_t: np.ndarray | None = None  # (n_place,) s, time from which place_id holds
    place_id: np.ndarray | None = None  # (n_place,) int, index of the active place cell
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.odom_t = np.asarray(self.odom_t, dtype=np.float64)
        self.odom_omega = np.asarray(self.odom_omega, dtype=np.float64)
        self.scan_t = np.asarray(self.scan_t, dtype=np.float64)
        self.scans = np.asarray(self.scans, dtype=np.float64)
        self.ray_bearings = np.asarray(self.ray_bearings, dtype=np.float64)
        for name in ("gt_t", "gt_heading", "gt_xy", "place_t"):
            if getattr(self, name) is not None:
                setattr(self, name, np.asarray(getattr(self, name), dtype=np.float64))
        if self.place_id is not None:
            self.place_id = np.asarray(self.place_id, dtype=np.int64)
        self.validate()

    @property
    def start(self) -> float:
        return stamp_span(self.odom_t, self.scan_t)[0]

    @property
    def duration(self) -> float:
        first, last = stamp_span(self.odom_t, self.scan_t)
        return last - first

    def first(self, seconds: float) -> Recording:
        """The samples of the first ``seconds`` (stamps up to ``start + seconds``): a quick look at a long bag.
        Samples with NaN or infinite stamps are kept (the gateway drops and counts them)."""
        end = self.start + seconds

        def keep(t):
            return ~(np.asarray(t) > end)  # NaN stamps compare False: kept

        o, s = keep(self.odom_t), keep(self.scan_t)
        g = None if self.gt_t is None else keep(self.gt_t)
        p = None if self.place_t is None else keep(self.place_t)
        return Recording(
            self.odom_t[o], self.odom_omega[o], self.scan_t[s], self.scans[s], self.ray_bearings, self.range_min,
            self.range_max, None if g is None else self.gt_t[g], None if g is None else self.gt_heading[g],
            None if g is None or self.gt_xy is None else self.gt_xy[g], None if p is None else self.place_t[p],
            None if p is None else self.place_id[p], dict(self.meta),
        )  # fmt: skip

    def validate(self) -> None:
        """Shape and ordering checks; the values themselves are policed by the gateway."""
        if self.odom_t.shape != self.odom_omega.shape or self.odom_t.ndim != 1:
            raise ValueError(
                f"recording: odom_t {self.odom_t.shape} and odom_omega {self.odom_omega.shape} must be equal 1-D shapes"
            )
        if self.scans.ndim != 2 or self.scans.shape[0] != self.scan_t.shape[0]:
            raise ValueError(f"recording: scans {self.scans.shape} must be (len(scan_t)={len(self.scan_t)}, n_rays)")
        if self.scans.shape[1] != self.ray_bearings.shape[0]:
            raise ValueError(
                f"recording: scans have {self.scans.shape[1]} rays but ray_bearings has {len(self.ray_bearings)}"
            )
        if not (0 <= self.range_min < self.range_max):
            raise ValueError(f"recording: need 0 <= range_min < range_max, got {self.range_min}, {self.range_max}")
        if (self.gt_t is None) != (self.gt_heading is None):
            raise ValueError("recording: gt_t and gt_heading must be given together")
        if self.gt_t is not None and self.gt_t.shape != self.gt_heading.shape:
            raise ValueError(f"recording: gt_t {self.gt_t.shape} != gt_heading {self.gt_heading.shape}")
        if self.gt_xy is not None and (self.gt_t is None or self.gt_xy.shape != (len(self.gt_t), 2)):
            raise ValueError("recording: gt_xy must be (len(gt_t), 2)")
        if (self.place_t is None) != (self.place_id is None):
            raise ValueError("recording: place_t and place_id must be given together")
        if self.place_t is not None and self.place_t.shape != self.place_id.shape:
            raise ValueError(f"recording: place_t {self.place_t.shape} != place_id {self.place_id.shape}")

    def place_at(self, t) -> np.ndarray:
        """Index of the active place cell at times t (0 everywhere when the recording has one place)."""
        t = np.asarray(t, dtype=np.float64)
        if self.place_t is None:
            return np.zeros(t.shape, dtype=np.int64)
        i = np.searchsorted(self.place_t, t, side="right") - 1
        return self.place_id[np.clip(i, 0, len(self.place_id) - 1)]

    def heading_at(self, t) -> np.ndarray:
        """Ground-truth heading interpolated (on the unwrapped angle) at times t."""
        if self.gt_t is None:
            raise ValueError("recording has no ground truth")
        return wrap_angle(np.interp(t, self.gt_t, np.unwrap(self.gt_heading)))

    def save(self, path: str | Path) -> None:
        arrays = {
            "odom_t": self.odom_t,
            "odom_omega": self.odom_omega,
            "scan_t": self.scan_t,
            "scans": self.scans,
            "ray_bearings": self.ray_bearings,
            "range": np.array([self.range_min, self.range_max]),
            "format": np.array([FORMAT]),
            "version": np.array([VERSION]),
            "meta": np.array([repr(self.meta)]),
        }
        for name in ("gt_t", "gt_heading", "gt_xy", "place_t", "place_id"):
            if getattr(self, name) is not None:
                arrays[name] = getattr(self, name)
        np.savez_compressed(Path(path), **arrays)

    @classmethod
    def load(cls, path: str | Path) -> Recording:
        import ast

        with np.load(Path(path), allow_pickle=False) as z:
            if "format" not in z or str(z["format"][0]) != FORMAT:
                raise ValueError(f"{path}: not a {FORMAT} file")
            if int(z["version"][0]) != VERSION:
                raise ValueError(f"{path}: recording version {int(z['version'][0])}, this reader knows {VERSION}")
            rng = z["range"]
            return cls(
                odom_t=z["odom_t"],
                odom_omega=z["odom_omega"],
                scan_t=z["scan_t"],
                scans=z["scans"],
                ray_bearings=z["ray_bearings"],
                range_min=float(rng[0]),
                range_max=float(rng[1]),
                **{k: (z[k] if k in z else None) for k in ("gt_t", "gt_heading", "gt_xy", "place_t", "place_id")},
                meta=ast.literal_eval(str(z["meta"][0])),
            )
