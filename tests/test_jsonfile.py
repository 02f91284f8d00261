"""Result files are JSON that a strict reader takes: what could not be measured is null, numpy is plain."""

import json
from pathlib import Path

import numpy as np

from neuromesh.cli import main
from neuromesh.jsonfile import plain, write_json


def refuse(name):
    raise ValueError(f"{name} is not JSON")


def test_non_finite_numbers_become_null_and_numpy_plain_numbers():
    doc = {
        "nan": float("nan"), "inf": np.float64("inf"), "-inf": -np.inf, "x": np.float32(0.5), "n": np.int64(3),
        "arr": np.array([1.0, np.nan]), "nested": ({1: [np.bool_(True), None, "s"]},), "path": Path("a/b"),
    }  # fmt: skip
    want = {"nan": None, "inf": None, "-inf": None, "x": 0.5, "n": 3, "arr": [1.0, None],
            "nested": [{"1": [True, None, "s"]}], "path": "a/b"}  # fmt: skip
    assert plain(doc) == want
    assert type(plain(np.int64(3))) is int and type(plain(np.float32(0.5))) is float


def test_the_file_parses_with_a_strict_reader(tmp_path):
    path = tmp_path / "m.json"
    write_json(path, {"a": float("nan"), "b": [np.inf, 2.5]})
    assert json.loads(path.read_text(), parse_constant=refuse) == {"a": None, "b": [None, 2.5]}
    assert "NaN" not in path.read_text() and "Infinity" not in path.read_text()


def test_a_run_with_no_bayesian_spikes_writes_null_and_says_so(tmp_path, capsys):
    """At 8 rad/s the maze's turns are too short to learn a map; BI, never enabled, never fires. Its
    comparison is NaN in memory, null in metrics.json (which a strict reader takes), and said in words."""
    args = ["slam", "--env", "maze", "--omega", "8", "--duration", "3", "--quiet", "--out", str(tmp_path)]
    assert main(args) == 0
    assert "BI vs optimal: no Bayesian spikes to compare" in capsys.readouterr().err
    m = json.loads((tmp_path / "metrics.json").read_text(), parse_constant=refuse)
    assert m["bi_mean_diff_deg"] is None and m["bi_std_diff_deg"] is None
    assert m["steps"] == 3000 and m["heading_error_mean_deg"] > 0


def test_an_empty_world_has_no_map_iou_and_says_so(tmp_path, capsys):
    """Nothing to see and nothing learned: the IoU is 0 / 0, null in the file and said in words."""
    env = tmp_path / "empty.json"
    env.write_text(json.dumps({"format": "neuromesh-env", "version": 1, "name": "empty", "obstacles": [],
                               "places": [[0, 0]]}))  # fmt: skip
    assert main(["slam", "--env", str(env), "--duration", "1", "--quiet", "--out", str(tmp_path / "o")]) == 0
    assert "map IoU undefined (no occupied cell within reach, none learned)" in capsys.readouterr().err
    assert json.loads((tmp_path / "o" / "metrics.json").read_text(), parse_constant=refuse)["map_iou"] is None
