"""The sweep executors: identical rows for the same seeds, and resumption without redoing cells."""

import json
import os
import signal
import subprocess
import sys
import time
import warnings
from collections import Counter
from pathlib import Path

import pytest

from baselines.cells import nash_cost_cell
from baselines.sweep import cell_key, load_rows, run_sweep
from ilqg_envs.errors import CellFailedError, ConfigError, FileFormatError, TornLineWarning

CELLS = [
    {
        "game": {"n_players": 2, "n_states": 3, "n_inputs": 1, "horizon": 6, "seed": k},
        "seed": 100 + k,
    }
    for k in range(5)
]


def counting_cell(cell):  # used serially only: counts the calls through a file
    with open(cell["log"], "a") as fh:
        fh.write("x")
    return nash_cost_cell(cell)


def test_serial_and_process_pool_agree_and_resume(tmp_path):
    serial = run_sweep(
        nash_cost_cell, CELLS, tmp_path / "a.jsonl", executor="serial", progress=False
    )
    pool = run_sweep(
        nash_cost_cell,
        CELLS,
        tmp_path / "b.jsonl",
        executor="process",
        max_workers=2,
        progress=False,
    )
    assert serial == pool and len(serial) == 5
    # interrupted sweep: keep 2 finished rows plus half a line, then resume
    lines = (tmp_path / "a.jsonl").read_text().splitlines()
    (tmp_path / "c.jsonl").write_text("\n".join(lines[:2]) + "\n" + lines[2][:15])
    log = tmp_path / "calls.txt"
    cells = [dict(c, log=str(log)) for c in CELLS]
    # the rows already there were written for cells without "log": recompute keys for the new cells
    rows = {cell_key(dict(c, log=str(log))): json.loads(l) for c, l in zip(CELLS[:2], lines[:2])}
    (tmp_path / "c.jsonl").write_text(
        "".join(json.dumps(dict(r, key=k)) + "\n" for k, r in rows.items()) + lines[2][:15]
    )
    with pytest.warns(TornLineWarning, match="torn last line"):
        resumed = run_sweep(
            counting_cell, cells, tmp_path / "c.jsonl", executor="serial", progress=False
        )
    assert resumed == serial
    assert log.read_text() == "xxx"  # only the 3 unfinished cells ran
    assert len(load_rows(tmp_path / "c.jsonl")) == 5


def test_bad_arguments(tmp_path):
    with pytest.raises(
        ConfigError, match=r"executor: expected one of \('serial', 'process', 'ray'\), found 'dask'"
    ):
        run_sweep(nash_cost_cell, CELLS, tmp_path / "x.jsonl", executor="dask")
    with pytest.raises(ConfigError, match=r"cells: expected distinct cells, found duplicates"):
        run_sweep(nash_cost_cell, CELLS[:1] * 2, tmp_path / "x.jsonl", executor="serial")
    with pytest.raises(ConfigError, match=r"cell: expected a JSON-serialisable dict"):
        cell_key({"x": object()})
    with pytest.raises(
        ConfigError, match=r"max_workers: expected an integer >= 1 or None, found 0"
    ):
        run_sweep(nash_cost_cell, CELLS, tmp_path / "x.jsonl", max_workers=0)


@pytest.mark.ray
def test_ray_matches_process_pool(tmp_path, local_ray):
    pool = run_sweep(
        nash_cost_cell,
        CELLS,
        tmp_path / "p.jsonl",
        executor="process",
        max_workers=2,
        progress=False,
    )
    ray_rows = run_sweep(
        nash_cost_cell, CELLS, tmp_path / "r.jsonl", executor="ray", max_workers=2, progress=False
    )
    assert ray_rows == pool


# ---------------------------------------------------------------------------------------------
# Faults: torn lines, cells that raise, workers killed half-way, the driver killed half-way.
# The cells below log each *completed* call (one O_APPEND line "key\n" per call) so that a test
# can count how often every cell was computed, across processes and across runs.
# ---------------------------------------------------------------------------------------------


