import json

import numpy as np

from neuromesh.cli import main
from neuromesh.gateway.recording import Recording


def test_sim_writes_a_recording_and_a_plot(tmp_path, capsys):
    out, png = tmp_path / "runs" / "e3.npz", tmp_path / "runs" / "e3.png"
    rc = main(["sim", "--env", "3", "--seed", "2", "--duration", "6", "--profile", "pauses", "--out", str(out),
               "--plot", str(png)])  # fmt: skip
    assert rc == 0
    rec = Recording.load(out)
    assert rec.meta["env"] == "3" and rec.meta["seed"] == 2 and rec.meta["config"]["profile"] == "pauses"
    assert rec.duration == 6.0 and rec.scans.shape == (121, 64)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    stdout = capsys.readouterr().out
    assert f"wrote {out}" in stdout and "odometry drift" in stdout


def test_same_seed_same_file_contents(tmp_path):
    for name in ("a", "b"):
        assert (
            main(["sim", "--env", "1", "--seed", "5", "--duration", "3", "--out", str(tmp_path / f"{name}.npz")]) == 0
        )
    a, b = Recording.load(tmp_path / "a.npz"), Recording.load(tmp_path / "b.npz")
    np.testing.assert_array_equal(a.scans, b.scans)
    np.testing.assert_array_equal(a.odom_omega, b.odom_omega)


def test_bad_environment_file_is_one_line_and_exit_code_2(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    env = {"format": "neuromesh-env", "version": 1, "name": "x", "places": [[0, 0]],
           "obstacles": [{"name": "wall", "points": [[1, 0], [1, 0]]}]}  # fmt: skip
    bad.write_text(json.dumps(env))
    rc = main(["sim", "--env", str(bad), "--out", str(tmp_path / "x.npz")])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert str(bad) in err and "obstacle 0 ('wall')" in err and "zero-length" in err
    assert not (tmp_path / "x.npz").exists()


def test_unknown_environment_name(tmp_path, capsys):
    assert main(["sim", "--env", "7", "--out", str(tmp_path / "x.npz")]) == 2
    assert "unknown environment '7'" in capsys.readouterr().err


def test_bag_options_without_a_bag_are_refused_before_simulating(tmp_path, capsys):
    """--format / --depth-as only shape the --to-bag output; alone they used to be ignored silently."""
    out = tmp_path / "x.npz"
    for extra in (["--format", "mcap"], ["--depth-as", "scan"]):
        assert main(["sim", "--env", "1", "--duration", "2", "--out", str(out), *extra]) == 2
        assert "give --to-bag too" in capsys.readouterr().err
    assert not out.exists()


def test_a_laserscan_bag_carries_the_simulated_scanner_exactly(tmp_path):
    """--depth-as scan simulates a scanner with evenly spaced rays over the camera's field of view (a LaserScan
    cannot carry a pinhole camera's columns); read back, the bag holds the same rays and ranges."""
    from neuromesh.gateway.ros import read_bag

    out, bag = tmp_path / "e2.npz", tmp_path / "e2_ros2"
    args = ["sim", "--env", "2", "--duration", "2", "--out", str(out), "--to-bag", str(bag)]
    assert main([*args, "--format", "mcap", "--depth-as", "scan"]) == 0
    rec, back = Recording.load(out), read_bag(bag, gt_topic="/odom")
    half = np.radians(30.0)
    np.testing.assert_allclose(rec.ray_bearings, -half + (np.arange(64) + 0.5) * 2 * half / 64, rtol=0, atol=1e-12)
    np.testing.assert_allclose(back.ray_bearings, rec.ray_bearings, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(back.scans, rec.scans.astype(np.float32))
    # the default stays the pinhole camera, whose columns are uniform in tan(bearing)
    assert main(["sim", "--env", "2", "--duration", "2", "--out", str(tmp_path / "p.npz")]) == 0
    tan = np.tan(Recording.load(tmp_path / "p.npz").ray_bearings)
    np.testing.assert_allclose(np.diff(tan), np.diff(tan)[0], rtol=1e-9)


def test_a_refused_bag_leaves_nothing_behind(tmp_path, capsys):
    taken = tmp_path / "e2.bag"
    taken.write_bytes(b"someone else's")
    out = tmp_path / "e2.npz"
    assert main(["sim", "--env", "2", "--duration", "1", "--out", str(out), "--to-bag", str(taken)]) == 2
    assert str(taken) in capsys.readouterr().err
    assert not out.exists() and taken.read_bytes() == b"someone else's"


def test_the_bag_line_names_the_command_that_scores_it(tmp_path, capsys):
    """sim --to-bag says where its bag keeps the ground truth, as the command to run; that command, run as
    printed, scores the heading (without --gt-topic the bag's heading is not scored)."""
    import shlex

    out, bag = tmp_path / "e2.npz", tmp_path / "e2.bag"
    assert main(["sim", "--env", "2", "--duration", "3", "--out", str(out), "--to-bag", str(bag)]) == 0
    line = capsys.readouterr().out.splitlines()[0]
    cmd = shlex.split(line[line.index("neuromesh slam ") : line.index(" scores")])
    assert main([*cmd[1:], "--quiet", "--out", str(tmp_path / "slam")]) == 0
    assert "heading error mean" in capsys.readouterr().err
