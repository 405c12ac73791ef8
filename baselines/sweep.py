"""Experiment sweeps through one executor interface: serial, a local process pool, or Ray.

A sweep is a function ``fn(cell: dict) -> dict`` (a top-level, importable function so that it
pickles) applied to a list of cells (JSON-serialisable parameter dicts that carry their own
seeds).  Results are appended to a JSON-lines file as each cell finishes, so an interrupted
sweep resumes without redoing finished cells: a cell is identified by a hash of its parameters.

    from baselines.sweep import run_sweep
    rows = run_sweep(my_cell_fn, [{"game": k, "seed": k} for k in range(100)],
                     "results/sweep.jsonl", executor="process", max_workers=2)

``executor="ray"`` runs each cell as a Ray core task (``pip install 'ilqg-envs[ray]'``); pass
``address="ray://host:10001"`` or ``"auto"`` to use a running cluster, otherwise a local Ray
instance is started (and shut down afterwards).  For the same cells, every executor returns the
same rows: each cell's randomness comes from its own seed, never from worker state.

Faults (see ``docs/sweep.md``):

- Only the driver writes the file: one ``os.write`` of a whole line on an ``O_APPEND`` descriptor,
  then ``fsync``.  A driver killed mid-write leaves at most one torn last line; it is detected on
  the next load, dropped with a :class:`~ilqg_envs.errors.TornLineWarning` and recomputed.  A
  malformed line anywhere else is not something this writer produces: it raises
  :class:`~ilqg_envs.errors.FileFormatError` naming the line.
- The file is locked (``flock``) while a sweep writes it: a second sweep on the same file raises
  :class:`~ilqg_envs.errors.ConfigError` instead of interleaving rows.
- A cell that raises, or whose worker dies (killed, out of memory, segfault), raises
  :class:`~ilqg_envs.errors.CellFailedError` naming the cell, after the cells already running have
  finished and been saved; no further cells are started.  Rerunning computes only the missing
  cells, each once.  Ray tasks run with ``max_retries=0`` so that a crash surfaces the same way.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import traceback
import warnings
from collections import deque
from collections.abc import Callable, Iterable
from pathlib import Path

from ilqg_envs.errors import CellFailedError, ConfigError, FileFormatError, TornLineWarning

try:  # POSIX advisory locks; on other systems the file is simply not locked
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None

EXECUTORS = ("serial", "process", "ray")

__all__ = ["run_sweep", "cell_key", "load_rows", "EXECUTORS"]

# example cells live in baselines.cells (importable, so every executor can pickle them)


def cell_key(cell: dict) -> str:
    """A stable identifier of a cell: sha1 of its canonical JSON (sorted keys)."""
    try:
        blob = json.dumps(cell, sort_keys=True, separators=(",", ":"))
    except TypeError as exc:
        raise ConfigError(
            f"cell: expected a JSON-serialisable dict, found {cell!r} ({exc})"
        ) from None
    return hashlib.sha1(blob.encode()).hexdigest()[:16]


def _parse_record(line: bytes):
    """The record of one line, or None if the line is not a complete sweep record."""
    try:
        rec = json.loads(line)
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None
    return rec if isinstance(rec, dict) and "key" in rec and "result" in rec else None


def _split(data: bytes):
    """(complete lines, tail after the last newline)."""
    *lines, tail = data.split(b"\n")
    return lines, tail


def load_rows(path) -> dict[str, dict]:
    """Finished rows of a sweep file, ``{cell key: {"key", "cell", "result"}}``.

    A torn last line (no final newline and not a complete record: the writer was killed
    mid-write) is dropped with a :class:`TornLineWarning`; a complete last record whose newline
    is missing is kept.  Any other line that is not a record raises :class:`FileFormatError`.
    """
    path = Path(path)
    rows: dict[str, dict] = {}
    if not path.exists():
        return rows
    lines, tail = _split(path.read_bytes())
    for i, line in enumerate(lines, 1):
        if not line.strip():
            continue
        rec = _parse_record(line)
        if rec is None:
            raise FileFormatError(
                f"path: line {i} of {path} is not a sweep record "
                f"(expected a JSON object with 'key' and 'result'), found {line[:80]!r}"
            )
        rows[rec["key"]] = rec
    if tail.strip():
        rec = _parse_record(tail)
        if rec is None:
            warnings.warn(
                f"{path}: dropped a torn last line ({len(tail)} bytes, the writer was killed "
                "mid-write); its cell will be recomputed",
                TornLineWarning,
                stacklevel=2,
            )
        else:
            rows[rec["key"]] = rec
    return rows


class ResultsWriter:
    """Exclusive appender of whole, fsync'd lines; repairs a torn tail before the first append."""

    def __init__(self, path: Path):
        path.parent.mkdir(parents=True, exist_ok=True)
        created = not path.exists()
        self.fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o644)
        try:
            if fcntl is not None:
                try:
                    fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    raise ConfigError(
                        f"path: {path} is being written by another running sweep; "
                        "wait for it or give this sweep another file"
                    ) from None
            if created:  # make the new directory entry durable too
                dfd = os.open(path.parent, os.O_RDONLY)
                try:
                    os.fsync(dfd)
                finally:
                    os.close(dfd)
            self._repair_tail(path)
        except BaseException:
            os.close(self.fd)
            raise

    def _repair_tail(self, path: Path) -> None:
        data = path.read_bytes()
        if not data or data.endswith(b"\n"):
            return
        lines, tail = _split(data)
        if _parse_record(tail) is not None:  # complete record, only its newline was lost
            os.write(self.fd, b"\n")
        else:
            warnings.warn(
                f"{path}: dropped a torn last line ({len(tail)} bytes, the writer was killed "
                "mid-write); its cell will be recomputed",
                TornLineWarning,
                stacklevel=3,
            )
            os.ftruncate(self.fd, len(data) - len(tail))
        os.fsync(self.fd)

    def write(self, key: str, cell: dict, result: dict) -> None:
        buf = memoryview((json.dumps({"key": key, "cell": cell, "result": result}) + "\n").encode())
        while buf:  # one write() normally; loop in case the kernel takes a partial write
            buf = buf[os.write(self.fd, buf) :]
        os.fsync(self.fd)

    def close(self) -> None:
        os.close(self.fd)  # releases the lock


