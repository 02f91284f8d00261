"""The SLAM run's pictures: what the heading plot compares the SNN with, and that every plot is written."""

from types import SimpleNamespace

import numpy as np
import pytest

from nets.slam.plots import _unwrapped_line, correction_spans, odometry_alone, write_all
from nets.slam.run import run_slam
from neuromesh.gateway.recording import Recording
from neuromesh.runtime.actor import EarlyStop


def test_odometry_alone_integrates_the_gyro_from_the_true_start():
    t = np.arange(0.0, 4.0, 0.01)
    w = np.where(t < 2.0, 0.5, -0.25)  # 1 rad by t = 2 s, then back at a quarter rad/s
    rec = Recording(t, w, np.zeros(1), np.zeros((1, 1)), np.zeros(1), 0.1, 5.0, gt_t=t, gt_heading=np.full(len(t), 0.3))
    run = SimpleNamespace(recording=rec, t0=0.0, t=np.array([0.0, 1.0, 2.0, 3.0]))
    np.testing.assert_allclose(odometry_alone(run), 0.3 + np.array([0.0, 0.5, 1.0, 0.75]), atol=1e-9)


def test_the_truth_line_breaks_where_it_wraps():
    np.testing.assert_array_equal(_unwrapped_line(np.array([350.0, 355.0, 2.0, 8.0])), [350, 355, np.nan, 8])


def test_every_picture_is_written_and_the_correction_beats_odometry_alone(tmp_path):
    run = run_slam("2", 0, 24.0)
    paths = write_all(run, tmp_path)
    assert sorted(p.name for p in paths) == ["bayes.png", "heading.png", "map.png", "raster.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 20_000, p
    odo = np.degrees(np.abs(np.angle(np.exp(1j * (odometry_alone(run) - run.truth)))))
    late = run.t - run.t[0] > 18  # after the correction started (one revolution, ~16 s)
    assert run.error_deg[late].mean() < odo[late].mean()


@pytest.mark.filterwarnings("error")
def test_a_run_stopped_at_once_still_writes_its_pictures(tmp_path):
    """Ctrl-C before the first step (e.g. while the kernels load): one step runs, nothing can be decoded,
    and the plots are written empty rather than failing after the run, or warning of empty means and
    empty legends."""
    stop = EarlyStop()
    stop.request()
    run = run_slam("2", 0, 5.0, stop=stop)
    assert run.steps == 1 and len(run.t) == 0 and np.isnan(run.metrics["heading_error_mean_deg"])
    assert len(write_all(run, tmp_path)) == 4


def test_the_heading_plot_shades_when_the_correction_was_on():
    """A 4 s run corrects from half-way (min(one turn, duration / 2)) to its end; without vision, never.
    The spans are those steps on the plot's time axis, which starts at the first decoding window."""
    run = run_slam("2", 0, 4.0)
    assert run.correction == [(2001, 4000)]
    start = run.t[0] - run.t0
    assert correction_spans(run) == [pytest.approx((2.0 - start, 4.0 - start))]
    assert run_slam("2", 0, 4.0, visual=False).correction == []
