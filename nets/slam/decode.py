"""Reading the SLAM network's spikes and weights back as numbers a person can check.

* heading: the circular population vector of HD spike counts in a sliding window (``window`` steps,
  100 ms by default); cell i stands for i x 5 degrees.
* map: for every allocentric direction k (cell k stands for (k + 1/2) x 5 degrees) the level whose
  place -> map weight is largest, if it exceeds the map neurons' read-out threshold; each such direction
  becomes a point at a distance read from the levels around it (``map_ranges``), rasterised on the
  20 x 20 grid over 4 m x 4 m.
* distributions: HD, OL and BI spike counts over a window, restricted to the headings around the HD
  bump, summarised as circular Gaussians (mean, std); the optimal product of the HD and OL Gaussians is
  the paper's eqs. (3)-(4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from neuromesh.gateway.depth import DepthBins


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def counts_in_windows(steps: np.ndarray, ids: np.ndarray, n: int, n_steps: int, window: int) -> np.ndarray:
    """(n_windows, n) spike counts in consecutive windows of ``window`` steps (the last partial one dropped)."""
    nw = n_steps // window
    keep = steps <= nw * window
    w = (steps[keep] - 1) // window
    out = np.zeros((nw, n), np.int64)
    np.add.at(out, (w, ids[keep]), 1)
    return out


def population_vector(counts: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Circular mean angle per row of counts (NaN where a row is empty)."""
    z = counts @ np.exp(1j * angles)
    out = np.angle(z)
    out[np.abs(z) == 0] = np.nan
    return out


def heading(hd_steps, hd_ids, n_hd: int, n_steps: int, window: int) -> tuple[np.ndarray, np.ndarray]:
    """(window centre steps, decoded heading in rad)."""
    c = counts_in_windows(np.asarray(hd_steps), np.asarray(hd_ids), n_hd, n_steps, window)
    centres = (np.arange(len(c)) + 0.5) * window
    return centres, population_vector(c, np.arange(n_hd) * 2 * np.pi / n_hd)


def level_centres(bins: DepthBins) -> np.ndarray:
    e = np.asarray(bins.level_edges)
    return (e[:-1] + e[1:]) / 2


def map_levels(weights: np.ndarray, n_levels: int, threshold: int) -> np.ndarray:
    """Winning level per direction from the place -> map weights (n_dirs * n_levels,), -1 where unlearned."""
    w = np.asarray(weights).reshape(-1, n_levels)
    lev = np.argmax(w, axis=1)
    lev[w.max(axis=1) <= threshold] = -1
    return lev


def map_ranges(levels: np.ndarray, bins: DepthBins) -> np.ndarray:
    """A distance per direction (NaN where unlearned), finer than the level's centre.

    A level is 35 cm deep, so its centre can put a wall 17 cm off, nearly a grid cell. Where the level
    changes between neighbouring directions, a continuous surface crosses that level's edge. So within a
    run of directions at one level, with learned levels on both sides:
    * between a nearer and a farther level, the distance goes linearly from one edge to the other;
    * between two farther levels, it is a flat wall whose nearest point is the run's middle, and which
      reaches the far edge b where the run ends: r = b cos(w / 2) / cos(angle from the middle), for a
      run w wide. A run too wide for one wall inside the level (b cos(w / 2) below the near edge) spans
      a corner, and keeps the centre;
    * otherwise (nearer levels on both sides, an unlearned neighbour) the level's centre.
    Checked on hand-made profiles in tests/test_slam_decode.py; docs/slam.md has what it does to the IoU."""
    levels = np.asarray(levels)
    n = len(levels)
    edges = np.asarray(bins.level_edges, dtype=float)
    r = np.where(levels >= 0, level_centres(bins)[np.maximum(levels, 0)], np.nan)
    width = 2 * np.pi / n
    starts = np.nonzero(levels != np.roll(levels, 1))[0]  # none: one level all round, nothing to read
    for s, e in zip(starts, np.roll(starts, -1), strict=True):
        lev, run = levels[s], (e - s) % n
        before, after = levels[(s - 1) % n], levels[e % n]
        if lev < 0 or before < 0 or after < 0:
            continue
        i = (s + np.arange(run)) % n
        pos = (np.arange(run) + 0.5) / run
        lo, hi = edges[lev], edges[lev + 1]
        if before != after:
            a, b = (hi if before > lev else lo), (hi if after > lev else lo)
            r[i] = a + (b - a) * pos
        elif before > lev and hi * np.cos(run * width / 2) >= lo:
            r[i] = hi * np.cos(run * width / 2) / np.cos((pos - 0.5) * run * width)
    return r


def map_points(levels: np.ndarray, bins: DepthBins, origin=(0.0, 0.0)) -> np.ndarray:
    """World (x, y) points of the learned directions (map frame = the robot's initial heading)."""
    r = map_ranges(levels, bins)
    k = np.nonzero(np.isfinite(r))[0]
    ang = (k + 0.5) * 2 * np.pi / len(levels)
    return np.stack([origin[0] + r[k] * np.cos(ang), origin[1] + r[k] * np.sin(ang)], axis=1)


@dataclass(frozen=True)
class Gaussian:
    mean: float  # rad
    std: float  # rad


def circular_gaussian(counts: np.ndarray, angles: np.ndarray) -> Gaussian | None:
    """Mean and standard deviation of a count distribution on a ring (std from the mean resultant
    length for wide distributions, the plain second moment around the mean for narrow ones)."""
    total = counts.sum()
    if total <= 0:
        return None
    mu = float(np.angle(np.sum(counts * np.exp(1j * angles))))
    d = wrap(angles - mu)
    return Gaussian(mu, float(np.sqrt(np.sum(counts * d**2) / total)))


def product(a: Gaussian, b: Gaussian) -> Gaussian:
    """The optimal posterior of two Gaussian cues, the paper's eqs. (3)-(4) (means combined on the ring)."""
    va, vb = a.std**2, b.std**2
    if va + vb == 0:
        return Gaussian(a.mean, 0.0)
    d = float(wrap(b.mean - a.mean))
    return Gaussian(float(wrap(a.mean + va / (va + vb) * d)), float(np.sqrt(va * vb / (va + vb))))


def bayes_check(hd_c: np.ndarray, ol_c: np.ndarray, bi_c: np.ndarray, half_width: int = 6):
    """Per window with BI activity: (window index, optimal product of the HD and OL Gaussians, the BI
    Gaussian, the HD Gaussian, the OL Gaussian), over the headings within ``half_width`` cells of the HD
    bump centre."""
    n = hd_c.shape[1]
    ang = np.arange(n) * 2 * np.pi / n
    out = []
    for i, (h, o, b) in enumerate(zip(hd_c, ol_c, bi_c, strict=True)):
        g1 = circular_gaussian(h, ang)
        if g1 is None or b.sum() == 0:
            continue
        c = int(round(g1.mean / (2 * np.pi / n))) % n
        sel = (np.arange(c - half_width, c + half_width + 1)) % n
        mask = np.zeros(n, bool)
        mask[sel] = True
        g2 = circular_gaussian(np.where(mask, o, 0), ang)
        g3 = circular_gaussian(np.where(mask, b, 0), ang)
        if g2 is None or g3 is None:
            continue
        out.append((i, product(g1, g2), g3, g1, g2))
    return out
