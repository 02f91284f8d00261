"""`neuromesh run`'s inputs: a schedule that cannot be used, a zenoh config that cannot be read, an output
directory that already holds a run: one line naming the file, exit 2, nothing written."""

from __future__ import annotations

import numpy as np
import pytest

from neuromesh import netfile
from neuromesh.bench.workloads import build
from neuromesh.cli import main


@pytest.fixture(scope="module")
def netpath(tmp_path_factory):
    path = tmp_path_factory.mktemp("net") / "b3.nmnet"
    netfile.save(build("B3", 10)[0], path)  # input group 'poisson' of 5 neurons
    return path


def _write(path, kind):
    if kind == "garbage":
        path.write_bytes(b"not an archive")
    elif kind == "npy":  # one array, not an archive (np.load returned an ndarray: a TypeError escaped)
        with open(path, "wb") as f:
            np.save(f, np.arange(3))
    elif kind == "half":
        np.savez(path, **{"poisson.steps": np.array([1])})
    elif kind == "fraction":
        np.savez(path, **{"poisson.steps": np.array([1.5]), "poisson.ids": np.array([0])})
    elif kind == "unknown":
        np.savez(path, **{"nope.steps": np.array([1]), "nope.ids": np.array([0])})


@pytest.mark.parametrize(
    "kind, msg",
    [
        ("garbage", "cannot read the schedule (not a .npz archive)"),
        ("npy", "a schedule is a .npz archive of '<group>.steps' and '<group>.ids' arrays"),
        ("half", "group 'poisson' needs both 'poisson.steps' and 'poisson.ids'"),
        ("fraction", "spike schedule for 'poisson': steps must hold integers, got 1.5"),
        ("unknown", "'nope' is not an input group of the network"),
        ("missing", "cannot read the schedule (No such file or directory)"),
    ],
)
def test_a_bad_schedule_is_one_line_naming_the_file(netpath, tmp_path, capsys, kind, msg):
    sched = tmp_path / "s.npz"
    _write(sched, kind)
    rc = main(["run", str(netpath), "--workers", "1", "--steps", "5", "--out", str(tmp_path / "out"),
               "--schedule", str(sched)])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and err.startswith(f"neuromesh run: {sched}: "), err
    assert msg in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "text, msg",
    [("{ garbage", "line 1, column 1: expected array"), (None, "No such file or directory")],
)
def test_a_bad_zenoh_config_is_one_line(netpath, tmp_path, capsys, text, msg):
    cfg = tmp_path / "z.json5"
    if text is not None:
        cfg.write_text(text)
    rc = main(["run", str(netpath), "--workers", "1", "--steps", "5", "--out", str(tmp_path / "out"),
               "--config", str(cfg)])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and f"neuromesh run: zenoh config {cfg}: " in err and msg in err, err
    from neuromesh.cli import worker

    assert worker.main(["--run", "r", "--worker", "0", "--config", str(cfg)]) == 2  # a worker on another host
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"neuromesh worker: zenoh config {cfg}: " in err and msg in err, err


def test_a_second_run_into_the_same_directory_is_refused_and_the_first_kept(netpath, tmp_path, capsys):
    """The launcher used to overwrite the first run's manifest, then fail in the worker on its trace file."""
    out = tmp_path / "out"
    argv = ["run", str(netpath), "--workers", "1", "--steps", "5", "--out", str(out)]
    assert main(argv) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.strip() == f"neuromesh run: {out}: already holds a run (manifest.json); trace into a new directory"
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    assert main(["slam", "--env", "2", "--duration", "0.1", "--trace", "--quiet", "--out", str(out)]) == 2
    assert "already holds a run" in capsys.readouterr().err


@pytest.mark.parametrize(
    "extra, msg",
    [
        (["--spawn", "0,a"], "--spawn must list worker numbers separated by commas, got '0,a'"),
        # TEST-NET-1 (RFC 5737) is no address of this machine: binding fails, nothing is sent
        (["--host", "192.0.2.1"], "cannot listen on host '192.0.2.1' (Cannot assign requested address)"),
    ],
)
def test_bad_launch_options_end_in_one_line_naming_them(netpath, tmp_path, capsys, extra, msg):
    rc = main(["run", str(netpath), "--workers", "1", "--steps", "5", "--out", str(tmp_path / "out"), *extra])
    err = capsys.readouterr().err
    assert rc == 2 and msg in err and err.strip().splitlines()[-1].startswith("neuromesh run: "), err
