"""Whole ticks in one compiled call: the robots' native ticks and the simulator's steps.

When every robot runs native and the backend can be stepped from C (`StepsNatively`: MuJoCo),
the loop hands `NativeSpan.run` the ticks up to its next flush for as long as its Python-only
parts would do nothing: the declared events are quiet (`Foreseeable`), the truth check would
change nothing, no fault or stop is in force. The C loop (src/span.c) is the Python loop's tick
operation by operation; it stops before the first tick where that no longer holds, or where a
robot hands its tick back, and the Python loop runs that tick as always. So the runs are the
same to the bit with and without spans (tests/native/test_span.py).
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from coopgrasp.core.records import Quiet
from coopgrasp.native import core
from coopgrasp.native.tree import Struct, Unsupported

#: why a span stopped (src/span.h CG_SPAN_*)
STATUS = [
    "end", "event", "truth", "handback", "diverged", "unbound", "mujoco_error", "interrupted"
]  # fmt: skip


class MujocoStepper(NamedTuple):
    """What a MuJoCo backend gives a span (backends/mujoco.py native_stepper): its arrays,
    which it keeps alive and in place, and the addresses of its model, data and functions."""

    arena: np.ndarray  # one float64 view over MjData's arrays
    gather_idx: np.ndarray  # int64: the readings' places in the arena
    gathered: np.ndarray  # the readings, gathered (views of it are the robots' readings)
    layout: dict[str, int]  # where ee, pos, quat, force and slots start in `gathered`
    tau: np.ndarray  # the readings' applied torques, all robots
    torque: np.ndarray  # the torques commanded, all robots (clipped)
    effort: np.ndarray  # their limits (N*m)
    ee: np.ndarray  # the readings' fingertip positions (n x 3)
    ctrl: np.ndarray  # MjData.ctrl
    sensordata: np.ndarray  # MjData.sensordata
    motor_at: list[int]  # robot i's torques are torque[motor_at[i]:motor_at[i + 1]]
    approach: np.ndarray  # each robot's sensor axis (n x 3)
    tip_offset: np.ndarray  # each fingertip's offset from its body (n x 3, m)
    contacts_adr: list[int]  # each robot's contact sensor in sensordata
    n_slots: int  # contact slots per robot
    steps_per_tick: int
    bad_qacc: int  # address of MjData.warning[mjWARN_BADQACC].number (int32)
    model: int  # address of the mjModel
    data: int  # address of the mjData


class IdealStepper(NamedTuple):
    """What the ideal backend gives a span (backends/ideal.py native_stepper): its native
    step's structure, whose readings are bound already."""

    state: bytearray  # the cg_ideal structure (native.tree.Struct("ideal").buf)


_MUJOCO, _IDEAL = 0, 1  # src/span.h CG_BACKEND_*


def mujoco_functions() -> tuple[int, int, int, int]:
    """Addresses of mj_step, mj_step1 and mj_step2 in the libmujoco the bindings loaded, and
    of its error hook (the variable mju_user_error)."""
    import mujoco

    libs = sorted(Path(mujoco.__file__).parent.glob("libmujoco.so*"))
    if not libs:
        raise Unsupported("no libmujoco beside the mujoco bindings")
    lib = ctypes.CDLL(str(libs[-1]))  # already loaded by the bindings: the same library
    step, step1, step2 = (
        ctypes.cast(lib[name], ctypes.c_void_p).value
        for name in ("mj_step", "mj_step1", "mj_step2")
    )
    hook = ctypes.addressof(ctypes.c_void_p.in_dll(lib, "mju_user_error"))
    return step, step1, step2, hook


