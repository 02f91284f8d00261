"""``neuromesh trace info|raster|state|rates|export`` on real run directories, and its bad-input errors."""

import csv
import json

import matplotlib.image as mpimg
import numpy as np
import pytest

import neuromesh.trace as nt
from neuromesh.cli import main
from neuromesh.trace import plots
from tests.test_trace_util import traced_run

SEED = 4


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("trace") / "run"
    traced_run(d, SEED, workers=2, flush_steps=5)
    return d


def _cli(capsys, *argv) -> tuple[int, str, str]:
    rc = main(["trace", *map(str, argv)])
    out, err = capsys.readouterr()
    return rc, out, err


def _changed_pixels(png, blank_png, blank_fig) -> int:
    """Pixels inside the axes that differ between a plot and the same plot without data."""
    a, b = mpimg.imread(png)[..., :3], mpimg.imread(blank_png)[..., :3]
    assert a.shape == b.shape
    h = a.shape[0]
    x0, y0, x1, y1 = blank_fig.axes[0].get_window_extent().extents
    box = (slice(int(h - y1) + 2, int(h - y0) - 2), slice(int(x0) + 2, int(x1) - 2))
    return int((np.abs(a[box] - b[box]).max(axis=2) > 0.05).sum())


def test_info_summarises_run_files_probes_counters(run_dir, capsys):
    rc, out, _ = _cli(capsys, "info", run_dir)
    t = nt.open(run_dir)
    assert rc == 0
    assert f"run {t.run_id}: complete" in out and f"complete through step {t.end_step}" in out
    assert "worker 0: worker-0.nmtrace complete through step" in out and "closed cleanly" in out
    for name in t.probes:
        assert name in out
    assert "syn_events" in out and "barrier wait s" in out


def test_raster_png_shows_the_spikes(run_dir, tmp_path, capsys):
    t = nt.open(run_dir)
    steps, ids = t.spikes("g0")
    n = t.groups["g0"]["n"]
    rc, out, _ = _cli(capsys, "raster", run_dir, "--group", "g0", "--out", tmp_path / "r.png")
    assert rc == 0 and f"{len(steps)} spikes" in out
    blank = plots.raster(tmp_path / "blank.png", steps[:0], ids[:0], title="x", t_range=(1, t.end_step),
                         id_range=(0, n - 1))  # fmt: skip
    assert _changed_pixels(tmp_path / "r.png", tmp_path / "blank.png", blank) > 100
    ax = blank.axes[0]
    assert ax.get_xlabel() == "time step" and ax.get_ylabel() == "neuron id"
    # a window and an id range select what is drawn
    rc, out, _ = _cli(capsys, "raster", run_dir, "--group", "g0", "--from", 10, "--to", 20, "--ids", "0:1",
                      "--out", tmp_path / "w.png")  # fmt: skip
    k = int(((steps >= 10) & (steps <= 20) & (ids <= 1)).sum())
    assert rc == 0 and f": {k} spikes" in out


def test_state_png_has_units_and_lines(run_dir, tmp_path, capsys):
    t = nt.open(run_dir)
    steps, ids, values = t.state("g1", "v")
    rc, out, _ = _cli(capsys, "state", run_dir, "--group", "g1", "--var", "v", "--out", tmp_path / "v.png")
    assert rc == 0 and f"{min(8, len(ids))} neurons x {len(steps)} samples" in out
    blank = plots.series(tmp_path / "blank.png", steps, values[:, :0], [], var="v", title="x")
    assert _changed_pixels(tmp_path / "v.png", tmp_path / "blank.png", blank) > 100
    full = plots.series(tmp_path / "f.png", steps, values, [f"neuron {i}" for i in ids], var="u", title="T")
    assert full.axes[0].get_xlabel() == "time step" and "integer units" in full.axes[0].get_ylabel()
    assert full.axes[0].get_title() == "T"
    rc, _, err = _cli(capsys, "state", run_dir, "--group", "g1", "--ids", "0,99", "--out", tmp_path / "x.png")
    assert rc == 2 and "ids [99] are outside group 'g1'" in err


def test_rates_heatmap(run_dir, tmp_path, capsys):
    t = nt.open(run_dir)
    steps, ids = t.spikes("g0")
    n = t.groups["g0"]["n"]
    rc, out, _ = _cli(capsys, "rates", run_dir, "--group", "g0", "--bin", 5, "--out", tmp_path / "h.png")
    assert rc == 0 and "bins of 5 steps" in out
    blank = plots.rates(tmp_path / "blank.png", steps[:0], ids[:0], title="x", t_range=(1, t.end_step),
                        id_range=(0, n - 1), bin_steps=5)  # fmt: skip
    assert _changed_pixels(tmp_path / "h.png", tmp_path / "blank.png", blank) > 100
    assert blank.axes[0].get_ylabel() == "neuron id"
    assert "spikes per 1000 steps" in blank.axes[1].get_ylabel()  # the colour bar