def fault_cell(cell):
    """x -> x**2 after ``cell["sleep"]`` s; kills its own process (SIGKILL) if ``cell["die"]`` and
    the marker file does not exist yet (so the rerun succeeds); raises if ``cell["raise"]``."""
    time.sleep(cell.get("sleep", 0.0))
    if cell.get("die") and not os.path.exists(cell["marker"]):
        Path(cell["marker"]).touch()
        os.kill(os.getpid(), signal.SIGKILL)
    if cell.get("raise"):
        raise ValueError(f"bad cell x={cell['x']}")
    fd = os.open(cell["log"], os.O_WRONLY | os.O_CREAT | os.O_APPEND)
    os.write(fd, f"{cell_key(cell)}\n".encode())
    os.close(fd)
    return {"y": cell["x"] ** 2}


def fault_cells(tmp_path, n, extra=None):
    return [
        dict(
            {"x": k, "log": str(tmp_path / "calls.log"), "marker": str(tmp_path / "died")},
            **(extra or {}).get(k, {}),
        )
        for k in range(n)
    ]


def calls(tmp_path) -> Counter:
    log = tmp_path / "calls.log"
    return Counter(log.read_text().split()) if log.exists() else Counter()


def assert_clean(path):
    """Every line of the file is a complete record ending in a newline."""
    data = Path(path).read_bytes()
    assert data.endswith(b"\n")
    for line in data.splitlines():
        json.loads(line)


def test_torn_last_line_at_every_cut_is_dropped_with_a_warning_and_recomputed_once(tmp_path):
    cells = fault_cells(tmp_path, 4)
    full = run_sweep(fault_cell, cells, tmp_path / "full.jsonl", executor="serial", progress=False)
    data = (tmp_path / "full.jsonl").read_bytes()
    start = data[:-1].rfind(b"\n") + 1  # the last line: data[start:]
    last_key = cell_key(cells[-1])
    for cut in range(start + 1, len(data)):  # every torn prefix; cut = len-1 drops only the newline
        path = tmp_path / f"cut{cut}.jsonl"
        path.write_bytes(data[:cut])
        before = calls(tmp_path)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            loaded = load_rows(path)
            rows = run_sweep(fault_cell, cells, path, executor="serial", progress=False)
        torn = [w for w in caught if issubclass(w.category, TornLineWarning)]
        if cut == len(data) - 1:  # a complete record without its newline is kept, not torn
            assert last_key in loaded and not torn and calls(tmp_path) == before
        else:
            assert last_key not in loaded and len(loaded) == 3
            assert len(torn) == 2 and "torn last line" in str(
                torn[0].message
            )  # load_rows, then run_sweep
            assert calls(tmp_path) - before == Counter({last_key: 1})  # only the torn cell, once
        assert rows == full
        assert_clean(path)
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # the repaired file loads without a warning
            assert len(load_rows(path)) == 4


def test_malformed_middle_line_is_an_error_not_silently_dropped(tmp_path):
    cells = fault_cells(tmp_path, 3)
    run_sweep(fault_cell, cells, tmp_path / "s.jsonl", executor="serial", progress=False)
    lines = (tmp_path / "s.jsonl").read_text().splitlines()
    (tmp_path / "s.jsonl").write_text(lines[0] + "\n" + lines[1][:20] + "\n" + lines[2] + "\n")
    with pytest.raises(FileFormatError, match=r"path: line 2 of .*s\.jsonl is not a sweep record"):
        run_sweep(fault_cell, cells, tmp_path / "s.jsonl", executor="serial", progress=False)


def test_second_sweep_on_the_same_file_is_refused(tmp_path):
    from baselines.sweep import ResultsWriter

    writer = ResultsWriter(tmp_path / "s.jsonl")
    try:
        with pytest.raises(ConfigError, match=r"is being written by another running sweep"):
            run_sweep(
                fault_cell,
                fault_cells(tmp_path, 1),
                tmp_path / "s.jsonl",
                executor="serial",
                progress=False,
            )
    finally:
        writer.close()
    assert run_sweep(
        fault_cell,
        fault_cells(tmp_path, 1),
        tmp_path / "s.jsonl",
        executor="serial",
        progress=False,
    ) == [{"y": 0}]


