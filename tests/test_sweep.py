"""The sweep executors: identical rows for the same seeds, and resumption without redoing cells."""

import json

import pytest

from ilqg_envs.errors import ConfigError
from baselines.cells import nash_cost_cell
from baselines.sweep import cell_key, load_rows, run_sweep

CELLS = [{"game": {"n_players": 2, "n_states": 3, "n_inputs": 1, "horizon": 6, "seed": k}, "seed": 100 + k} for k in range(5)]


def counting_cell(cell):  # used serially only: counts the calls through a file
    with open(cell["log"], "a") as fh:
        fh.write("x")
    return nash_cost_cell(cell)


def test_serial_and_process_pool_agree_and_resume(tmp_path):
    serial = run_sweep(nash_cost_cell, CELLS, tmp_path / "a.jsonl", executor="serial", progress=False)
    pool = run_sweep(nash_cost_cell, CELLS, tmp_path / "b.jsonl", executor="process", max_workers=2, progress=False)
    assert serial == pool and len(serial) == 5
    # interrupted sweep: keep 2 finished rows plus half a line, then resume
    lines = (tmp_path / "a.jsonl").read_text().splitlines()
    (tmp_path / "c.jsonl").write_text("\n".join(lines[:2]) + "\n" + lines[2][:15])
    log = tmp_path / "calls.txt"
    cells = [dict(c, log=str(log)) for c in CELLS]
    # the rows already there were written for cells without "log": recompute keys for the new cells
    rows = {cell_key(dict(c, log=str(log))): json.loads(l) for c, l in zip(CELLS[:2], lines[:2])}
    (tmp_path / "c.jsonl").write_text(
        "".join(json.dumps(dict(r, key=k)) + "\n" for k, r in rows.items()) + lines[2][:15])
    resumed = run_sweep(counting_cell, cells, tmp_path / "c.jsonl", executor="serial", progress=False)
    assert resumed == serial
    assert log.read_text() == "xxx"  # only the 3 unfinished cells ran
    assert len(load_rows(tmp_path / "c.jsonl")) == 5


def test_bad_arguments(tmp_path):
    with pytest.raises(ConfigError, match=r"executor: expected one of \('serial', 'process', 'ray'\), found 'dask'"):
        run_sweep(nash_cost_cell, CELLS, tmp_path / "x.jsonl", executor="dask")
    with pytest.raises(ConfigError, match=r"cells: expected distinct cells, found duplicates"):
        run_sweep(nash_cost_cell, CELLS[:1] * 2, tmp_path / "x.jsonl", executor="serial")
    with pytest.raises(ConfigError, match=r"cell: expected a JSON-serialisable dict"):
        cell_key({"x": object()})
    with pytest.raises(ConfigError, match=r"max_workers: expected an integer >= 1 or None, found 0"):
        run_sweep(nash_cost_cell, CELLS, tmp_path / "x.jsonl", max_workers=0)


@pytest.mark.ray
def test_ray_matches_process_pool(tmp_path):
    pytest.importorskip("ray")
    pool = run_sweep(nash_cost_cell, CELLS, tmp_path / "p.jsonl", executor="process", max_workers=2, progress=False)
    ray_rows = run_sweep(nash_cost_cell, CELLS, tmp_path / "r.jsonl", executor="ray", max_workers=2, progress=False)
    assert ray_rows == pool
