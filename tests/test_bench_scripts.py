"""Smoke test of the core benchmark script (speed itself is measured by running it, not in tests)."""

import runpy
from pathlib import Path

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def test_bench_core_runs_and_reports_every_measurement(capsys):
    main = runpy.run_path(str(SCRIPTS / "bench_core.py"), run_name="bench")["main"]
    res = main(["--repeats", "1"])
    assert len(res) == 8 and all(v > 0 for v in res.values())
    assert "BLAS threads: 1" in capsys.readouterr().out