@pytest.mark.parametrize("executor", ["serial", "process"])
def test_a_cell_that_raises_is_named_and_the_rest_is_kept(tmp_path, executor):
    cells = fault_cells(tmp_path, 4, {2: {"raise": True}})
    with pytest.raises(
        CellFailedError, match=rf"sweep cell {cell_key(cells[2])} .*ValueError: bad cell x=2"
    ) as info:
        run_sweep(
            fault_cell,
            cells,
            tmp_path / "s.jsonl",
            executor=executor,
            max_workers=1,
            progress=False,
        )
    assert info.value.key == cell_key(cells[2]) and info.value.cell == cells[2]
    assert isinstance(info.value.__cause__, ValueError)
    rows = load_rows(tmp_path / "s.jsonl")
    assert set(rows) == {
        cell_key(c) for c in cells[:2]
    }  # one worker: cells 0, 1 done, 3 never started
    assert_clean(tmp_path / "s.jsonl")


def _kill_worker_then_resume(tmp_path, executor):
    cells = fault_cells(tmp_path, 6, {2: {"die": True}})
    keys = [cell_key(c) for c in cells]
    with pytest.raises(CellFailedError, match=rf"sweep cell {keys[2]} .*died") as info:
        run_sweep(
            fault_cell,
            cells,
            tmp_path / "s.jsonl",
            executor=executor,
            max_workers=2,
            progress=False,
        )
    assert info.value.key == keys[2]
    assert_clean(tmp_path / "s.jsonl")
    kept = load_rows(tmp_path / "s.jsonl")
    first = calls(tmp_path)
    assert keys[2] not in kept and len(kept) >= 2  # cells 0 and 1 ran before cell 2 was handed out
    assert set(first) == set(kept) and max(first.values()) == 1  # every finished cell was saved
    rows = run_sweep(
        fault_cell, cells, tmp_path / "s.jsonl", executor=executor, max_workers=2, progress=False
    )
    assert rows == [{"y": k * k} for k in range(6)]
    assert calls(tmp_path) - first == Counter(
        {k: 1 for k in keys if k not in kept}
    )  # missing ones, once each
    assert all(v == 1 for v in calls(tmp_path).values()) and len(calls(tmp_path)) == 6
    assert {k: r["result"] for k, r in load_rows(tmp_path / "s.jsonl").items() if k in kept} == {
        k: r["result"] for k, r in kept.items()
    }  # the finished rows are kept as they were
    assert_clean(tmp_path / "s.jsonl")


def test_process_pool_worker_killed_half_way_then_resumed(tmp_path):
    _kill_worker_then_resume(tmp_path, "process")


DRIVER = """
import sys
sys.path.insert(0, {tests!r})
from test_sweep import fault_cell, fault_cells
from baselines.sweep import run_sweep
from pathlib import Path
run_sweep(fault_cell, fault_cells(Path({tmp!r}), 8, {{k: {{"sleep": 0.4}} for k in range(8)}}),
          {out!r}, executor="process", max_workers=1, progress=False)
"""


def test_driver_killed_half_way_then_resumed(tmp_path):
    out = tmp_path / "s.jsonl"
    code = DRIVER.format(tests=str(Path(__file__).parent), tmp=str(tmp_path), out=str(out))
    proc = subprocess.Popen(
        [sys.executable, "-c", code], start_new_session=True, env=dict(os.environ)
    )
    try:
        deadline = time.time() + 120
        while time.time() < deadline and (not out.exists() or out.read_bytes().count(b"\n") < 3):
            assert proc.poll() is None, "the driver ended before it was killed"
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)  # the driver and its worker, as a killed job would be
    finally:
        proc.wait()
    cells = fault_cells(tmp_path, 8, {k: {"sleep": 0.4} for k in range(8)})
    keys = [cell_key(c) for c in cells]
    kept = load_rows(out)
    assert 3 <= len(kept) < 8
    first = calls(tmp_path)
    rows = run_sweep(fault_cell, cells, out, executor="serial", progress=False)
    assert rows == [{"y": k * k} for k in range(8)]
    assert calls(tmp_path) - first == Counter({k: 1 for k in keys if k not in kept})
    assert_clean(out)


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    ray.cloudpickle.register_pickle_by_value(
        sys.modules[__name__]
    )  # workers need not import tests/
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.mark.ray
def test_ray_worker_killed_half_way_then_resumed(tmp_path, local_ray):
    _kill_worker_then_resume(tmp_path, "ray")
