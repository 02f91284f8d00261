"""Depth scanline -> egocentric angular bins x distance levels.

The SNN's sensory neurons, the histogram Bayes filter and the map decoders must discretise depth
identically, or their comparison measures the discretisation rather than the method; this module is
that one discretisation.

A scan is cut into ``n_bins`` egocentric bins of ``bin_width`` radians centred on the optical axis
(bin 0 is the most clockwise, i.e. most negative bearing; bins increase counter-clockwise). Each bin
takes the minimum valid depth of its rays (the nearest obstacle, as depthimage_to_laserscan does) and
quantises it with ``level_edges`` (metres, increasing, length L + 1):

  * ``edges[l] <= d < edges[l+1]``  -> level ``l`` (0 = nearest)
  * ``d >= edges[-1]`` or ``+inf``   -> ``L`` ("free": nothing within the mapped range)
  * ``d < edges[0]`` or all rays NaN -> ``NO_DATA`` (-1): the bin carries no evidence
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NO_DATA = -1


@dataclass(frozen=True)
class DepthBins:
    n_bins: int = 12
    bin_width: float = np.radians(5.0)
    level_edges: tuple[float, ...] = (0.3, 0.9, 1.3, 2.0)

    def __post_init__(self) -> None:
        if self.n_bins < 1:
            raise ValueError(f"DepthBins.n_bins must be >= 1, got {self.n_bins}")
        if not (self.bin_width > 0 and np.isfinite(self.bin_width)):
            raise ValueError(f"DepthBins.bin_width must be a positive finite angle, got {self.bin_width}")
        e = np.asarray(self.level_edges, dtype=float)
        if len(e) < 2 or not np.all(np.isfinite(e)) or np.any(np.diff(e) <= 0) or e[0] < 0:
            raise ValueError(
                f"DepthBins.level_edges must be >= 2 increasing finite metres >= 0, got {self.level_edges}"
            )

    @property
    def n_levels(self) -> int:
        return len(self.level_edges) - 1

    @property
    def centres(self) -> np.ndarray:
        """Egocentric bearing of each bin centre (rad)."""
        return (np.arange(self.n_bins) - (self.n_bins - 1) / 2.0) * self.bin_width

    def bin_of_ray(self, bearings: np.ndarray) -> np.ndarray:
        """Bin index of each ray, or -1 for rays outside the binned field of view."""
        half = self.n_bins * self.bin_width / 2.0
        j = np.floor((np.asarray(bearings, dtype=float) + half) / self.bin_width).astype(np.int64)
        j[(j < 0) | (j >= self.n_bins)] = -1
        return j

    def levels(self, scan: np.ndarray, bearings: np.ndarray) -> np.ndarray:
        """Level per bin for one scan, or per row of a stack of scans (see module docstring)."""
        scan = np.asarray(scan, dtype=float)
        j = self.bin_of_ray(bearings)
        inside = np.nonzero(j >= 0)[0]
        inside = inside[np.argsort(j[inside], kind="stable")]  # the binned rays, bin by bin
        bins, first = np.unique(j[inside], return_index=True)
        nearest = np.full(scan.shape[:-1] + (self.n_bins,), np.nan)
        if len(inside):  # the nearest non-NaN ray of each bin (fmin skips NaN; all NaN: no data)
            nearest[..., bins] = np.fmin.reduceat(scan[..., inside], first, axis=-1)
        has_ray = ~np.isnan(nearest)
        nearest[~has_ray] = np.inf
        edges = np.asarray(self.level_edges)
        lev = np.searchsorted(edges, nearest, side="right") - 1  # edges[l] <= d < edges[l+1] -> l
        lev = np.minimum(lev, self.n_levels)  # beyond the last edge (incl. +inf) -> free
        lev[(nearest < edges[0]) | ~has_ray] = NO_DATA
        return lev.astype(np.int64)
