"""Smoke test of the core benchmark script (speed itself is measured by running it, not in tests)."""

from baselines.experiments import bench_core


def test_bench_core_runs_and_reports_every_measurement(capsys):
    res = bench_core.main(["--repeats", "1"])
    assert len(res) == 8 and all(v > 0 for v in res.values())
    assert "BLAS threads: 1" in capsys.readouterr().out
