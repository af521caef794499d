"""The fixed-rate loop: sense -> control -> actuate -> record, with teardown in `finally`."""

from __future__ import annotations

import contextlib
import signal
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from coopgrasp.core.errors import Signalled
from coopgrasp.core.history import History
from coopgrasp.core.protocols import (
    DeviceClocks,
    DisablesMotors,
    LinkDiagnostics,
    ReportsObjectPose,
    ReportsTrueContacts,
    Simulated,
)
from coopgrasp.core.records import EventRecord
from coopgrasp.pipeline.build import RING_FLUSHES, Runtime, flush_period_ticks
from coopgrasp.pipeline.contacts import unsensed_contacts
from coopgrasp.pipeline.drain import EventDrain
from coopgrasp.pipeline.span import spanner
from coopgrasp.pipeline.step import robot_step
from coopgrasp.pipeline.truth import TruthCheck
from coopgrasp.pipeline.tuning import wall_clock_tuning
from coopgrasp.recording.process import ProcessRecorder
from coopgrasp.recording.recorder import RecorderError, RobotLog
from coopgrasp.recording.scan import is_finalized
from coopgrasp.recording.thread import Recorder

#: progress(ticks_done, ticks_total) is called about every `progress_period_s` of wall time.
ProgressFn = Callable[[int, int], None]
#: rows(history, upto, events): ticks [.., upto) are written (called every flush period and at
#: the end, in tick order, before a ring History overwrites them), with the run's events so far
RowsFn = Callable[[History, int, list[EventRecord]], None]


