"""`neuromesh report` on a very short run: every file, finite numbers, non-blank figures, and every number of
report.md's tables present in results.json; plus the scoring helpers it rests on."""

import json
import math
import re

import numpy as np
import pytest

from nets.slam.report import METHODS, bin_series, iou, place_truth, reach_mask
from nets.slam.world.geometry import load_environment
from neuromesh.cli import main

FIGURES = ["heading_env2.png", "maps.png", "bayes.png", "energy.png", "maze.png"]


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    argv = ["report", "--out", str(out), "--seeds", "1", "--envs", "2", "--duration", "3", "--jobs", "2",
            "--maze-duration", "2", "--no-rapl", "--watts-per-core", "10"]  # fmt: skip
    assert main(argv) == 0
    return out


def _finite(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def test_every_file_is_written(report_dir):
    for name in ["report.md", "results.json"] + FIGURES:
        assert (report_dir / name).is_file(), name
        assert (report_dir / name).stat().st_size > 0, name
    md = (report_dir / "report.md").read_text()
    for name in FIGURES:
        assert f"]({name})" in md  # every figure is shown in the report


def test_results_hold_finite_numbers_for_every_method(report_dir):
    r = json.loads((report_dir / "results.json").read_text())
    s = r["summary"]["2"]
    assert set(s) == set(METHODS)
    for m, v in s.items():
        assert v["n_runs"] == 1
        for key in ("heading_error_mean_deg", "heading_error_std_deg", "cpu_s_per_robot_s", "energy_J", "power_W"):
            assert _finite(v[key]["mean"]) and v[key]["mean"] >= 0, (m, key)
        assert v["heading_error_mean_deg"]["mean"] < 90, m  # 3 s from the true start: nothing can be lost yet
        if m != "odometry":
            assert _finite(v["map_iou"]["mean"]) and 0 <= v["map_iou"]["mean"] <= 1, m
    for m in ("snn", "snn_novis"):
        loihi = s[m]
        assert 0 < loihi["power_W"]["mean"] < 0.1  # a ~16k-compartment network: about a milliwatt
        assert loihi["loihi_calibrated_power_W"]["mean"] > loihi["power_W"]["mean"]
        assert 0 < loihi["loihi_time_per_step_s"]["mean"] < 1e-3
        assert sum(t["mean"] for t in loihi["loihi_energy_terms_J"].values()) == pytest.approx(
            loihi["energy_J"]["mean"]
        )
    # the fallback CPU energy: CPU time x the figure given on the command line, and said so
    assert r["cpu_energy"]["method"] == "per-core-figure" and "disabled" in r["cpu_energy"]["reason"]
    for run in r["runs"]:
        if run["method"] in ("odometry", "histogram", "known_map", "gmapping"):
            assert run["energy_method"] == "per-core-figure"
            assert run["energy_J"] == pytest.approx(run["cpu_s"] * 10.0)
            assert run["cpu_s"] > 0
    assert _finite(r["power_ratio"]["gmapping_over_snn_core_only"])
    assert r["power_ratio"]["paper"] == pytest.approx(0.97 / 0.009)
    mz = r["maze"]
    assert mz["env"] == "maze" and mz["robot_s"] == pytest.approx(2.0, abs=0.01)
    for key in ("heading_error_mean_deg", "map_iou", "power_W", "energy_J"):
        assert _finite(mz[key]), key
    curves = r["curves"]["by_env"]["2"]["snn"]
    assert len(curves["mean"]) == len(r["curves"]["t_s"]) and any(_finite(x) for x in curves["mean"])


def test_figures_are_non_blank_images(report_dir):
    import matplotlib.image as mpimg

    for name in FIGURES:
        img = mpimg.imread(report_dir / name)
        assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 300, name
        grey = img[..., :3].mean(axis=2)
        assert grey.std() > 0.02, name  # not one flat colour
        assert (grey < 0.9).mean() > 0.005, name  # some ink on the page


_SI = {"k": 1e3, "": 1.0, "m": 1e-3, "µ": 1e-6, "n": 1e-9, "p": 1e-12}
_CELL = re.compile(r"^(-?\d+(?:\.\d+)?(?:e[-+]?\d+)?)(?: ± (\d+(?:\.\d+)?(?:e[-+]?\d+)?))?(?: ([kmµnp]?)[JWs])?$")


def _numbers(x, out):
    if isinstance(x, dict):
        for v in x.values():
            _numbers(v, out)
    elif isinstance(x, list):
        for v in x:
            _numbers(v, out)
    elif _finite(x):
        out.append(float(x))
    return out


def _tol(token: str, scale: float) -> float:
    mant = token.split("e")[0]
    decimals = len(mant.split(".")[1]) if "." in mant else 0
    exp = int(token.split("e")[1]) if "e" in token else 0
    return (0.5 * 10.0 ** (exp - decimals)) * scale * 1.0001 + 1e-300


def _missing(md_lines: list[str], values: np.ndarray) -> tuple[list[str], int]:
    """Table cells of report.md holding a number (or mean ± std, or an SI quantity) that no results.json
    value rounds to; and how many numbers were checked."""
    missing, checked = [], 0
    for line in md_lines:
        if not line.startswith("| ") or set(line) <= set("|- "):
            continue
        for cell in [c.strip() for c in line.strip("|").split("|")][1:]:  # the first column names the row
            m = _CELL.match(cell)
            if m is None:
                continue
            scale = _SI[m.group(3) or ""]
            for token in filter(None, (m.group(1), m.group(2))):
                checked += 1
                if not np.any(np.abs(values - float(token) * scale) <= _tol(token, scale)):
                    missing.append(f"{cell!r} in {line!r}")
    return missing, checked


def test_every_table_number_is_in_results_json(report_dir):
    r = json.loads((report_dir / "results.json").read_text())
    # the tables' sources only (not the per-run series, whose thousands of values would match anything)
    values = np.array(_numbers({k: r[k] for k in ("summary", "overall", "paper", "power_ratio", "maze")}, []))
    md = (report_dir / "report.md").read_text().splitlines()
    missing, checked = _missing(md, values)
    assert not missing, missing
    assert checked > 50  # the tables were actually read
    # and the check does catch numbers that are not there (far outside anything the report measures; a
    # plain "42.1 mJ" once matched a measured energy within its rounding, by chance)
    assert len(_missing(["| row | 1.23e+15 | 7.77e+19 ± 1.23e+19 | -4.21e+20 mJ |"], values)[0]) == 4


def test_place_truth_is_the_visible_occupancy_on_the_place_window():
    env = load_environment("2")  # one place, map window centred on it: both rules must agree exactly
    np.testing.assert_array_equal(place_truth(env, 0, 1.5), env.visible_occupancy(0, n=20, max_range=1.5))
    mask = reach_mask(1.5)
    assert mask[10, 10] and not mask[0, 0] and mask.sum() < 400
    a = np.zeros((2, 2), bool)
    b = a.copy()
    a[0, 0] = b[0, 0] = b[1, 1] = True
    assert iou(a, b) == 0.5 and math.isnan(iou(np.zeros(3, bool), np.zeros(3, bool)))
    t = np.array([0.05, 0.15, 0.16, 0.35])
    np.testing.assert_allclose(bin_series(t, np.array([1.0, 2.0, 4.0, 8.0]), np.array([0, 0.1, 0.2, 0.3, 0.4])),
                               [1.0, 3.0, np.nan, 8.0])  # fmt: skip


def test_bad_arguments_exit_2(tmp_path, capsys):
    assert main(["report", "--out", str(tmp_path), "--envs", "no_such_env"]) == 2
    assert main(["report", "--out", str(tmp_path), "--seeds", "0"]) == 2
    assert "neuromesh report" in capsys.readouterr().err


def test_rapl_path_runs_the_baselines_here_and_records_rapl(tmp_path):
    """With RAPL readable, the baselines run one at a time in this process after the idle power is measured,
    and every CPU figure says it came from RAPL (a fake powercap tree whose counter stands still: 0 J)."""
    from nets.slam.report import ReportConfig, run_report

    rapl = tmp_path / "powercap"
    dom = rapl / "intel-rapl:0"
    dom.mkdir(parents=True)
    (dom / "energy_uj").write_text("123456\n")
    (dom / "max_energy_range_uj").write_text("262143328850\n")
    cfg = ReportConfig(out=tmp_path / "out", seeds=1, envs=("1",), duration=2.0, jobs=2, maze=False,
                       methods=("odometry", "gmapping"), rapl_root=str(rapl), rapl_idle_s=0.05)  # fmt: skip
    lines = []
    data = run_report(cfg, log=lines.append)
    assert data["cpu_energy"]["method"] == "rapl" and data["cpu_energy"]["idle_W"] == 0.0
    assert "RAPL" in lines[1]
    assert {r["method"] for r in data["runs"]} == {"odometry", "gmapping"}
    for r in data["runs"]:
        assert r["energy_method"] == "rapl" and r["rapl_package_J"] == 0.0 and r["energy_J"] == 0.0
    assert "RAPL package energy" in (cfg.out / "report.md").read_text()
    assert json.loads((cfg.out / "results.json").read_text())["summary"]["1"]["gmapping"]["energy_method"] == "rapl"
    with pytest.raises(ValueError, match="unknown methods"):
        ReportConfig(out=tmp_path, methods=("slam",))
