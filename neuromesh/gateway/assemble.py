"""A block's input spikes, assembled per step from what the encoders decided (compiled).

The gateway decides in numpy, per block, what drives each step: the speed cell that fires, the held scan
(if fresh) whose encoded neurons fire at this phase, the active place cell, the pulses. Expanding that
into each step's sorted gids was ~30 numpy calls a block (a repeat and a tile per scan, phase and role,
a sort per group, then a sort of them all), a third of the gateway's time, which was ~10 % of a SLAM
step in one process. Here it is two passes over the steps: count, then fill and sort each step's few
gids in place.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def assemble(speed, place, view_slot, phase, rules_ptr, rules, enc_ptr, enc_ids, pulse_span, pulse_ptr, pulse_gids):
    """The gids that fire at each step s of a block, sorted, each once: (ptr (n+1,), gids).

    ``speed[s]``, ``place[s]``: a gid, or -1 for none. ``view_slot[s]``: the held scan's slot, -1 for none
    (stale, or no scan yet). At phase ``phase[s]`` the view's rules are ``rules[rules_ptr[p]:rules_ptr[p+1]]``
    as (role, group base); the encoded neuron ids of slot j and role r are
    ``enc_ids[enc_ptr[2j + r]:enc_ptr[2j + r + 1]]``. Pulse k fires ``pulse_gids[pulse_ptr[k]:pulse_ptr[k+1]]``
    at the block offsets ``pulse_span[k, 0]`` .. ``pulse_span[k, 1]``; pulses may overlap anything.
    """
    n = speed.shape[0]
    ptr = np.zeros(n + 1, np.int64)
    for s in range(n):
        c = np.int64(speed[s] >= 0) + np.int64(place[s] >= 0)
        j = view_slot[s]
        if j >= 0:
            for r in range(rules_ptr[phase[s]], rules_ptr[phase[s] + 1]):
                c += enc_ptr[2 * j + rules[r, 0] + 1] - enc_ptr[2 * j + rules[r, 0]]
        for k in range(pulse_span.shape[0]):
            if pulse_span[k, 0] <= s <= pulse_span[k, 1]:
                c += pulse_ptr[k + 1] - pulse_ptr[k]
        ptr[s + 1] = ptr[s] + c
    gids = np.empty(ptr[n], np.int64)
    out = np.zeros(n + 1, np.int64)
    w = 0
    for s in range(n):
        a = e = ptr[s]
        if speed[s] >= 0:
            gids[e] = speed[s]
            e += 1
        if place[s] >= 0:
            gids[e] = place[s]
            e += 1
        j = view_slot[s]
        if j >= 0:
            for r in range(rules_ptr[phase[s]], rules_ptr[phase[s] + 1]):
                base = rules[r, 1]
                for i in range(enc_ptr[2 * j + rules[r, 0]], enc_ptr[2 * j + rules[r, 0] + 1]):
                    gids[e] = base + enc_ids[i]
                    e += 1
        for k in range(pulse_span.shape[0]):
            if pulse_span[k, 0] <= s <= pulse_span[k, 1]:
                for i in range(pulse_ptr[k], pulse_ptr[k + 1]):
                    gids[e] = pulse_gids[i]
                    e += 1
        gids[a:e].sort()
        start = w  # compacted in place (w <= a): each gid once
        for i in range(a, e):
            if w == start or gids[i] != gids[w - 1]:
                gids[w] = gids[i]
                w += 1
        out[s + 1] = w
    return out, gids[:w]
