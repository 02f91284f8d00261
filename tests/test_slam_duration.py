"""What the SLAM commands run: run lengths they cannot serve are refused before anything runs, naming the
value (shorter than one heading window: nothing to decode; longer than this machine's memory holds), and
the simulated profile is the one asked for."""

import json
import math

import numpy as np
import pytest

import nets.slam.run as slam_run
import nets.slam.world.sim as sim_mod
from nets.slam.report import ReportConfig
from nets.slam.run import MEMORY_BASE_B, MEMORY_PER_S_B, check_duration, run_slam
from nets.slam.world.geometry import load_environment
from nets.slam.world.sim import SimConfig, simulate
from neuromesh.cli import main


@pytest.mark.parametrize("bad", [0.0, 0.05, 0.0999, math.nan, math.inf, -1.0])
def test_too_short_or_not_finite_is_refused(bad):
    with pytest.raises(ValueError, match=r"duration must be a finite number of seconds, at least .*0\.1 s.*got"):
        check_duration(bad)


def test_the_memory_bound_uses_the_measured_growth(monkeypatch):
    monkeypatch.setattr(slam_run, "physical_memory", lambda: 1e9)
    longest = (1e9 - MEMORY_BASE_B) / MEMORY_PER_S_B  # ~330 s on a 1 GB machine
    assert 300 < longest < 400
    check_duration(longest - 1)
    msg = rf"duration {longest + 2:.0f} s: .* about 1\.0 GB .* has 1\.0 GB; split it into runs under {longest:.0f} s"
    with pytest.raises(ValueError, match=msg):
        check_duration(round(longest + 2))
    monkeypatch.setattr(slam_run, "physical_memory", lambda: None)  # an OS that does not say: no bound
    check_duration(1e12)


def test_this_machine_refuses_a_year(tmp_path, capsys):
    rc = main(["slam", "--duration", str(365 * 86400), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "keeps every spike" in err, err
    assert not (tmp_path / "out").exists()


def test_the_simulator_refuses_what_it_cannot_hold(monkeypatch):
    monkeypatch.setattr(sim_mod, "physical_memory", lambda: 1e9)
    env = load_environment("2")
    with pytest.raises(ValueError, match=r"SimConfig\.duration 20000 s: .* about 1\.5 GB"):
        simulate(env, SimConfig(duration=20000.0))
    assert simulate(env, SimConfig(duration=1.0)).duration == pytest.approx(1.0)


def test_commands_refuse_in_one_line(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["slam", "--duration", "0.05", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "got 0.05" in err, err
    assert not out.exists()
    with pytest.raises(ValueError, match="maze_duration must be"):
        ReportConfig(out=out, maze_duration=0.01)
    a_file = tmp_path / "notes.txt"
    a_file.write_text("mine")
    assert main(["slam", "--duration", "1", "--out", str(a_file)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--out {a_file}: exists and is not a directory" in err, err
    assert a_file.read_text() == "mine"


def test_the_shortest_run_decodes():
    """One heading window (100 steps) is enough for an estimate: the bump has not moved far from the start."""
    run = run_slam("2", 0, 0.1)
    assert run.metrics["steps"] == 100 and len(run.heading) >= 1
    assert np.isfinite(run.metrics["heading_error_mean_deg"]) and run.metrics["heading_error_mean_deg"] < 5


def test_the_command_simulates_the_profile_it_is_given(tmp_path):
    """--profile / --omega reach the simulator; metrics.json records what was simulated."""
    assert main(["slam", "--profile", "pauses", "--omega", "0.6", "--duration", "2", "--quiet", "--out",
                 str(tmp_path)]) == 0  # fmt: skip
    m = json.loads((tmp_path / "metrics.json").read_text())
    cfg = m["recording"]["config"]
    assert (m["recording"]["env"], cfg["profile"], cfg["omega"], cfg["duration"]) == ("2", "pauses", 0.6, 2.0)
    assert m["steps"] == 2000 and m["heading_error_mean_deg"] < 10


def test_the_command_turns_clockwise_for_a_negative_omega(tmp_path):
    """--omega is signed (counter-clockwise positive): -0.4 simulates a clockwise turn, which the ring
    follows through its other transition cells (it was refused as not positive)."""
    assert main(["slam", "--omega", "-0.4", "--duration", "20", "--quiet", "--out", str(tmp_path)]) == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["recording"]["config"]["omega"] == -0.4 and m["steps"] == 20000
    assert m["heading_error_mean_deg"] < 6 and m["heading_error_final_deg"] < 10


def test_the_command_turns_as_often_as_asked_at_each_place(tmp_path):
    """--turns-per-place reaches the simulator: the maze at 8 rad/s, 2 turns at each of its 15 places."""
    assert main(["slam", "--env", "maze", "--omega", "8", "--turns-per-place", "2", "--quiet", "--out",
                 str(tmp_path)]) == 0  # fmt: skip
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["recording"]["config"]["turns_per_place"] == 2.0
    assert m["steps"] == pytest.approx(15 * 2 * 2 * math.pi / 8 * 1000, abs=10)  # to the last sample
