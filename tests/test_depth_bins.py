import numpy as np
import pytest

from neuromesh.gateway.depth import NO_DATA, DepthBins


def test_levels_hand_computed():
    b = DepthBins(n_bins=4, bin_width=np.radians(10), level_edges=(0.5, 1.0, 2.0))
    # two rays per bin; bins span [-20,-10), [-10,0), [0,10), [10,20) degrees
    bearings = np.radians([-15, -12, -5, -1, 2, 8, 12, 18])
    scan = np.array([1.5, 0.7, np.nan, np.nan, 2.5, np.inf, 0.2, 1.99])
    # bin0: min(1.5, 0.7) = 0.7 -> level 0; bin1: all NaN -> no data;
    # bin2: min(2.5, inf) = 2.5 >= 2.0 -> free (2); bin3: min(0.2, 1.99) = 0.2 < 0.5 -> no data
    np.testing.assert_array_equal(b.levels(scan, bearings), [0, NO_DATA, 2, NO_DATA])


def test_edges_are_half_open():
    b = DepthBins(n_bins=1, bin_width=np.radians(10), level_edges=(0.5, 1.0, 2.0))
    assert b.levels(np.array([1.0]), np.zeros(1))[0] == 1
    assert b.levels(np.array([0.9999]), np.zeros(1))[0] == 0
    assert b.levels(np.array([2.0]), np.zeros(1))[0] == 2


def test_centres_and_out_of_fov_rays():
    b = DepthBins(n_bins=12)
    np.testing.assert_allclose(np.degrees(b.centres[[0, 5, 6, 11]]), [-27.5, -2.5, 2.5, 27.5])
    np.testing.assert_array_equal(b.bin_of_ray(np.radians([-31, -29, 29.9, 30.1])), [-1, 0, 11, -1])


@pytest.mark.parametrize("kw", [dict(n_bins=0), dict(bin_width=-1.0), dict(level_edges=(1.0, 0.5))])
def test_bad_parameters(kw):
    with pytest.raises(ValueError, match="DepthBins"):
        DepthBins(**kw)


def test_a_stack_of_scans_is_binned_row_by_row_as_a_plain_loop_would():
    """levels() on a stack (the gateway bins a block's scans at once) against the module docstring's rule
    applied ray by ray: the nearest non-NaN ray of each bin, rays outside the field of view ignored, a bin
    with no ray at all or only NaN rays without data, -inf nearer than any edge."""
    b = DepthBins(n_bins=6, bin_width=np.radians(5), level_edges=(0.3, 0.9, 1.3, 2.0))
    rng = np.random.default_rng(1)
    bearings = np.radians(np.sort(rng.uniform(-18, 18, 25)))
    bearings[bearings > np.radians(7)] = np.radians(-16)  # bin 5 gets no rays, bins 0 several
    scans = rng.choice([np.nan, np.inf, -np.inf, 0.1, 0.5, 1.0, 1.5, 2.5], (40, 25))
    want = np.full((40, 6), NO_DATA)
    for r, scan in enumerate(scans):
        for j in range(6):
            d = [x for x, k in zip(scan, b.bin_of_ray(bearings), strict=True) if k == j and not np.isnan(x)]
            if d and min(d) >= 0.3:
                want[r, j] = min(int(np.searchsorted(b.level_edges, min(d), side="right")) - 1, 3)
    got = b.levels(scans, bearings)
    np.testing.assert_array_equal(got, want)
    assert (want[:, 5] == NO_DATA).all() and len(np.unique(want)) == 5
    np.testing.assert_array_equal(b.levels(scans[7], bearings), want[7])