@dataclass
class RunResult:
    """What a run produced."""

    status: str  # 'completed', 'safe_stop', 'interrupted' or 'failed'
    ticks: int  # ticks executed
    wall_s: float  # wall-clock duration of the loop
    events: list[EventRecord] = field(default_factory=list)  # everything that happened
    log_path: Path | None = None  # the MCAP log, if recorded
    log_finalized: bool = False  # the log was closed with its summary and footer
    log_note: str | None = None  # where the log stands, when its writer was left to finish it
    error: str | None = None  # what failed, if anything
    exception: BaseException | None = None  # the failure itself, for --debug
    signal: int | None = None  # the signal that interrupted the run
    truth_failures: list[str] = field(default_factory=list)  # simulation truth: true force
    # above max_force_n (`truth.force_limit`); the run fails whatever its status
    sim_s: float = 0.0  # simulated duration

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second."""
        return 0.0 if self.wall_s <= 0 else self.sim_s / self.wall_s


def open_recorder(runtime: Runtime, path: Path) -> tuple[Recorder | ProcessRecorder, History]:
    """The log writer for one runtime, and the History the loop must write into: a writer
    process reads it from shared memory, so it is a shared one then (the runtime's own if it
    is shared already: a live view maps that one too)."""
    exp = runtime.experiment
    rec = exp.recording
    robots = [
        RobotLog(
            name=name,
            joint_names=list(kin.robot.actuated_names) if kin is not None else [],
            spec=entry.spec,
            base_position_m=entry.base.position_m,
            base_rpy_rad=entry.base.rpy_rad,
            approach=tuple(entry.approach_axis),
        )
        for (name, entry), kin in zip(exp.robots.items(), runtime.kinematics, strict=True)
    ]
    history = runtime.history
    options: dict = {}
    kind: type[Recorder] | type[ProcessRecorder] = Recorder
    if rec.writer == "process":
        try:
            if history.shared_fd < 0:
                history = History.shared(history.shape)
            kind = ProcessRecorder
        except OSError:  # no room for the shared buffers (a file-size limit): use a thread
            pass
    if kind is ProcessRecorder:
        options["wait_ready"] = False  # started with the stop signals blocked, waited for below
    with _stop_signals_blocked():  # a child inherits the blocked mask: Ctrl-C reaches the whole
        # process group, and the writer must finish the file, not die in its imports
        recorder = kind(
            path,
            history,
            **options,
            never_wait=runtime.clock.wall,  # a wall-clock loop stops on a lagging log, never waits
            experiment_name=exp.name,
            resolved_yaml=runtime.resolved_yaml,
            seed=exp.seed,
            backend=exp.backend.type,
            chunk_size=rec.chunk_size_kib * 1024,
            compression=rec.compression,
            grasp_width_m=runtime.grasp_width_m,
            robots=robots,
            rate_hz=exp.rate_hz,
            tf_rate_hz=rec.tf_rate_hz,
            attachments=runtime.attachments,
            simulated=runtime.simulated,
            wall_clock=runtime.clock.wall,
            control_path=runtime.control_path,
            native_build=runtime.native_build,
            true_contacts=isinstance(runtime.backend, ReportsTrueContacts),
        )
    if isinstance(recorder, ProcessRecorder):
        recorder.wait_ready()
    return recorder, history


@contextlib.contextmanager
def _stop_signals_blocked() -> Iterator[None]:
    """SIGINT and SIGTERM held back (pending, not lost) while a child process starts."""
    stop = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, stop)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def run(
    runtime: Runtime,
    *,
    log_path: Path | None = None,
    progress: ProgressFn | None = None,
    progress_period_s: float = 0.1,
    rows: RowsFn | None = None,
) -> RunResult:
    """Run the experiment to its end (or until interrupted); the log is finalised in any case.
    `rows` is told of the ticks as they are written (a ring History's numbers: analysis/digest)."""
    recorder = None
    result = RunResult(status="completed", ticks=0, wall_s=0.0, log_path=log_path)
    if log_path is not None:
        # the loop starts only with a log whose header is on disk (unless recording is off)
        try:
            recorder, runtime.history = open_recorder(runtime, log_path)
        except RecorderError as exc:
            runtime.backend.close()
            result.log_path = log_path if log_path.exists() else None
            _fail(result, str(exc), exc, runtime, record=True)
            return result
        except KeyboardInterrupt as exc:  # a signal while the writer starts: no tick ran
            _interrupted_at_start(result, runtime, log_path, exc)
            return result
        except BaseException:
            runtime.backend.close()
            raise
    start = time.perf_counter()
    try:
        with wall_clock_tuning(runtime.clock.wall):
            _loop(runtime, recorder, result, progress, progress_period_s, rows)
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM turned into one by the CLI
        _interrupted(result, exc)
    except RecorderError as exc:  # the log cannot be written: stop, say so, keep what is on disk
        _fail(result, str(exc), exc, runtime, record=True)
    except Exception as exc:  # a fault ends the run; the log is still finalised below
        _fail(result, f"{type(exc).__name__}: {exc}", exc, runtime)
    finally:
        _finish(runtime, recorder, result, rows, start, progress)
    return result


def _finish(
    runtime: Runtime,
    recorder: Recorder | ProcessRecorder | None,
    result: RunResult,
    rows: RowsFn | None,
    start: float,
    progress: ProgressFn | None,
) -> None:
    """The end of every run, in this order: motors off (confirmed), the compiled state handed
    back, the last ticks to `rows`, the log finalised, the backend closed."""
    # motors off and confirmed before anything else: the log waits, a robot does not
    try:
        _motors_off(runtime, recorder, result)
    except KeyboardInterrupt as exc:  # a second signal: the DISABLEs are out; go on
        _interrupted(result, exc)
    for ch in runtime.channels:
        if ch.native is not None:
            ch.native.release()  # the Python components hold the final state
    if runtime.span is not None:
        runtime.span.release()
    h = runtime.history
    # the ticks since the last flush to `rows` (close gives them to the writer: a stalled
    # writer is not waited for twice)
    _flusher(runtime, None, rows, result.events)[0](h.count)
    result.ticks = h.count
    result.sim_s = h.count * runtime.experiment.dt_s
    result.wall_s = time.perf_counter() - start
    try:
        if recorder is not None:
            _close_log(runtime, recorder, result)
    finally:
        runtime.backend.close()
    if progress is not None:
        progress(h.count, h.capacity)


#: After an interrupt, how long the log's writer may take to finish the file (wall s) before it
#: is left to finish it on its own (it needs a flush period's rows and the summary: well under
#: a second on a writer that is not stalled).
INTERRUPTED_CLOSE_S = 3.0

#: How long a stop waits for the devices to confirm motors off (wall s): a board answers
#: within a state period and a wire round trip; this allows for a busy machine.
MOTORS_OFF_TIMEOUT_S = 0.5


def _motors_off(
    runtime: Runtime, recorder: Recorder | ProcessRecorder | None, result: RunResult
) -> None:
    """On every way out of the loop, first: real motors off (DisablesMotors), acknowledged by
    their devices, before the log is finalised; the confirmations (or their absence) are
    events of the run and the log."""
    backend = runtime.backend
    if not isinstance(backend, DisablesMotors):
        return
    for record in backend.disable_motors(MOTORS_OFF_TIMEOUT_S):
        result.events.append(record)
        if recorder is not None:
            with contextlib.suppress(RecorderError):  # said by the result; the log's own error
                recorder.event(record)  # is raised by its close


def _interrupted(result: RunResult, exc: KeyboardInterrupt) -> None:
    """A signal stopped the run, or a part of its end (the first signal's number is kept)."""
    if result.status != "interrupted":
        result.status = "interrupted"
        result.signal = exc.signum if isinstance(exc, Signalled) else 2


def _interrupted_at_start(
    result: RunResult, runtime: Runtime, log_path: Path, exc: KeyboardInterrupt
) -> None:
    """A signal while the log's writer started: no tick ran; the writer finishes a log it
    began once the loop is gone (an empty one)."""
    runtime.backend.close()
    result.log_path = log_path if log_path.exists() else None
    result.log_finalized = result.log_path is not None and is_finalized(log_path)
    result.status = "interrupted"
    result.signal = exc.signum if isinstance(exc, Signalled) else 2


def _fail(
    result: RunResult, message: str, exc: BaseException, runtime: Runtime, record: bool = False
) -> None:
    result.status = "failed"
    result.error = message
    result.exception = exc
    if record:
        t = runtime.history.count * runtime.experiment.dt_s
        result.events.append(EventRecord(t, "recorder.io_error", 2, {"message": message}))


def _measurer(runtime: Runtime) -> Callable[[int], np.ndarray]:
    """measure(k) -> the object's centre (world, m) after this tick's steps, writing row k's
    object orientation and each true contact from a backend that reports them (the
    capabilities asked once here: other backends pay nothing for them per tick)."""
    backend, h = runtime.backend, runtime.history
    indices = range(len(runtime.channels))
    pose = backend if isinstance(backend, ReportsObjectPose) else None
    contacts = backend if isinstance(backend, ReportsTrueContacts) else None
    quat, normal, tangential = h.object_quat, h.contact_normal, h.contact_tangential

    def measure(r: int) -> np.ndarray:  # r: this tick's History row
        obj = backend.object_position()
        if pose is not None:  # the object's tilt
            quat[r] = pose.object_pose()[1]
        if contacts is not None:  # each contact's place in its friction cone
            for i in indices:
                c = contacts.true_contact(i)
                normal[r, i] = c.normal_n
                tangential[r, i] = c.tangential_n
        return obj

    return measure


def _deriver(runtime: Runtime) -> Callable[[], None]:
    """derive() fills the gap and separation of every row written so far (History.derive),
    in bulk: before each flush, so the writer and the live view read finished rows, and at
    the end."""
    h = runtime.history
    approach = np.array([ch.approach for ch in runtime.channels], float).reshape(-1, 3)
    pair = runtime.grasp_pair
    return lambda: h.derive(h.count, approach, pair)


def _flusher(
    runtime: Runtime,
    recorder: Recorder | ProcessRecorder | None,
    on_rows: RowsFn | None,
    events: list[EventRecord],
) -> tuple[Callable[[int], bool], int]:
    """flush(upto), called every flush period and at the end: the gap and separation of the
    ticks written since (History.derive), then the writer and `rows` told of them (before a
    ring History overwrites them), True when the run must end at once (_lag_watch); and the
    period in ticks."""
    h = runtime.history
    derive = _deriver(runtime)
    flush_ticks = flush_period_ticks(runtime.experiment)

    def flush(upto: int) -> None:
        derive()
        if recorder is not None:
            recorder.flush(upto)
        if on_rows is not None:
            on_rows(h, upto, events)

    return _lag_watch(runtime, recorder, flush, flush_ticks), flush_ticks


#: How far a wall-clock loop's log writer may fall behind (wall s since the flush it has not
#: answered) before the run stops (`recorder.lag`): two flush periods of the default 0.25 s.
RECORDER_LAG_LIMIT_S = 0.5


def _lag_watch(
    runtime: Runtime,
    recorder: Recorder | ProcessRecorder | None,
    flush: Callable[[int], None],
    flush_ticks: int,
) -> Callable[[int], bool]:
    """The loop's flush(upto), True when the run must end at once. On a wall-clock loop a
    writer behind by RECORDER_LAG_LIMIT_S is a SAFE_STOP through the normal ramp, and the run
    ends at once when the next flush period would overwrite rows of a ring History the writer
    has not written yet (its log intact up to there); a simulation waits for its writer."""
    if recorder is None or not runtime.clock.wall:

        def flush_only(upto: int) -> bool:
            flush(upto)
            return False

        return flush_only
    sup, h, clock = runtime.supervisor, runtime.history, runtime.clock

    def flush_watched(upto: int) -> bool:
        flush(upto)
        lag = recorder.lag_s()
        if lag > 0.0:
            sup.recorder_lag(clock.now_ns * 1e-9, lag, RECORDER_LAG_LIMIT_S, recorder.writer_name)
        return h.ring and upto + flush_ticks - recorder.written > h.rows

    return flush_watched


def _lateness(runtime: Runtime) -> Callable[[], int]:
    """behind() -> late ticks in a row, up to now: as the devices' own clocks saw them where
    the backend has them (DeviceClocks: a command-synchronous device waits for the loop, a real
    one does not), else by the wall clock."""
    backend, clock = runtime.backend, runtime.clock
    if isinstance(backend, DeviceClocks):
        return backend.late_commands
    return lambda: clock.consecutive_overruns


def _loop(
    runtime: Runtime,
    recorder: Recorder | ProcessRecorder | None,
    result: RunResult,
    progress: ProgressFn | None,
    progress_period_s: float,
    on_rows: RowsFn | None = None,
) -> None:
    backend, clock, sup, h = runtime.backend, runtime.clock, runtime.supervisor, runtime.history
    n = len(runtime.channels)
    forces, x_d, x_c = np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3))
    steps = _robot_steps(runtime, x_d, x_c)
    indices = range(n)
    drain, truth = _event_sources(runtime, recorder, result, [backend.read(i) for i in indices])
    declared, measure = drain.declared, _measurer(runtime)
    flush, flush_ticks = _flusher(runtime, recorder, on_rows, result.events)
    if h.ring and h.rows < RING_FLUSHES * flush_ticks:  # the writer would read overwritten rows
        raise ValueError(f"a ring History needs >= {RING_FLUSHES} flush periods of rows")
    behind, perf_ns = _lateness(runtime), time.perf_counter_ns
    next_progress = time.perf_counter()
    rows = h.rows  # tick k is History row k % rows (k itself unless the History is a ring)
    loop = {"forces": forces, "xd": x_d, "xc": x_c}
    span = spanner(runtime, loop, truth, lambda: start_ns, flush, flush_ticks)
    clock.start()
    start_ns = perf_ns()
    k, n_ticks = 0, h.n_ticks
    while k < n_ticks and clock.tick < n_ticks:  # a wall clock's skipped periods count too
        if span is not None and (done := span(k)) > k:  # ticks [k, done) in one compiled call
            k = done
        else:
            tick_ns = perf_ns()
            r = k % rows
            h.wall_ns[r] = tick_ns - start_ns
            t_ns = clock.now_ns
            t = t_ns * 1e-9
            declared(t, forces)  # a fault declared for this tick acts on this tick's samples
            for i in indices:
                forces[i] = steps[i](r, t)
            obj = measure(r)
            h.record(k, t_ns, forces, x_d, x_c, obj)
            if truth is not None:
                truth.check(t, sup.stopped_at is not None)
            drain(t)
            if sup.finished(t):
                h.busy_ns[r] = perf_ns() - tick_ns  # a ring's row holds an older tick's otherwise
                result.status, result.error = "safe_stop", sup.stop_reason
                break
            backend.step()
            k += 1
            if k % flush_ticks == 0 and flush(k):  # a lagging writer's ring is full: end now
                break
            h.busy_ns[r] = perf_ns() - tick_ns
            clock.wait_next()
            if late := behind():
                sup.overruns(t, late)
        if progress is not None and time.perf_counter() >= next_progress:  # in this tick's slack
            progress(k, h.capacity)
            next_progress = time.perf_counter() + progress_period_s
    if sup.stopped and result.status == "completed":  # latched, and the run ended first
        result.status, result.error = "safe_stop", sup.stop_reason


