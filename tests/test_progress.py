"""neuromesh slam's progress line: the rate counts from the first report, so set-up (simulating the world,
loading the kernels) does not drag it down."""

from neuromesh.cli import slam


def test_rate_counts_from_the_first_report(monkeypatch, capsys):
    clock = iter([0.0, 30.0, 31.0, 32.0])  # construction, then three reports; 30 s of set-up first
    monkeypatch.setattr(slam.time, "perf_counter", lambda: next(clock))
    p = slam.Progress(3000)
    p(1000)
    p(2000)
    p(3000)
    lines = capsys.readouterr().err.split("\r")[1:]
    assert lines[0].strip() == "step 1000/3000 (33%)"
    assert "1000 steps/s, eta 1 s" in lines[1]  # 1000 steps in the 1 s since the first report
    assert "1000 steps/s, eta 0 s" in lines[2]
