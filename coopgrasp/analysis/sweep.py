"""Robustness sweeps: one base experiment, axes over any config path, many independent runs.

A sweep file names a base experiment and axes; every point becomes `--set path=value`
overrides of the base, validated before anything runs. Points run in a process pool (or as Ray
tasks); each finished point is appended to `points.jsonl` at once, so an interrupted sweep
resumes where it stopped, and `summary.csv` is rewritten from it at the end. The process that
ran a point writes its row, with one O_APPEND write, so a killed sweep loses no finished point;
a line cut by a kill is dropped on the next run. Pool workers die with the sweep's process.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import itertools
import json
import math
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coopgrasp.config.sweep import Axis, SweepConfig


def axis_values(axis: Axis, rng: np.random.Generator) -> list[Any]:
    """The values of one axis, scaled."""
    if axis.values is not None:
        raw = list(axis.values)
    elif axis.linspace is not None:
        raw = np.linspace(axis.linspace.start, axis.linspace.stop, axis.linspace.num).tolist()
    else:
        assert axis.uniform is not None
        raw = rng.uniform(axis.uniform.low, axis.uniform.high, axis.uniform.n).tolist()
    if axis.scale != 1.0:
        raw = [v * axis.scale for v in raw]
    return raw


@dataclass(frozen=True)
class Point:
    """One run of a sweep."""

    index: int
    values: dict[str, Any]  # axis label -> value
    overrides: list[str]  # every --set of this run
    backend: str | None = None  # `--backend NAME`: that backend's defaults (None: the file's)

    @property
    def key(self) -> str:
        """A stable id of the point's overrides and backend (for resuming)."""
        lines = self.overrides if self.backend is None else [*self.overrides, self.backend]
        return hashlib.sha1("\n".join(lines).encode()).hexdigest()[:12]


def _set_path(path: str, value: Any) -> str:
    """`object.position_m[0]` with 0.004 -> an override that sets one list item."""
    return f"{path}={json.dumps(value)}"


#: Most points a sweep may have (a grid grows as the product of its axes).
MAX_POINTS = 100_000


def expand(sweep: SweepConfig, backend: str | None = None) -> list[Point]:
    """Every point of a sweep, in order (on `backend`'s defaults if given); ValueError for
    more than MAX_POINTS."""
    rng = np.random.default_rng(sweep.seed)
    columns = [axis_values(a, rng) for a in sweep.axes]
    total = math.prod(len(c) for c in columns) if sweep.mode == "grid" else len(columns[0])
    if total > MAX_POINTS:
        raise ValueError(f"the sweep has {total} points; at most {MAX_POINTS} are run")
    labels = [a.label or a.path for a in sweep.axes]
    if sweep.mode == "grid":
        combos: Iterator[tuple] = itertools.product(*columns)
    else:
        if len({len(c) for c in columns}) != 1:
            raise ValueError("mode zip needs axes of equal length")
        combos = zip(*columns, strict=True)
    points = []
    for i, combo in enumerate(combos):
        overrides = list(sweep.overrides)
        overrides += [_set_path(a.path, v) for a, v in zip(sweep.axes, combo, strict=True)]
        points.append(Point(i, dict(zip(labels, combo, strict=True)), overrides, backend))
    return points


def row_from_run(point: Point, runtime: Any, result: Any) -> dict[str, Any]:
    """The summary row of one finished run."""
    from coopgrasp.analysis.metrics import compute_metrics
    from coopgrasp.analysis.summary import axis_of, run_claims

    row: dict[str, Any] = {"point": point.index, "key": point.key, **point.values}
    row["status"] = result.status
    row["error"] = result.error or ""
    if runtime.history.count:
        m = compute_metrics(
            runtime.history, result.events, runtime.grasp_width_m, axis_of(runtime.experiment)
        )
        settle = [f.settling_time_s for f in m.forces]
        claims = run_claims(runtime, result)
        held = next((c.passed for c in claims if c.name == "grasp_held"), m.grasp_held)
        # "held" as the experiment claims it (its expect: grasp_held), else the judgement
        row["grasp_held"] = bool(held and result.status == "completed")
        row["claims_met"] = bool(
            all(c.passed is not False for c in claims) and result.status == "completed"
        )
        row["claims_failed"] = ";".join(c.name for c in claims if c.passed is False)
        row["settling_time_s"] = max(settle) if all(s is not None for s in settle) else math.nan
        row["peak_force_n"] = max(f.peak_force_n for f in m.forces)
        row["steady_state_error_n"] = max(abs(f.steady_state_error_n) for f in m.forces)
        row["slip_mm"] = m.slip_m * 1e3
        row["first_contact_s"] = max((f.first_contact_s or math.nan) for f in m.forces)
    return row