def _event_sources(
    runtime: Runtime,
    recorder: Recorder | ProcessRecorder | None,
    result: RunResult,
    readings: list,
) -> tuple[EventDrain, TruthCheck | None]:
    """The event drain into the result and the log, and the truth check (simulation only)."""
    backend, sup = runtime.backend, runtime.supervisor

    truth = None
    if runtime.experiment.truth.enabled and isinstance(backend, Simulated):
        names = [ch.name for ch in runtime.channels]
        limits = [r.limits.max_force_n for r in sup.robots]
        truth = TruthCheck(runtime.experiment.truth, names, readings, limits)
        result.truth_failures = truth.failures
        # a support carries the object until it is withdrawn: only then can the grasp lose it
        truth.hold(not any(e.type == "withdraw_support" for e in runtime.experiment.events))

    def emit(record: EventRecord) -> None:
        result.events.append(record)
        if recorder is not None:
            recorder.event(record)
        if truth is not None and record.name == "withdraw_support":
            truth.hold(True)

    link = backend if isinstance(backend, LinkDiagnostics) else None
    watch = unsensed_contacts(backend, runtime.history.robot_names)
    records = truth.events if truth is not None else None
    return EventDrain(runtime.events, runtime.world, sup, link, emit, watch, records), truth


def _robot_steps(runtime: Runtime, x_d: np.ndarray, x_c: np.ndarray) -> list:
    """Each robot's tick function, over its rows of the loop's X_d and X_c buffers: the
    compiled one where build.py's native_dispatch chose it (Python for a tick it hands back)."""
    world = runtime.world
    steps = []
    for i, ch in enumerate(runtime.channels):
        faults, offset = world.faults[ch.name], world.offsets[ch.name]
        h, backend, sup = runtime.history, runtime.backend, runtime.supervisor
        step = robot_step(
            i, ch, backend, sup, faults, offset, h, x_d[i], x_c[i], runtime.experiment.dt_s
        )
        if ch.native is not None:
            step = ch.native.bind(i, step, backend, sup, faults, offset, h, x_d[i], x_c[i])
        steps.append(step)
    return steps


