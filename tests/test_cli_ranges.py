"""Numeric options outside their range are refused in one line, exit 2, before anything runs."""

from __future__ import annotations

import argparse
import math

import pytest

from neuromesh.cli import COMMANDS, NONZERO, POSITIVE, main, out_of_range
from neuromesh.cli import worker as worker_cli


def _required(tmp_path) -> dict[str, list[str]]:
    """Per command, the arguments it cannot parse without (all pointing at tmp_path)."""
    out = str(tmp_path / "out")
    return {
        "slam": ["--out", out],
        "sim": ["--env", "2", "--out", str(tmp_path / "x.npz")],
        "bench": ["--json", str(tmp_path / "b.json")],
        "run": [str(tmp_path / "none.nmnet"), "--steps", "5", "--out", out],
        "gateway": ["--ros2", "--duration", "1", "--out", out],
        "report": ["--out", out],
        "worker": ["--run", "r", "--worker", "0"],
    }


def _cases():
    import importlib

    for name, mod in COMMANDS.items():
        ranges = getattr(importlib.import_module(mod), "RANGES", {})
        for dest, bound in ranges.items():
            bad = {POSITIVE: ["0", "-1.5", "nan", "inf"], NONZERO: ["0", "nan", "inf"]}.get(bound)
            for v in bad or [str(bound - 1)]:
                yield name, dest, v


@pytest.mark.parametrize("command, dest, value", list(_cases()))
def test_an_option_out_of_range_is_one_line_and_exit_2(command, dest, value, tmp_path, capsys):
    option = "--" + dest.replace("_", "-")
    argv = _required(tmp_path)[command]
    if option in argv:  # replace a required option's value
        i = argv.index(option)
        argv = argv[:i] + argv[i + 2 :]
    argv = [*argv, option, value]
    rc = worker_cli.main(argv) if command == "worker" else main([command, *argv])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith(f"neuromesh {command}: {option} must be "), err
    assert f"got {value}" in err or f"got {float(value)}" in err, err
    assert not (tmp_path / "out").exists()  # refused before the command did anything


def test_every_command_with_numbers_declares_its_ranges():
    import importlib

    for name in ("slam", "sim", "bench", "run", "gateway", "report", "worker"):
        assert getattr(importlib.import_module(COMMANDS[name]), "RANGES", None), name


def test_out_of_range_bounds():
    ns = argparse.Namespace(n=3, t=0.5, none=None)
    assert out_of_range(ns, {"n": 3, "t": POSITIVE, "none": 1}) is None  # the least value is allowed
    assert out_of_range(ns, {"n": 4}) == "--n must be >= 4, got 3"
    for t in (0.0, -0.0, math.nan, math.inf, -1e-9):
        ns.t = t
        assert out_of_range(ns, {"t": POSITIVE}) == f"--t must be a positive number, got {t}"