def run_point(
    base: str, point: Point, log_dir: str | None, sink: str | None = None
) -> dict[str, Any]:
    """Run one point in this process (what a worker executes); never raises.

    With `sink`, the row is appended to that points.jsonl at once, by the process that ran the
    point, so a finished point survives whatever happens to the sweep's own process."""
    row = _run_point(base, point, log_dir)
    if sink is not None:
        try:
            append_row(Path(sink), row)
        except OSError as exc:  # the parent raises it: a full disk ends the sweep
            row["_unsaved"] = f"{exc.strerror or exc}"
    return row


def append_row(sink: Path, row: dict[str, Any]) -> None:
    """Append one row as one line with one write() (O_APPEND: lines never interleave)."""
    line = (json.dumps(row, default=float) + "\n").encode()
    fd = os.open(sink, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        view = memoryview(line)
        while view:
            view = view[os.write(fd, view) :]
    finally:
        os.close(fd)


def _run_point(base: str, point: Point, log_dir: str | None) -> dict[str, Any]:
    try:
        from coopgrasp.builtins import default_registries
        from coopgrasp.config.load import load_experiment
        from coopgrasp.pipeline.build import build
        from coopgrasp.pipeline.runner import run

        registries = default_registries()
        loaded = load_experiment(base, registries, point.overrides, point.backend)
        runtime = build(loaded, registries)
        log = Path(log_dir) / f"point{point.index:05d}.mcap" if log_dir else None
        result = run(runtime, log_path=log)
        return row_from_run(point, runtime, result)
    except Exception as exc:  # a failed point is a row, not a failed sweep
        return {
            "point": point.index,
            "key": point.key,
            **point.values,
            "status": "failed",
            "error": f"{type(exc).__name__}: {exc}",
        }


def validate_points(sweep: SweepConfig, points: list[Point], registries: Any) -> list[str]:
    """Every point's config checked before anything runs: the problems, with path and values."""
    from coopgrasp.config.errors import ConfigError
    from coopgrasp.config.load import load_experiment

    backend = points[0].backend if points else None
    try:  # the base with the sweep's own overrides: a mistake there is one line, not one a point
        load_experiment(sweep.base, registries, sweep.overrides, backend)
    except ConfigError as exc:
        return [f"base: {prob}" for prob in exc.problems]
    problems = []
    for p in points:
        try:
            load_experiment(sweep.base, registries, p.overrides, p.backend)
        except ConfigError as exc:
            where = ", ".join(f"{k}={v!r}" for k, v in p.values.items())
            problems += [f"point {p.index} ({where}): {prob}" for prob in exc.problems]
    return problems


def point_warnings(sweep: SweepConfig, points: list[Point], registries: Any) -> list[str]:
    """The warnings of every (valid) point, e.g. a broken delay bound, with the point's values."""
    from coopgrasp.config.load import load_experiment
    from coopgrasp.pipeline.checks import validate_warnings

    out = []
    for p in points:
        where = ", ".join(f"{k}={v!r}" for k, v in p.values.items())
        loaded = load_experiment(sweep.base, registries, p.overrides, p.backend)
        out += [f"point {p.index} ({where}): {w}" for w in validate_warnings(loaded)]
    return out


def done_points(out: Path) -> dict[str, dict[str, Any]]:
    """Rows already finished (points.jsonl), by point key."""
    path = out / "points.jsonl"
    rows = {}
    if path.exists():
        for line in path.read_bytes().split(b"\n"):
            try:
                row = json.loads(line)
            except (json.JSONDecodeError, UnicodeDecodeError):  # cut by an interrupted write
                continue
            if isinstance(row, dict) and isinstance(row.get("key"), str):
                rows[row["key"]] = row
    return rows


def drop_partial_line(path: Path) -> int:
    """Cut a last line without its newline (a write cut by a kill) off points.jsonl, so the
    next row starts on a line of its own; returns the bytes removed."""
    if not path.is_file():
        return 0
    with open(path, "rb+") as f:
        size = f.seek(0, os.SEEK_END)
        if size == 0:
            return 0
        f.seek(max(0, size - 65536))
        tail = f.read()
        if tail.endswith(b"\n"):
            return 0
        cut = tail.rfind(b"\n")
        keep = size - len(tail) + cut + 1 if cut >= 0 else (0 if size <= 65536 else None)
        if keep is None:  # one line over 64 kB without a newline: not ours; leave it
            f.seek(size)
            f.write(b"\n")
            return 0
        f.truncate(keep)
        return size - keep


def write_summary(out: Path, rows: list[dict[str, Any]]) -> Path:
    """summary.csv (and summary.parquet if pyarrow is there) from the rows, in point order."""
    import csv

    rows = sorted(rows, key=lambda r: r["point"])
    fields: list[str] = []
    for r in rows:
        fields += [k for k in r if k not in fields]
    path = out / "summary.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq

        pq.write_table(
            pa.Table.from_pylist([{k: r.get(k) for k in fields} for r in rows]),
            out / "summary.parquet",
        )
    except ImportError:
        pass
    return path


def run_sweep(
    sweep: SweepConfig,
    out: Path,
    *,
    workers: int = 1,
    executor: str = "local",
    progress: Callable[[int, int], None] | None = None,
    backend: str | None = None,
) -> list[dict[str, Any]]:
    """Run every point not already done (on `backend`'s defaults if given); returns all rows
    (old and new). The folder is locked for the sweep: SweepLocked while another sweep runs
    in it (two would run every point twice and could record a finished point as failed)."""
    out.mkdir(parents=True, exist_ok=True)
    lock = lock_folder(out)
    try:
        return _run_locked(sweep, out, workers, executor, progress, backend)
    finally:
        os.close(lock)  # and with it the lock


class SweepLocked(Exception):
    """Another sweep is running in this folder; the message names its pid."""


LOCK_NAME = ".sweep.lock"  # in the sweep's folder: flock-ed by the sweep running there


def lock_folder(out: Path) -> int:
    """Lock the sweep folder `out` for this process (flock on its `.sweep.lock`, which holds
    the pid); returns the descriptor holding the lock. SweepLocked if another holds it."""
    import fcntl

    fd = os.open(out / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        pid = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
        os.close(fd)
        raise SweepLocked(
            f"{out} is in use by another sweep (pid {pid}): wait for it to end, or give "
            "another --out"
        ) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return fd


def _run_locked(
    sweep: SweepConfig,
    out: Path,
    workers: int,
    executor: str,
    progress: Callable[[int, int], None] | None,
    backend: str | None,
) -> list[dict[str, Any]]:
    points = expand(sweep, backend)
    sink = out / "points.jsonl"
    drop_partial_line(sink)
    done = done_points(out)
    todo = [p for p in points if p.key not in done]
    log_dir = str(out / "logs") if sweep.keep_logs else None
    if log_dir:
        os.makedirs(log_dir, exist_ok=True)
    rows = [done[p.key] for p in points if p.key in done]
    finished = len(rows)
    if progress:
        progress(finished, len(points))
    runs = _execute(executor, workers, str(sweep.base), todo, log_dir, str(sink))
    try:
        for row in runs:
            unsaved = row.pop("_unsaved", "")
            if unsaved:  # a full disk: stop now rather than run points whose rows are lost
                code = errno.ENOSPC if "space" in unsaved else errno.EIO
                raise OSError(code, unsaved, str(sink))
            rows.append(row)
            finished += 1
            if progress:
                progress(finished, len(points))
    finally:
        runs.close()  # a pool cancels the points not started
    write_summary(out, rows)
    return rows


def _die_with_parent(parent: int) -> None:
    """Pool-worker initializer: the worker ends when the sweep's process does, SIGKILL too.

    PR_SET_PDEATHSIG has the kernel kill it at once (Linux); a thread watching the parent's
    pid covers other systems and the window before prctl."""
    import signal
    import threading
    import time

    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)
    # Ctrl-C reaches the whole process group: the sweep's process stops, and terminates us
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def _execute(
    executor: str,
    workers: int,
    base: str,
    todo: list[Point],
    log_dir: str | None,
    sink: str,
):
    if executor == "ray":
        try:
            import ray
        except ImportError as exc:
            raise RuntimeError("executor 'ray' needs Ray: pip install 'coopgrasp[ray]'") from exc
        if not ray.is_initialized():
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        task = ray.remote(run_point)
        pending = [task.remote(base, p, log_dir, sink) for p in todo]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            yield ray.get(ready[0])
        return
    if workers <= 1:
        for p in todo:
            yield run_point(base, p, log_dir, sink)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # fresh interpreters: no pybullet or thread state carried over from this process
    with ProcessPoolExecutor(
        max_workers=workers,
        mp_context=mp.get_context("spawn"),
        initializer=_die_with_parent,
        initargs=(os.getpid(),),
    ) as pool:
        futures = [pool.submit(run_point, base, p, log_dir, sink) for p in todo]
        try:
            for f in as_completed(futures):
                yield f.result()
        except BaseException:  # a signal, or the sweep stopping early (a full disk)
            _terminate_workers(pool)
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def _terminate_workers(pool: Any) -> None:
    """End a pool's workers now (SIGTERM; SIGKILL for one still there after 5 s) rather than
    wait for their points: a point cut short writes no row, so the next run redoes it; the
    pool's queues and semaphores are then released by its shutdown, not leaked."""
    procs = list((pool._processes or {}).values())  # the executor's own table of workers
    for proc in procs:
        with contextlib.suppress(OSError, ValueError):
            proc.terminate()
    for proc in procs:
        proc.join(5.0)
        if proc.is_alive():
            with contextlib.suppress(OSError, ValueError):
                proc.kill()
            proc.join(5.0)