def _progress(total: int, initial: int, desc: str, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, desc=desc, disable=not enabled, leave=False)


def run_sweep(
    fn: Callable[[dict], dict],
    cells: Iterable[dict],
    path,
    executor: str = "process",
    max_workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
    desc: str = "sweep",
) -> list[dict]:
    """Run ``fn`` on every cell not already in ``path``; return all results in the cells' order.

    Args:
        fn: top-level function cell -> JSON-serialisable dict.
        cells: parameter dicts; each must carry the seeds it needs.
        path: the JSON-lines result file (created; appended to; read back on resume).
        executor: "serial", "process" (a local process pool, the default) or "ray".
        max_workers: number of cells running at once (default: the number of CPUs; for Ray, the
            cluster's CPUs).
        address: Ray cluster address (``"auto"``, ``"ray://host:port"``); None starts a local instance.
        progress: show a tqdm progress bar.

    Returns:
        The result dicts, one per cell, in the order of ``cells``.

    Raises:
        CellFailedError: a cell raised or its worker died (the finished rows are saved; rerun).
        FileFormatError: ``path`` has a malformed line other than a torn last one.
        ConfigError: bad arguments, or another sweep is writing ``path``.
    """
    if executor not in EXECUTORS:
        raise ConfigError(f"executor: expected one of {EXECUTORS}, found {executor!r}")
    if max_workers is not None and (not isinstance(max_workers, int) or max_workers < 1):
        raise ConfigError(f"max_workers: expected an integer >= 1 or None, found {max_workers!r}")
    cells = list(cells)
    keys = [cell_key(c) for c in cells]
    if len(set(keys)) != len(keys):
        raise ConfigError(
            "cells: expected distinct cells, found duplicates (give each cell its own seed or index)"
        )
    path = Path(path)
    writer = ResultsWriter(path)  # lock first, then read: no other sweep can append in between
    try:
        done = load_rows(path)
        todo = [(k, c) for k, c in zip(keys, cells) if k not in done]
        bar = _progress(len(cells), len(cells) - len(todo), desc, progress)
        try:
            for key, cell, result in _EXECUTE[executor](fn, todo, max_workers, address):
                writer.write(key, cell, result)
                done[key] = {"key": key, "cell": cell, "result": result}
                bar.update(1)
        finally:
            bar.close()
    finally:
        writer.close()
    return [done[k]["result"] for k in keys]


def _failure(key: str, cell: dict, what: str) -> CellFailedError:
    return CellFailedError(
        f"sweep cell {key} {json.dumps(cell, sort_keys=True)[:300]} failed: {what}. "
        "The rows finished so far are saved; rerun the sweep to compute the missing cells.",
        key=key,
        cell=cell,
    )


def _serial(fn, todo, max_workers, address):
    for key, cell in todo:
        try:
            result = fn(cell)
        except Exception as exc:
            raise _failure(key, cell, f"{type(exc).__name__}: {exc}") from exc
        yield key, cell, result


