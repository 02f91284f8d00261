"""OL alone (map, sensory and inverse neurons as input groups, a hand-set map): the likelihood neurons'
rates against a brute-force match score, computed here from the map and the view by counting."""

import numpy as np

from nets.slam.net.clock import add_dither
from nets.slam.net.ol import add_ol
from nets.slam.net.params import PERIOD, PHASE_PLACE, SlamParams
from neuromesh.gateway.depth import NO_DATA
from neuromesh.gateway.encoders import level_neurons
from neuromesh.inputs import SpikeSchedule
from neuromesh.network import Network
from neuromesh.runtime.local import run_local

P = SlamParams()
N, F, L = P.n_hd, P.n_bins, P.n_levels
STEPS, SETTLE = 3200, 400


def run_ol(map_on, levels, free_on=None):
    """OL and IOL spike counts per heading after SETTLE steps, and OL spike trains (bool steps x N).

    ``map_on``: (N, L) bool, the map neurons the place cell recalls; ``free_on``: (N,) bool, the recalled
    free-space map neurons; ``levels``: the view, level per bin."""
    free_on = np.zeros(N, bool) if free_on is None else free_on
    net = Network(name="ol", seed=0)
    net.input("map", N * L)
    net.input("map_free", N)
    net.input("sensory", F * L)
    net.input("inverse", F * L)
    add_dither(net, P)
    add_ol(net, P)
    net.probe("ol", "spikes")
    net.probe("iol", "spikes")
    sens, inv = level_neurons(np.asarray(levels), L)
    t = np.arange(1, STEPS + 1)
    sched = SpikeSchedule()
    sched.add(net, "dither_start", [1], [0])
    recall = np.flatnonzero(map_on.ravel())  # neuron k * L + l
    # map neurons recalled at phase 1 reach the leaves one step later, at phase 2, where the gateway's
    # sensory and inverse spikes arrive; an input group's spike arrives in its own step
    ts = t[t % PERIOD == (PHASE_PLACE + 1) % PERIOD]
    sched.add(net, "map", np.repeat(ts, len(recall)), np.tile(recall, len(ts)))
    recall_free = np.flatnonzero(free_on)
    sched.add(net, "map_free", np.repeat(ts, len(recall_free)), np.tile(recall_free, len(ts)))
    sched.add(net, "sensory", np.repeat(ts, len(sens)), np.tile(sens, len(ts)))
    sched.add(net, "inverse", np.repeat(ts, len(inv)), np.tile(inv, len(ts)))
    r = run_local(net, STEPS, schedule=sched)
    out = {}
    for g in ("ol", "iol"):
        d = r[f"{g}:spikes"]
        trains = np.zeros((STEPS + 1, N), bool)
        trains[d.spike_steps, d.spike_ids] = True
        out[g] = trains[SETTLE + 1 :]
    return out


def brute_force(map_on, levels, free_on=None):
    """Matches M_h and mismatches X_h of heading h: for every bin j and level l, map neuron (h + j - 6, l)
    recalled and the camera seeing level l in bin j (a match), or seeing something else (a mismatch); for
    the free-space class of direction h + j - 6, the camera seeing nothing in range in bin j (a match) or a
    wall at any level (a mismatch)."""
    free_on = np.zeros(N, bool) if free_on is None else free_on
    M, X = np.zeros(N), np.zeros(N)
    for h in range(N):
        for j in range(F):
            if levels[j] == NO_DATA:
                continue
            k = (h + j - F // 2) % N
            for l in range(L):
                if map_on[k, l]:
                    M[h] += levels[j] == l
                    X[h] += levels[j] != l
            if free_on[k]:
                M[h] += levels[j] == L
                X[h] += levels[j] != L
    return M, X


def expected_rates(M, X):
    score = M - P.ol_beta * X
    ol = np.clip((score - P.ol_rate_lo) / (P.ol_rate_hi - P.ol_rate_lo), 0, 1)
    return ol, np.clip(X / P.iol_rate_hi, 0, 1)


def random_world(rng):
    # a polar map of walls: runs of one level, gaps (no entry), a few directions holding two levels
    runs = rng.integers(2, 9, size=30)
    lev = np.repeat(rng.integers(-1, L, size=30), runs)[:N]
    map_on = np.zeros((N, L), bool)
    map_on[np.flatnonzero(lev >= 0), lev[lev >= 0]] = True
    two = rng.choice(N, 4, replace=False)
    map_on[two, rng.integers(0, L, 4)] = True
    return map_on, lev < 0  # the free-space class where no level is mapped


def test_rates_follow_the_brute_force_score():
    rng = np.random.default_rng(3)
    for trial in range(2):
        map_on, free_on = random_world(rng)
        mapped = map_on.any(axis=1)
        full = [h for h in range(N) if mapped[(h + np.arange(F) - F // 2) % N].sum() >= F - 2]
        h_true = int(rng.choice(full))  # a heading that sees walls in (almost) every bin
        # the view from h_true of that map (first mapped level, free where unmapped), with a dropout bin and
        # one bin misread, so that no heading matches perfectly
        k = (h_true + np.arange(F) - F // 2) % N
        levels = np.where(map_on[k].any(axis=1), np.argmax(map_on[k], axis=1), L)
        levels[rng.integers(F)] = NO_DATA
        j = int(rng.integers(F))
        levels[j] = (levels[j] + 1) % (L + 1)
        M, X = brute_force(map_on, levels, free_on)
        want_ol, want_iol = expected_rates(M, X)
        got = run_ol(map_on, levels, free_on)
        got_ol, got_iol = got["ol"].mean(axis=0), got["iol"].mean(axis=0)
        # the dither has 17 levels: rates are exact to 1/34, plus the integrators' in-cycle ripple
        np.testing.assert_allclose(got_iol, want_iol, atol=0.05, err_msg=f"trial {trial}: IOL")
        np.testing.assert_allclose(got_ol, want_ol, atol=0.07, err_msg=f"trial {trial}: OL")
        assert np.corrcoef(got_ol, want_ol)[0, 1] > 0.98
        assert got_ol.argmax() in np.flatnonzero(want_ol == want_ol.max())
        assert want_ol.max() > 0.3 and (want_ol == 0).sum() > 10  # the comparison spans the whole range


def test_equal_scores_give_identical_spike_trains():
    # a long featureless wall: every heading whose window lies on it scores the same; those likelihood
    # neurons must spike at exactly the same steps (the shared dither), the higher-scoring ones at more
    map_on = np.zeros((N, L), bool)
    map_on[:30, 0] = True
    map_on[30:45, 1] = True
    levels = np.zeros(F, int)
    M, X = brute_force(map_on, levels)
    score = M - P.ol_beta * X
    trains = run_ol(map_on, levels)["ol"]
    ties = np.flatnonzero(score == score.max())
    assert len(ties) >= 10
    for h in ties[1:]:
        assert np.array_equal(trains[:, h], trains[:, ties[0]])
    lower = [h for h in range(N) if 0 < score[h] < score.max() and trains[:, h].any()]
    assert lower
    for h in lower:  # a lower score spikes only where the best ones do
        assert not (trains[:, h] & ~trains[:, ties[0]]).any()
