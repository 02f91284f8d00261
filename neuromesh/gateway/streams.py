"""Live sensor streams: samples that arrive while the mesh runs (from a robot driver's thread).

``LiveStreams`` offers the reading side of a ``Recording`` (stamp and value sequences, the camera's ray
bearings and range limits, ``place_at``), but its sequences grow: a driver appends samples from its own
thread and the gateway consumes them in stamp order at each step. Appends store the value before the
stamp, so whenever the gateway sees a stamp its value is already there (list appends are atomic under
the GIL; nothing else is shared).

A scan whose ray layout differs from the first scan's, or whose ranges do not match its bearings one to
one, is dropped and counted (``scan_wrong_layout``): the encoder's bins were fixed by that first scan,
and silently re-binning would shift every bearing.
"""

from __future__ import annotations

import numpy as np

from .recording import Recording


class LiveStreams:
    def __init__(self, place: int = 0):
        self.odom_t: list[float] = []
        self.odom_omega: list[float] = []
        self.scan_t: list[float] = []
        self.scans: list[np.ndarray] = []
        self.ray_bearings: np.ndarray | None = None
        self.range_min = 0.0
        self.range_max = np.inf
        self.place = place
        self.gt_t: list[float] = []
        self.gt_heading: list[float] = []
        self.counters = {"scan_wrong_layout": 0}

    def push_odom(self, t: float, omega: float) -> None:
        self.odom_omega.append(float(omega))
        self.odom_t.append(float(t))

    def push_scan(self, t: float, ranges, bearings, range_min: float, range_max: float) -> None:
        bearings = np.asarray(bearings, dtype=np.float64)
        ranges = np.asarray(ranges, dtype=np.float64)
        if ranges.shape != bearings.shape or bearings.ndim != 1:  # one range per bearing, or no scan at all
            self.counters["scan_wrong_layout"] += 1
            return
        if self.ray_bearings is None:
            self.ray_bearings, self.range_min, self.range_max = bearings.copy(), float(range_min), float(range_max)
        elif bearings.shape != self.ray_bearings.shape or not np.allclose(bearings, self.ray_bearings, atol=1e-6):
            self.counters["scan_wrong_layout"] += 1
            return
        self.scans.append(ranges.copy())
        self.scan_t.append(float(t))

    def push_truth(self, t: float, heading: float) -> None:
        self.gt_heading.append(float(heading))
        self.gt_t.append(float(t))

    def place_at(self, t) -> np.ndarray:
        return np.full(np.shape(t), self.place, dtype=np.int64)

    def to_recording(self, t0: float = 0.0) -> Recording:
        """What arrived, as a Recording with times relative to ``t0`` (for scoring and plotting a live run)."""
        # one length per stream, read once: a driver may still be appending while this runs
        n_o, n, n_g = len(self.odom_t), len(self.scan_t), len(self.gt_t)
        bearings = self.ray_bearings if self.ray_bearings is not None else np.zeros(0)
        return Recording(
            odom_t=np.array(self.odom_t[:n_o]) - t0,
            odom_omega=np.array(self.odom_omega[:n_o]),
            scan_t=np.array(self.scan_t[:n]) - t0,
            scans=np.array(self.scans[:n]).reshape(n, len(bearings)),
            ray_bearings=bearings,
            range_min=self.range_min,
            range_max=self.range_max if np.isfinite(self.range_max) else 1e9,
            gt_t=np.array(self.gt_t[:n_g]) - t0 if n_g else None,
            gt_heading=np.array(self.gt_heading[:n_g]) if n_g else None,
            meta={"source": "live", "t0": t0, **self.counters},
        )
