"""When the visual correction is on: at each place only once that place's map has had its first turn.

The windows are checked against a step-by-step count, and the gateway's ``bi_enable`` spikes on a
simulated maze with revisits against the place track itself."""

import json

import numpy as np
import pytest

from nets.slam.gateway_process import GatewaySpec
from nets.slam.net.build import build_slam_network, correction_windows
from nets.slam.net.params import SlamParams
from nets.slam.world.sim import SimConfig, simulate
from neuromesh.cli import main


def windows_by_counting(place: np.ndarray, learn: int) -> list[tuple[int, int]]:
    seen: dict[int, int] = {}
    out: list[list[int]] = []
    for s in range(1, len(place)):
        k = int(place[s])
        if seen.get(k, 0) >= learn:
            if out and out[-1][1] == s - 1:
                out[-1][1] = s
            else:
                out.append([s, s])
        seen[k] = seen.get(k, 0) + 1
    return [(a, b) for a, b in out]


def test_one_place_is_corrected_from_the_step_after_its_first_turn():
    assert correction_windows(np.zeros(1001, int), 700) == [(701, 1000)]
    assert correction_windows(np.zeros(1001, int), 0) == [(1, 1000)]
    assert correction_windows(np.zeros(1001, int), 1000) == []


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("learn", [0, 1, 7, 40])
def test_windows_equal_a_step_by_step_count_of_each_place(seed, learn):
    rng = np.random.default_rng(seed)
    runs = rng.integers(1, 30, size=40)  # dwell times, with places revisited in any order
    place = np.repeat(rng.integers(0, 5, size=40), runs)
    got = correction_windows(place, learn)
    assert got == windows_by_counting(place, learn)
    assert all(a <= b for a, b in got) and all(b + 1 < a for (_, b), (a, _) in zip(got, got[1:], strict=False))


def test_the_gateway_enables_the_correction_at_learned_places_only():
    """Maze, 0.157 s per place: its 15 places, then places 0-3 again. With 100 steps to learn, every first
    visit is corrected from its 101st step (counted from step 1), every revisit at once."""
    p = SlamParams(n_places=15)
    rec = simulate("maze", SimConfig(duration=3.0, turns_per_place=0.01), seed=0)
    steps, learn = 3000, 100
    net = build_slam_network(p)
    spec = GatewaySpec(GatewaySpec.params_dict(p), True, 0, steps, 0.0, 0.0, learn)
    ptr, gids = spec.gateway(net, rec).gids_block(1, steps)
    enable = net.groups["bi_enable"].base
    fired = np.array([enable in gids[ptr[s] : ptr[s + 1]] for s in range(steps)])
    place = rec.place_at(p.dt * np.arange(steps + 1))
    assert len(np.unique(place)) == 15 and place[-1] < place[1500]  # revisits
    want = np.zeros(steps, bool)
    for s in range(1, steps + 1):
        want[s - 1] = np.count_nonzero(place[1:s] == place[s]) >= learn
    np.testing.assert_array_equal(fired, want)
    assert 0 < want.sum() < steps and want[-1]  # the last steps revisit place 3, learned in its first visit


def strict_json(path):
    def refuse(name):
        raise ValueError(f"{path}: {name} is not JSON")

    return json.loads(path.read_text(), parse_constant=refuse)


def test_a_maze_of_one_turn_per_place_is_never_corrected(tmp_path):
    """Each place gets one turn and is not revisited, so a place is learned only as the robot leaves it
    (the correction is on for the last ~75 steps of each turn: the odometry's turn, which sets how long
    learning takes, is a little faster than the true one), and the heading is the odometry-only run's,
    to the bit. Before, the correction ran at every new place against its half-learned map (here 10.39
    deg against 11.77; in the full maze at 0.4 rad/s, seed 0, 79 deg against odometry's 40)."""
    args = ["slam", "--env", "maze", "--omega", "2", "--duration", "8", "--quiet"]
    assert main([*args, "--out", str(tmp_path / "vis")]) == 0
    assert main([*args, "--no-visual", "--out", str(tmp_path / "novis")]) == 0
    vis, novis = strict_json(tmp_path / "vis" / "metrics.json"), strict_json(tmp_path / "novis" / "metrics.json")
    for k in ("heading_error_mean_deg", "heading_error_std_deg", "heading_error_final_deg"):
        assert vis[k] == novis[k] and vis[k] > 1