class NativeSpan:
    """The compiled span of one run: bound once (`bind`), then `run(k0, k_end)` per span."""

    def __init__(self, n_robots: int) -> None:
        self.s = Struct("span")
        self._core = core()
        lim = self.s.limits
        if n_robots > lim["MAXR"]:
            raise Unsupported(f"more than {lim['MAXR']} robots in one span")
        self.n = n_robots
        self.s["n"] = n_robots
        self._keep: list[Any] = []  # every array bound: alive while bound
        self.ticks = 0  # ticks run in spans
        self.spans = 0  # calls that ran at least one tick
        self.stops: dict[str, int] = {}  # why spans stopped before their end, counted
        self.status = "end"

    def bind(
        self,
        stepper: MujocoStepper | IdealStepper,
        channels: list[Any],
        loop: dict[str, np.ndarray],
        history: Any,
        rows: int,
        period_ns: int,
    ) -> None:
        """Point the span at the backend's state, the robots' channels (NativeChannel.s.buf,
        bound by the loop already), the loop's buffers ('forces', 'xd', 'xc') and the
        History's columns."""
        s, c = self.s, self._core
        lay = c.layout()
        s["period_ns"], s["rows"] = period_ns, rows
        h = history
        doubles = {
            "forces": loop["forces"],
            "xd": loop["xd"],
            "xc": loop["xc"],
            "h_force": h.force,
            "h_xd": h.x_d,
            "h_xc": h.x_c,
            "h_object": h.object,
            "h_quat": h.object_quat,
            "h_normal": h.contact_normal,
            "h_tangential": h.contact_tangential,
        }
        if isinstance(stepper, IdealStepper):
            s["backend"] = _IDEAL
            c.span_ideal(s.buf, stepper.state)
        else:
            s["backend"] = _MUJOCO
            doubles |= self._bind_mujoco(stepper)
        for name, index in lay["span_doubles"].items():
            if name in doubles:
                c.span_bind(s.buf, 0, index, doubles[name])
        ints = {"h_wall": h.wall_ns, "h_busy": h.busy_ns, "h_tns": h.t_ns}
        for name, index in lay["span_int64"].items():
            c.span_bind(s.buf, 1, index, ints[name])
        for i, ch in enumerate(channels):
            c.span_channel(s.buf, i, ch.s.buf)
        self._keep = [stepper, channels, loop, history, doubles, ints]

    def _bind_mujoco(self, st: MujocoStepper) -> dict[str, np.ndarray]:
        """MuJoCo's parameters, functions and addresses; its arrays, by slot name."""
        s = self.s
        g = st.layout
        for name, value in (
            ("steps_per_tick", st.steps_per_tick),
            ("n_gather", st.gather_idx.size),
            ("n_motor", st.torque.size),
            ("motor_at", st.motor_at),
            ("g_ee", g["ee"]),
            ("g_pos", g["pos"]),
            ("g_quat", g["quat"]),
            ("g_force", g["force"]),
            ("g_slots", g["slots"]),
            ("n_slots", st.n_slots),
            ("contacts_adr", st.contacts_adr),
            ("approach", st.approach),
            ("tip_offset", st.tip_offset),
        ):
            s[name] = value
        idx = st.gather_idx
        if idx.dtype != np.int64 or not idx.flags["C_CONTIGUOUS"]:
            raise Unsupported("the gather's indices are not a contiguous int64 array")
        step, step1, step2, hook = mujoco_functions()
        self._core.span_mujoco(s.buf, idx, st.bad_qacc, step, step1, step2, st.model, st.data, hook)
        return {
            "arena": st.arena.view(np.float64),  # a ctypes view says "<d"; the same memory
            "gather": st.gathered,
            "tau": st.tau,
            "torque": st.torque,
            "effort": st.effort,
            "ee": st.ee,
            "ctrl": st.ctrl,
            "sensordata": st.sensordata,
        }

    def release(self) -> None:
        """Forget every pointer (the run is over)."""
        self._core.span_unbind(self.s.buf)
        self._keep = []

    def conditions(self, quiet: list[Quiet]) -> bool:
        """Set the declared events' conditions; False when there are more than the span holds."""
        s = self.s
        timed = [q for q in quiet if math.isfinite(q.after_s)]
        forced = [q for q in quiet if q.above_n == q.above_n]
        if max(len(timed), len(forced)) > s.limits["MAXEV"]:
            return False
        s["n_time"], s["n_force"] = len(timed), len(forced)
        s["time_start"] = [q.start_s for q in timed]
        s["time_after"] = [q.after_s for q in timed]
        s["force_above"] = [q.above_n for q in forced]
        s["force_flag"] = [float(q.above) for q in forced]
        return True

    def truth(self, check: Any, stopped: bool) -> None:
        """The truth check's state as of now (pipeline/truth.py TruthCheck), or None."""
        s = self.s
        if check is None:
            s["truth"] = 0.0
            return
        s["truth"] = 1.0
        s["grasped"], s["holding"], s["stopped"] = check.grasped, check.holding, stopped
        s["contact_n"], s["lost_n"], s["lost_s"] = check.contact_n, check.lost_n, check.lost_s
        s["max_force"] = check.max_force_n
        s["over"] = check.over
        s["touched"] = check.touched
        s["low_since"] = [math.nan if v is None else v for v in check.low_since]

    def run(self, k0: int, k_end: int, force_true: list[float], start_ns: int) -> int:
        """Ticks [k0, k1) in C, k1 <= k_end, from these true forces (N) and the loop's start
        (perf_counter_ns); returns k1. `force_true_after()` and `status` tell the rest."""
        s = self.s
        s["force_true"] = force_true
        s["start_ns"] = start_ns
        k1 = self._core.span(s.buf, k0, k_end)
        self.status = STATUS[int(s.get("status"))]
        if k1 > k0:
            self.ticks += k1 - k0
            self.spans += 1
        if self.status != "end":
            self.stops[self.status] = self.stops.get(self.status, 0) + 1
        return k1

    @property
    def failure(self) -> str:
        """MuJoCo's error message when the last span ended on one (its last tick was
        recorded, its step failed), else ''."""
        return self._core.span_error(self.s.buf) if self.status == "mujoco_error" else ""

    def force_true_after(self) -> list[float]:
        """Each robot's true force after the last span's last step (N)."""
        return self.s["force_true"][: self.n].tolist()
