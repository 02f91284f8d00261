"""The whole network end to end (world -> gateway -> mesh -> decoders): with a drifting gyro the visual
correction must keep the heading far better than odometry alone, without ground truth in the network."""

import numpy as np
import pytest

from nets.slam.run import run_slam
from nets.slam.world.sensors import OdometryConfig
from nets.slam.world.sim import SimConfig

DURATION = 24.0  # s at 0.8 rad/s: three turns, the correction on after the first


@pytest.fixture(scope="module")
def runs():
    sim = SimConfig(duration=DURATION, omega=0.8, odometry=OdometryConfig(scale=0.05, bias_walk=0.002))
    return {v: run_slam("2", 0, DURATION, sim=sim, visual=v) for v in (True, False)}


def test_the_correction_beats_odometry(runs):
    vis, odo = runs[True].metrics, runs[False].metrics
    assert runs[True].recording.meta["odom_scale_error"] > 0.04  # a gyro 4% off: the test is not vacuous
    assert odo["heading_error_final_deg"] > 25
    assert vis["heading_error_mean_deg"] < 0.5 * odo["heading_error_mean_deg"]
    # after the first turn's map exists the correction holds the error (the map itself was learned under
    # the drifting gyro, so it carries that turn's drift: about eps x 360 degrees at its end)
    late = runs[True].t > 2 * (2 * np.pi / 0.8)
    assert np.nanmax(runs[True].error_deg[late]) < 20
    assert vis["heading_error_final_deg"] < 15


def test_bayesian_neurons_track_the_optimal_product(runs):
    m = runs[True].metrics
    assert len(runs[True].bayes) > 50
    assert m["bi_mean_diff_deg"] < 2.5 and m["bi_std_diff_deg"] < 2.5


def test_a_recording_with_nan_samples_and_stamps_runs_and_counts_them():
    """NaN odometry and stamps used to stop run_slam with 'cannot convert float NaN to integer' (the
    correction's start from the median speed, the run's span from the first and last stamps)."""
    from nets.slam.world.sim import simulate

    rec = simulate("2", SimConfig(duration=1.0), seed=0)
    rec.odom_omega[3] = np.nan
    rec.odom_t[0] = np.nan
    rec.scan_t[-1] = np.nan
    run = run_slam("2", 0, None, recording=rec)
    g = run.metrics["gateway"]
    assert g["odom_nonfinite"] == 1 and g["odom_bad_stamp"] == 1 and g["scan_bad_stamp"] == 1
    assert run.steps == int(round(rec.duration / 0.001)) and np.isfinite(run.metrics["heading_error_mean_deg"])


def test_the_first_seconds_of_a_recording_run_as_the_prefix_of_the_whole():
    """duration with a recording (``neuromesh slam --bag --duration``) keeps its first seconds; the spikes
    are those of the whole recording's run up to there (the correction's start given, as it depends on
    the length by default)."""
    from nets.slam.world.sim import simulate

    rec = simulate("2", SimConfig(duration=3.0), seed=1)
    head = rec.first(1.2)
    assert head.odom_t.max() <= rec.start + 1.2 < rec.odom_t.max()
    assert len(head.scan_t) == np.count_nonzero(rec.scan_t <= rec.start + 1.2) and len(head.gt_t) < len(rec.gt_t)
    np.testing.assert_array_equal(head.scans, rec.scans[: len(head.scan_t)])
    whole = run_slam("2", 0, None, recording=rec, correct_after_s=0.6)
    part = run_slam("2", 0, 1.2, recording=rec, correct_after_s=0.6)
    assert part.steps == 1200 and whole.steps == 3000
    for g in ("hd", "ol", "bi"):
        a, b = whole.result[f"{g}:spikes"], part.result[f"{g}:spikes"]
        n = np.count_nonzero(a.spike_steps <= 1200)
        assert n > 50, g
        np.testing.assert_array_equal(a.spike_steps[:n], b.spike_steps, err_msg=g)
        np.testing.assert_array_equal(a.spike_ids[:n], b.spike_ids, err_msg=g)
