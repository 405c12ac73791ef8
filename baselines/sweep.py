"""Experiment sweeps through one executor interface: serial, a local process pool, or Ray.

A sweep is a function ``fn(cell: dict) -> dict`` (a top-level, importable function so that it
pickles) applied to a list of cells (JSON-serialisable parameter dicts that carry their own
seeds).  Results are appended to a JSON-lines file as each cell finishes, so an interrupted
sweep resumes without redoing finished cells: a cell is identified by a hash of its parameters,
and a half-written last line (the process was killed mid-write) is ignored on resume.

    from baselines.sweep import run_sweep
    rows = run_sweep(my_cell_fn, [{"game": k, "seed": k} for k in range(100)],
                     "results/sweep.jsonl", executor="process", max_workers=2)

``executor="ray"`` runs each cell as a Ray core task (``pip install 'ilqg-envs[ray]'``); pass
``address="ray://host:10001"`` or ``"auto"`` to use a running cluster, otherwise a local Ray
instance is started (and shut down afterwards).  For the same cells, every executor returns the
same rows: each cell's randomness comes from its own seed, never from worker state.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Callable, Iterable

from ilqg_envs.errors import ConfigError

EXECUTORS = ("serial", "process", "ray")

__all__ = ["run_sweep", "cell_key", "load_rows", "EXECUTORS"]

# example cells live in ilqg_envs.cells (importable, so every executor can pickle them)


def cell_key(cell: dict) -> str:
    """A stable identifier of a cell: sha1 of its canonical JSON (sorted keys)."""
    try:
        blob = json.dumps(cell, sort_keys=True, separators=(",", ":"))
    except TypeError as exc:
        raise ConfigError(f"cell: expected a JSON-serialisable dict, found {cell!r} ({exc})") from None
    return hashlib.sha1(blob.encode()).hexdigest()[:16]


def load_rows(path) -> dict[str, dict]:
    """Finished rows of a sweep file, {cell key: row}; a truncated last line is skipped."""
    path = Path(path)
    rows: dict[str, dict] = {}
    if not path.exists():
        return rows
    with path.open() as fh:
        for line in fh:
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(rec, dict) and "key" in rec and "result" in rec:
                rows[rec["key"]] = rec
    return rows


class _Writer:
    def __init__(self, path: Path):
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.exists() and path.stat().st_size:
            with path.open("rb+") as fh:  # drop a half-written last line before appending
                data = fh.read()
                if not data.endswith(b"\n"):
                    fh.truncate(data.rfind(b"\n") + 1)
        self.fh = path.open("a")

    def write(self, key: str, cell: dict, result: dict) -> None:
        self.fh.write(json.dumps({"key": key, "cell": cell, "result": result}) + "\n")
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def close(self):
        self.fh.close()


def _progress(total: int, initial: int, desc: str, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, desc=desc, disable=not enabled, leave=False)


def run_sweep(fn: Callable[[dict], dict], cells: Iterable[dict], path, executor: str = "process",
              max_workers: int | None = None, address: str | None = None, progress: bool = True,
              desc: str = "sweep") -> list[dict]:
    """Run ``fn`` on every cell not already in ``path``; return all results in the cells' order.

    Args:
        fn: top-level function cell -> JSON-serialisable dict.
        cells: parameter dicts; each must carry the seeds it needs.
        path: the JSON-lines result file (created; appended to; read back on resume).
        executor: "serial", "process" (a local process pool, the default) or "ray".
        max_workers: pool size (default: the number of CPUs).
        address: Ray cluster address (``"auto"``, ``"ray://host:port"``); None starts a local instance.
        progress: show a tqdm progress bar.

    Returns:
        The result dicts, one per cell, in the order of ``cells``.
    """
    if executor not in EXECUTORS:
        raise ConfigError(f"executor: expected one of {EXECUTORS}, found {executor!r}")
    if max_workers is not None and (not isinstance(max_workers, int) or max_workers < 1):
        raise ConfigError(f"max_workers: expected an integer >= 1 or None, found {max_workers!r}")
    cells = list(cells)
    keys = [cell_key(c) for c in cells]
    if len(set(keys)) != len(keys):
        raise ConfigError("cells: expected distinct cells, found duplicates (give each cell its own seed or index)")
    path = Path(path)
    done = load_rows(path)
    todo = [(k, c) for k, c in zip(keys, cells) if k not in done]
    writer = _Writer(path)
    bar = _progress(len(cells), len(cells) - len(todo), desc, progress)
    try:
        for key, cell, result in _EXECUTE[executor](fn, todo, max_workers, address):
            writer.write(key, cell, result)
            done[key] = {"key": key, "cell": cell, "result": result}
            bar.update(1)
    finally:
        bar.close()
        writer.close()
    return [done[k]["result"] for k in keys]


def _serial(fn, todo, max_workers, address):
    for key, cell in todo:
        yield key, cell, fn(cell)


def _process(fn, todo, max_workers, address):
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    if not todo:
        return
    workers = max_workers or os.cpu_count() or 1
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        pending = {pool.submit(fn, cell): (key, cell) for key, cell in todo}
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                key, cell = pending.pop(fut)
                yield key, cell, fut.result()


def _ray(fn, todo, max_workers, address):
    try:
        import ray
    except ImportError:
        raise ConfigError("executor: 'ray' needs the optional extra: pip install 'ilqg-envs[ray]'") from None
    if not todo:
        return
    started = False
    if not ray.is_initialized():
        kw = dict(address=address) if address else dict(num_cpus=max_workers or os.cpu_count() or 1)
        ray.init(include_dashboard=False, log_to_driver=False, ignore_reinit_error=True, **kw)
        started = True
    try:
        remote = ray.remote(fn)
        refs = {remote.remote(cell): (key, cell) for key, cell in todo}
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            for ref in ready:
                key, cell = refs.pop(ref)
                yield key, cell, ray.get(ref)
    finally:
        if started:
            ray.shutdown()


_EXECUTE = {"serial": _serial, "process": _process, "ray": _ray}