def _worker_main(conn, fn) -> None:
    """A process-pool worker: (key, cell) in, ("ok", result) or ("err", exception, traceback) out."""
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):  # the driver is gone
            return
        if msg is None:
            return
        try:
            out = ("ok", fn(msg[1]))
        except Exception as exc:
            out = ("err", exc, traceback.format_exc())
        try:
            conn.send(out)
        except (EOFError, OSError):  # the driver is gone
            return
        except Exception as exc:  # unpicklable result or exception
            conn.send(
                (
                    "err",
                    None,
                    f"{type(exc).__name__} while sending the result back: {exc}\n"
                    + (out[2] if out[0] == "err" else ""),
                )
            )


def _exit_reason(code) -> str:
    if code is not None and code < 0:
        try:
            return f"its worker process died (killed by {signal.Signals(-code).name})"
        except ValueError:
            pass
    return f"its worker process died (exit code {code})"


def _process(fn, todo, max_workers, address):
    import multiprocessing as mp
    from multiprocessing.connection import wait

    if not todo:
        return
    ctx = mp.get_context("spawn")
    queue = deque(todo)
    slots = []  # [process, connection, (key, cell) running or None]
    for _ in range(min(max_workers or os.cpu_count() or 1, len(todo))):
        parent, child = ctx.Pipe()
        proc = ctx.Process(target=_worker_main, args=(child, fn), daemon=True)
        proc.start()
        child.close()
        slots.append([proc, parent, None])
    failure = None

    def dispatch(slot):
        if queue and failure is None:
            slot[2] = queue.popleft()
            slot[1].send(slot[2])

    try:
        for slot in slots:
            dispatch(slot)
        while any(s[2] is not None for s in slots):
            busy = {}
            for s in slots:
                if s[2] is not None:
                    busy[s[1]] = s
                    busy[s[0].sentinel] = s
            for ready in wait(list(busy)):
                slot = busy[ready]
                if slot[2] is None:  # already handled through its other handle
                    continue
                key, cell = slot[2]
                msg = None
                if slot[1].poll():
                    try:
                        msg = slot[1].recv()
                    except (EOFError, OSError):
                        msg = None
                if msg is None:
                    slot[0].join(timeout=5)
                    failure = failure or _failure(key, cell, _exit_reason(slot[0].exitcode))
                    slot[2] = None
                    slots.remove(slot)
                    slot[1].close()
                    continue
                slot[2] = None
                if msg[0] == "ok":
                    yield key, cell, msg[1]
                    dispatch(slot)
                else:
                    exc, tb = msg[1], msg[2]
                    what = (
                        f"{type(exc).__name__}: {exc}"
                        if exc is not None
                        else "an error in the worker"
                    )
                    err = _failure(key, cell, f"{what}\n--- worker traceback ---\n{tb}")
                    err.__cause__ = exc
                    failure = failure or err
        if failure is not None:
            raise failure
    finally:
        for _proc, conn, _ in slots:
            try:
                conn.send(None)
            except Exception:
                pass
            conn.close()
        for proc, _, _ in slots:
            proc.join(timeout=2)
            if proc.is_alive():
                proc.terminate()
                proc.join()


def _ray(fn, todo, max_workers, address):
    try:
        import ray
        from ray.exceptions import RayError, RayTaskError
    except ImportError:
        raise ConfigError(
            "executor: 'ray' needs the optional extra: pip install 'ilqg-envs[ray]'"
        ) from None
    if not todo:
        return
    started = False
    if not ray.is_initialized():
        kw = dict(address=address) if address else dict(num_cpus=max_workers or os.cpu_count() or 1)
        ray.init(include_dashboard=False, log_to_driver=False, ignore_reinit_error=True, **kw)
        started = True
    try:
        window = max_workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        remote = ray.remote(max_retries=0)(fn)  # a crash surfaces as an error naming the cell
        queue = deque(todo)
        running: dict = {}
        failure = None
        while queue and len(running) < window:
            key, cell = queue.popleft()
            running[remote.remote(cell)] = (key, cell)
        while running:
            ready, _ = ray.wait(list(running), num_returns=1)
            for ref in ready:
                key, cell = running.pop(ref)
                try:
                    result = ray.get(ref)
                except RayTaskError as exc:  # fn raised
                    cause = exc.cause if getattr(exc, "cause", None) is not None else exc
                    err = _failure(key, cell, f"{type(cause).__name__}: {cause}")
                    err.__cause__ = exc
                    failure = failure or err
                    continue
                except RayError as exc:  # the worker died (WorkerCrashedError, OOM, node lost, ...)
                    err = _failure(key, cell, f"its Ray worker died ({type(exc).__name__})")
                    err.__cause__ = exc
                    failure = failure or err
                    continue
                yield key, cell, result
                if queue and failure is None:
                    k2, c2 = queue.popleft()
                    running[remote.remote(c2)] = (k2, c2)
        if failure is not None:
            raise failure
    finally:
        if started:
            ray.shutdown()


_EXECUTE = {"serial": _serial, "process": _process, "ray": _ray}