def _close_log(runtime: Runtime, recorder: Recorder | ProcessRecorder, result: RunResult) -> None:
    """The backend's link counters as a last event, then finalise the file."""
    h, backend = runtime.history, runtime.backend
    t = h.count * runtime.experiment.dt_s
    try:
        if isinstance(backend, LinkDiagnostics):
            for name, link in zip(h.robot_names, backend.link_stats(), strict=False):
                stats = {"robot": name, **{k: str(v) for k, v in link.items()}}
                stats["message"] = f"{link['port']}: link counters at the end of the run"
                with contextlib.suppress(RecorderError):
                    recorder.event(EventRecord(t, "link.stats", 0, stats))
        # after an interrupt a stalled writer is given up on quickly (it finishes the file on
        # its own), and a second signal stops the wait at once
        quick = result.status == "interrupted"
        recorder.close(h.count, **({"timeout_s": INTERRUPTED_CLOSE_S} if quick else {}))
        result.log_finalized = True
    except KeyboardInterrupt as exc:
        _interrupted(result, exc)
        result.log_note = recorder.left_note
    except RecorderError as exc:
        if recorder.left_note is not None:  # the writer finishes the file on its own
            result.log_note = recorder.left_note
        elif result.status == "completed":
            _fail(result, str(exc), exc, runtime, record=True)