def test_export_npz_and_csv(run_dir, tmp_path, capsys):
    t = nt.open(run_dir)
    rc, _, _ = _cli(capsys, "export", run_dir, "--out", tmp_path / "t.npz")
    assert rc == 0
    z = np.load(tmp_path / "t.npz")
    np.testing.assert_array_equal(z["g0_spikes_steps"], t.spikes("g0")[0])
    root = t.groups["g1"]["compartments"][-1]
    np.testing.assert_array_equal(z[f"g1_{root}_v_values"], t.state("g1", "v")[2])
    np.testing.assert_array_equal(z["counters_core"], t.counters.core)
    assert json.loads(str(z["manifest"]))["run_id"] == t.run_id
    rc, _, _ = _cli(capsys, "export", run_dir, "--out", tmp_path / "csv", "--format", "csv")
    assert rc == 0
    with (tmp_path / "csv" / "g0_spikes.csv").open() as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["step", "id"]
    np.testing.assert_array_equal(np.array(rows[1:], int), np.stack(t.spikes("g0"), 1))
    with (tmp_path / "csv" / "counters_cores.csv").open() as f:
        header = next(csv.reader(f))
    assert header == ["step", "core", *nt.CORE_COUNTERS]  # every counter the kernel keeps has its name


def _bad_runs(tmp_path, run_dir):
    """(argv, what the one-line error must say)."""
    no_manifest = tmp_path / "empty"
    no_manifest.mkdir()
    torn_manifest = tmp_path / "torn"
    torn_manifest.mkdir()
    (torn_manifest / "manifest.json").write_text((run_dir / "manifest.json").read_text()[:100])
    corrupt = tmp_path / "corrupt"
    corrupt.mkdir()
    for f in run_dir.iterdir():
        if f.is_file():
            (corrupt / f.name).write_bytes(f.read_bytes())
    data = bytearray((corrupt / "worker-0.nmtrace").read_bytes())
    data[200] ^= 0xFF
    (corrupt / "worker-0.nmtrace").write_bytes(bytes(data))
    return [
        (["info", tmp_path / "nope"], "no such run directory"),
        (["info", no_manifest], "not a run directory (no manifest.json)"),
        (["raster", torn_manifest, "--group", "g0"], "unreadable manifest"),
        (["info", corrupt], "fails its checksum and is not the last (corrupt)"),
        (["raster", run_dir, "--group", "nope"], "no group 'nope'"),
        (["rates", run_dir, "--group", "g0", "--from", 1, "--to", 99999], "window 1-99999 is outside"),
        (["raster", run_dir, "--group", "g0", "--from", 30, "--to", 10], "--from 30 is after --to 10"),
        (["raster", run_dir, "--group", "g0", "--ids", "0:999"], "ids 0:999 are outside group 'g0'"),
        (["state", run_dir, "--group", "in", "--var", "v"], "has no probe 'in:v'"),
        (["rates", run_dir, "--group", "g0", "--bin", 0], "--bin must be a positive number"),
        (["tap", "--run", no_manifest, "--group", "g0"], "no mesh.json"),
        (["tap", "--run", "r", "--group", "g0", "--every", 0], "--every must be a positive number"),
    ]


def test_bad_input_is_one_line_and_exit_2(run_dir, tmp_path, capsys):
    for argv, msg in _bad_runs(tmp_path, run_dir):
        rc, out, err = _cli(capsys, *argv)
        assert rc == 2, (argv, out, err)
        assert msg in err and err.count("\n") == 1 and err.startswith("neuromesh trace "), (argv, err)


def test_truncated_worker_file_is_reported_not_fatal(run_dir, tmp_path, capsys):
    cut = tmp_path / "cut"
    cut.mkdir()
    for f in run_dir.iterdir():
        if f.is_file():
            (cut / f.name).write_bytes(f.read_bytes())
    data = (cut / "worker-1.nmtrace").read_bytes()
    (cut / "worker-1.nmtrace").write_bytes(data[: len(data) - 200])
    rc, out, _ = _cli(capsys, "info", cut)
    t = nt.open(cut)
    assert rc == 0 and "torn final frame of" in out and "not closed" in out
    assert f"complete through step {t.end_step}" in out and t.end_step < nt.open(run_dir).end_step
