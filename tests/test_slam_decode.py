"""The map decoder's distances (nets/slam/decode.map_ranges) on hand-made polar profiles of known walls."""

import numpy as np
import pytest

from nets.slam import decode
from neuromesh.gateway.depth import DepthBins

BINS = DepthBins(level_edges=(0.5, 0.85, 1.2, 1.5))
N = 72
ANGLES = (np.arange(N) + 0.5) * 2 * np.pi / N


def levels_of(r: np.ndarray) -> np.ndarray:
    e = np.asarray(BINS.level_edges)
    lev = np.digitize(r, e) - 1
    lev[~np.isfinite(r) | (r < e[0]) | (r >= e[-1])] = -1
    return lev


def wall(d: float, normal: float) -> np.ndarray:
    """Ranges to an infinite flat wall at distance d whose nearest point is in direction ``normal``."""
    c = np.cos(ANGLES - normal)
    return np.where(c > 0.05, d / np.maximum(c, 1e-9), np.inf)


def errors(truth: np.ndarray, run: np.ndarray):
    lev = levels_of(truth)
    centre = decode.level_centres(BINS)[lev[run]]
    return np.abs(decode.map_ranges(lev, BINS)[run] - truth[run]), np.abs(centre - truth[run])


def test_a_flat_wall_is_read_from_where_it_crosses_the_level_edges():
    truth = wall(0.7, normal=1.0)
    lev = levels_of(truth)
    dip = np.nonzero(lev == 0)[0]  # nearer than 0.85 m: one run, with the next level on both sides
    assert 5 <= len(dip) and np.all(np.diff(dip) == 1) and lev[dip[0] - 1] == lev[dip[-1] + 1] == 1
    ours, centre = errors(truth, dip)
    assert ours.max() < 0.04 < centre.max()  # the centre is up to 10 cm off here
    assert ours.mean() < centre.mean() / 3


def test_a_surface_across_levels_is_interpolated_between_the_edges():
    # an oblique wall: the range grows through level 1 from the 0.85 m edge to the 1.2 m edge
    truth = wall(0.6, normal=0.3)
    lev = levels_of(truth)
    i0 = int(np.argmin(truth))
    ramp = np.nonzero(lev == 1)[0]
    ramp = ramp[(ramp > i0) & (ramp < i0 + N // 2)]  # the run on one side of the nearest point
    assert len(ramp) >= 3 and lev[ramp[0] - 1] == 0 and lev[ramp[-1] + 1] == 2
    ours, centre = errors(truth, ramp)
    assert ours.mean() < centre.mean() and ours.max() < 0.1 < centre.max()  # 1/cos is convex: a line overshoots
    r = decode.map_ranges(lev, BINS)[ramp]
    assert np.all(np.diff(r) > 0) and 0.85 < r[0] < r[-1] < 1.2  # from one edge towards the other


def test_a_run_too_wide_for_one_wall_keeps_the_level_centre():
    lev = np.full(N, 1)
    lev[10:50] = 0  # 200 degrees nearer than 0.85 m: no flat wall inside [0.5, 0.85) spans that
    r = decode.map_ranges(lev, BINS)
    np.testing.assert_allclose(r[10:50], decode.level_centres(BINS)[0])


@pytest.mark.parametrize("shape", ["unlearned neighbour", "nearer on both sides", "one level"])
def test_without_two_learned_edges_the_centre_stays(shape):
    lev = np.full(N, 2)
    if shape == "unlearned neighbour":
        lev[20:30], lev[30] = 1, -1
    elif shape == "nearer on both sides":
        lev[:] = 0
        lev[20:26] = 1
    r = decode.map_ranges(lev, BINS)
    run = np.arange(20, 30) if shape == "unlearned neighbour" else np.arange(20, 26)
    if shape == "one level":
        run = np.arange(N)
    np.testing.assert_allclose(r[run], decode.level_centres(BINS)[lev[run]])
    assert np.isnan(r[lev < 0]).all()


def test_directions_are_a_circle():
    lev = levels_of(wall(0.7, normal=0.05))  # the dip straddles direction 0
    for k in (0, 7, 36):
        np.testing.assert_allclose(decode.map_ranges(np.roll(lev, k), BINS), np.roll(decode.map_ranges(lev, BINS), k))
