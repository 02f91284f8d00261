"""`neuromesh run --schedule FILE`: a schedule that cannot be used is one line naming the file, exit 2."""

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
