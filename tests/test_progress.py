"""The long-running commands' progress line: the rate counts from the first report, so set-up (simulating
the world, loading the kernels, starting workers) does not drag it down; reports come every step in one
process and about twice a second from a mesh."""

from neuromesh.cli import progress


def test_rate_counts_from_the_first_report(monkeypatch, capsys):
    clock = iter([0.0, 30.0, 31.0, 32.0])  # construction, then three reports; 30 s of set-up first
    monkeypatch.setattr(progress.time, "perf_counter", lambda: next(clock))
    p = progress.Progress(3000)
    p(1000)
    p(2000)
    p(3000)
    lines = capsys.readouterr().err.split("\r")[1:]
    assert lines[0].strip() == "step 1000/3000 (33%)"
    assert "1000 steps/s, eta 1 s" in lines[1]  # 1000 steps in the 1 s since the first report
    assert "1000 steps/s, eta 0 s" in lines[2]


def test_every_step_is_cheap_and_mesh_reports_are_kept(monkeypatch, capsys):
    """Called every step, it looks at the clock only every 500 steps; a mesh's reports (any step numbers,
    about 500 apart at real time) are shown; done() ends the line only if one was shown."""
    calls = []
    clock = iter(range(100))

    def fake_clock():
        calls.append(1)
        return float(next(clock))

    monkeypatch.setattr(progress.time, "perf_counter", fake_clock)
    p = progress.Progress(10_000)
    for t in range(1, 1500):
        p(t)
    assert len(calls) == 1 + 2  # construction, steps 500 and 1000
    for t in (1737, 2290, 2801):  # worker 0's reports
        p(t)
    err = capsys.readouterr().err
    assert [line.split()[1] for line in err.split("\r")[1:]] == ["500/10000", "1000/10000", "1737/10000",
                                                                 "2290/10000", "2801/10000"]  # fmt: skip
    p(9_800)
    p(10_000)  # the last step is always shown, however soon after the last report (a fused block's end)
    assert "step 10000/10000 (100%)" in capsys.readouterr().err
    p.done()
    assert capsys.readouterr().err == "\n"
    quiet = progress.Progress(10, enabled=False)
    quiet(10)
    quiet.done()
    assert capsys.readouterr().err == ""
