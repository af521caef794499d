"""The fixed-rate loop: sense -> control -> actuate -> record, with teardown in `finally`."""

from __future__ import annotations

import contextlib
import gc
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from coopgrasp.pipeline.build import Runtime
from coopgrasp.pipeline.events import EventRecord
from coopgrasp.pipeline.history import History
from coopgrasp.recording.process import ProcessRecorder
from coopgrasp.recording.recorder import Recorder, RecorderError, RobotLog

#: GIL switch interval during wall-clock runs (s): how long another thread may keep the loop
#: waiting past a deadline.
WALL_SWITCH_INTERVAL_S = 0.0002

#: progress(ticks_done, ticks_total) is called about every `progress_period_s` of wall time.
ProgressFn = Callable[[int, int], None]


@dataclass
class RunResult:
    """What a run produced."""

    status: str  # 'completed', 'safe_stop', 'interrupted' or 'failed'
    ticks: int  # ticks executed
    wall_s: float  # wall-clock duration of the loop
    events: list[EventRecord] = field(default_factory=list)  # everything that happened
    log_path: Path | None = None  # the MCAP log, if recorded
    error: str | None = None  # what failed, if anything
    exception: BaseException | None = None  # the failure itself, for --debug
    signal: int | None = None  # the signal that interrupted the run

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second."""
        return 0.0 if self.wall_s <= 0 else self.sim_s / self.wall_s

    sim_s: float = 0.0  # simulated duration


def open_recorder(runtime: Runtime, path: Path) -> Recorder | ProcessRecorder:
    """The log writer for one runtime (a writer process moves the History to shared memory)."""
    exp = runtime.experiment
    rec = exp.recording
    robots = [
        RobotLog(
            name=name,
            joint_names=list(entry.spec.actuated_joints) if entry.spec is not None else [],
            spec=entry.spec,
            base_position_m=entry.base.position_m,
            base_rpy_rad=entry.base.rpy_rad,
        )
        for name, entry in exp.robots.items()
    ]
    options: dict = {}
    kind: type[Recorder] | type[ProcessRecorder] = Recorder
    if rec.writer == "process":
        try:
            runtime.history = History.shared(runtime.history.shape)
            kind = ProcessRecorder
            options["wait_ready"] = runtime.clock.wall
        except OSError:  # no room for the shared buffers (a file-size limit): use a thread
            pass
    return kind(
        path,
        runtime.history,
        **options,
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
    )


def run(
    runtime: Runtime,
    *,
    log_path: Path | None = None,
    progress: ProgressFn | None = None,
    progress_period_s: float = 0.1,
) -> RunResult:
    """Run the experiment to its end (or until interrupted); the log is finalised in any case."""
    exp = runtime.experiment
    backend = runtime.backend
    channels = runtime.channels
    clock = runtime.clock
    try:
        recorder = open_recorder(runtime, log_path) if log_path is not None else None
    except BaseException:
        backend.close()
        raise
    h = runtime.history
    dt = exp.dt_s
    n_ticks = h.capacity
    n = len(channels)
    forces = np.zeros(n)
    xd = np.zeros((n, 3))
    xc = np.zeros((n, 3))
    axis = runtime.grasp_axis
    two = n >= 2
    flush_ticks = max(1, int(round(exp.recording.flush_period_s * exp.rate_hz)))
    result = RunResult(status="completed", ticks=0, wall_s=0.0, log_path=log_path)
    sup = runtime.supervisor
    world = runtime.world
    faults = [world.faults[ch.name] for ch in channels]
    target_offsets = [world.offsets[ch.name] for ch in channels]
    positions = [backend.read(i).ee_position_m for i in range(n)]  # live views, for the latch
    offsets = np.zeros(n)
    logged = 0  # events already passed to the recorder
    link_events = getattr(backend, "events", None)  # a hardware backend's link reports
    perf_ns = time.perf_counter_ns
    start = time.perf_counter()
    next_progress = start
    switch = sys.getswitchinterval()
    if clock.wall:
        # another thread (a writer thread's, a plugin's) must not hold the GIL for CPython's
        # default 5 ms when the loop wakes for a deadline
        sys.setswitchinterval(WALL_SWITCH_INTERVAL_S)
        # everything built so far is permanent: no collection pass walks it mid-run
        gc.collect()
        gc.freeze()
    clock.start()
    start_ns = perf_ns()
    try:
        for k in range(n_ticks):
            tick_ns = perf_ns()
            h.wall_ns[k] = tick_ns - start_ns
            t_ns = clock.now_ns
            t = t_ns * 1e-9
            for i, ch in enumerate(channels):
                r = backend.read(i)
                if r.fault:  # a hardware link failed: stop, naming the port
                    sup.link(i, t, r.fault_code, r.fault, positions)
                f, age = faults[i].apply(t, ch.sensor.read(t, r.force_true_n))
                if r.age_s > age:
                    age = r.age_s
                forces[i] = f
                ch.trajectory.position(t, xd[i])
                xd[i] += target_offsets[i]
                if sup.sense(i, t, f, age, positions):  # else HOLD: X_r stays as it was
                    raw = ch.controller.step(f, dt)
                    offsets[i] = sup.offset(i, t, raw, ch.controller.clamped)
                offset = offsets[i]
                np.multiply(ch.approach, offset, out=xc[i])
                xc[i] += xd[i]
                xc[i] = sup.command(i, t, xc[i], positions)
                backend.command(i, ch.motion.command(t, xc[i], r, dt))
                ik = ch.motion.last_ik
                sup.after_motion(i, t, ik is None or ik.ok, r.q_rad, r.dq_rad_s, positions)
                h.q[i][k] = r.q_rad
                h.dq[i][k] = r.dq_rad_s
                h.tau[i][k] = r.tau_nm
                h.q_d[i][k] = ch.motion.q_target
                h.x[k, i] = r.ee_position_m
                h.force_true[k, i] = r.force_true_n
                h.x_r[k, i] = offset
                h.force_ref[k, i] = ch.controller.force_ref_n
                h.error[k, i] = ch.controller.last_error_n
            h.t_ns[k] = t_ns
            h.force[k] = forces
            h.x_d[k] = xd
            h.x_c[k] = xc
            h.object[k] = backend.object_position()
            if two:
                h.separation[k] = abs(float((h.x[k, 1] - h.x[k, 0]) @ axis))
            h.count = k + 1
            for event in runtime.events:
                for record in event.update(t, forces, world):
                    result.events.append(record)
                    if recorder is not None:
                        recorder.event(record)
            if link_events:
                for record in link_events:
                    result.events.append(record)
                    if recorder is not None:
                        recorder.event(record)
                link_events.clear()
            if len(sup.events) > logged:
                for record in sup.events[logged:]:
                    result.events.append(record)
                    if recorder is not None:
                        recorder.event(record)
                logged = len(sup.events)
            if sup.finished(t):
                result.status = "safe_stop"
                result.error = sup.stop_reason
                break
            backend.step()
            if recorder is not None and (k + 1) % flush_ticks == 0:
                recorder.flush(k + 1)
            if progress is not None:  # in this tick's slack, before its deadline
                now = time.perf_counter()
                if now >= next_progress:
                    progress(k + 1, n_ticks)
                    next_progress = now + progress_period_s
            h.busy_ns[k] = perf_ns() - tick_ns
            clock.wait_next()
            if clock.consecutive_overruns:
                sup.overruns(t, clock.consecutive_overruns, positions)
        if sup.stopped and result.status == "completed":  # latched, and the run ended first
            result.status = "safe_stop"
            result.error = sup.stop_reason
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM turned into one by the CLI
        result.status = "interrupted"
        result.signal = getattr(exc, "signum", 2)
    except RecorderError as exc:  # the log cannot be written: stop, say so, keep what is on disk
        result.status = "failed"
        result.error = str(exc)
        result.exception = exc
        result.events.append(
            EventRecord(h.count * dt, "recorder.io_error", 2, {"message": str(exc)})
        )
    except Exception as exc:  # a fault ends the run; the log is still finalised below
        result.status = "failed"
        result.error = f"{type(exc).__name__}: {exc}"
        result.exception = exc
    finally:
        sys.setswitchinterval(switch)
        if clock.wall:
            gc.unfreeze()  # a caller's later work is collected as usual
        result.ticks = h.count
        result.sim_s = h.count * dt
        result.wall_s = time.perf_counter() - start
        try:
            if recorder is not None:
                for name, link in zip(
                    runtime.history.robot_names,
                    getattr(backend, "link_stats", list)(),
                    strict=False,
                ):
                    stats = {"robot": name, **{k: str(v) for k, v in link.items()}}
                    stats["message"] = f"{link['port']}: link counters at the end of the run"
                    with contextlib.suppress(RecorderError):
                        recorder.event(EventRecord(h.count * dt, "link.stats", 0, stats))
                recorder.close(h.count)
        except RecorderError as exc:
            if result.status == "completed":
                result.status = "failed"
                result.error = str(exc)
                result.events.append(
                    EventRecord(h.count * dt, "recorder.io_error", 2, {"message": str(exc)})
                )
        finally:
            backend.close()
        if progress is not None:
            progress(h.count, n_ticks)
    return result
