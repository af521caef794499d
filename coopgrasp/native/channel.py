"""One robot's control chain in one compiled call per tick, over the Python components' state.

`NativeChannel` stands beside a robot's Python components (sensor, controller, motion,
trajectory): it copies their parameters and state into a C structure when the run starts, and
each tick runs sensor -> X_d -> supervisor checks -> admittance -> X_c -> IK -> PID -> History
row in C. Whenever anything is not normal (a sensor fault, a limit, an unreachable target, a
latched stop) the C tick changes nothing and hands the tick back: the channel copies its state
into the Python components, the loop runs its Python body (whose supervisor decides and logs),
and the channel copies the state back. So the Python classes stay the one reference of the
science and of every safety decision. The sensor's noise comes from the sensor's own generator,
in the blocks of 1024 its Python model draws, so both paths read the same stream.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from coopgrasp.control.admittance import AdmittanceState, OptimalAdmittance
from coopgrasp.control.motion import EePositionMotion
from coopgrasp.control.pid import JointPidMotion
from coopgrasp.control.trajectory import Sinusoid, SumTrajectory, Waypoints
from coopgrasp.native import core
from coopgrasp.native.tree import Struct, Unsupported, fill_tree
from coopgrasp.sensors.flexiforce import FlexiforceA201, FlexiState
from coopgrasp.sensors.ideal import IdealSensor
from coopgrasp.sensors.measured import MeasuredForce

_SENSOR_IDEAL, _SENSOR_FLEXI, _SENSOR_MEASURED = 0, 1, 2
_MOTION_EE, _MOTION_PID = 0, 1
_WHY = ["none", "unbound", "noise", "force", "offset", "command", "ik", "joints", "stuck"]


def _terms(trajectory: Any) -> list[Any]:
    if type(trajectory) is SumTrajectory:
        return list(trajectory.terms)
    return [trajectory]


def check_builtin(sensor: Any, controller: Any, motion: Any, trajectory: Any) -> str:
    """'' if every component is a built-in the native path implements, else what is not.

    Exact types: a subclass or a plugin registered for a built-in config runs in Python."""
    if type(sensor) not in (FlexiforceA201, IdealSensor, MeasuredForce):
        return f"sensor {type(sensor).__name__}"
    if type(controller) is not OptimalAdmittance:
        return f"controller {type(controller).__name__}"
    if type(motion) is JointPidMotion:
        if motion.gravity:
            return "joint_pid with gravity_compensation"
    elif type(motion) is not EePositionMotion:
        return f"motion {type(motion).__name__}"
    for term in _terms(trajectory):
        if type(term) not in (Waypoints, Sinusoid):
            return f"trajectory {type(term).__name__}"
    return ""


class NativeChannel:
    """The compiled tick of one robot whose components are all built-ins.

    Build with `NativeChannel.create(...)` (None when the robot needs the Python path); the
    loop calls `bind` once, then `tick(k, t)` every tick: True means done, False means run the
    Python body for this tick and call `from_python()` after it.
    """

    def __init__(
        self, name: str, sensor: Any, controller: Any, motion: Any, trajectory: Any, dt_s: float
    ) -> None:
        self.name = name
        self.sensor, self.controller, self.motion, self.trajectory = (
            sensor,
            controller,
            motion,
            trajectory,
        )
        self.s = Struct("channel")
        self._core = core()
        self.kin = motion.kin if type(motion) is JointPidMotion else None
        if self.kin is not None:
            fill_tree(self.s, self.kin.model)
            self._check_kinematics()
        if type(sensor) is FlexiforceA201 and sensor.delay > self.s.limits["MAXD"]:
            raise Unsupported(f"sensor latency of {sensor.delay} ticks")
        if len(_terms(trajectory)) > self.s.limits["MAXT"]:
            raise Unsupported("more trajectory terms than the native path holds")
        self.noise = np.zeros(self.s.limits["NOISE"])
        self.native_ticks = 0  # ticks this channel ran in C
        self.python_ticks = 0  # ticks handed back to the Python body
        self.handed_back: dict[str, int] = {}  # why, counted
        self._dirty = False  # a Python tick ran: the supervisor may hold conditions to clear
        self._bound = False
        self._supervised: Any = None  # the supervisor's state of this robot (bound)
        self._fill_components(dt_s)
        self.from_python()

    @classmethod
    def create(
        cls, name: str, sensor: Any, controller: Any, motion: Any, trajectory: Any, dt_s: float
    ) -> tuple[NativeChannel | None, str]:
        """The native channel of these components (control period dt_s), or (None, why not)."""
        why = check_builtin(sensor, controller, motion, trajectory)
        if not why and any(
            type(term) is Waypoints and len(term.config.points) > core().layout()["MAXW"]
            for term in _terms(trajectory)
        ):
            why = "more waypoints than the native path holds"
        if why:
            return None, why
        try:
            return cls(name, sensor, controller, motion, trajectory, dt_s), ""
        except Unsupported as exc:
            return None, str(exc)

    def _check_kinematics(self) -> None:
        kin, lim = self.kin, self.s.limits
        if kin.n_actuated > lim["MAXA"] or kin.n_task + kin.closure_rows > lim["MAXE"]:
            raise Unsupported("too many actuated joints or IK rows for the native path")
        if len(kin.robot.closures) > lim["MAXC"]:
            raise Unsupported("too many loop closures for the native path")
        if kin.model.nq != kin.model.nv:
            raise Unsupported("continuous joints in a robot's IK")
        if kin.robot.spec.task_frame != "base":
            raise Unsupported("task axes in the world frame (task_frame: world)")

    @property
    def settled(self) -> bool:
        """No Python tick has run since the last native one (whose supervisor may hold a
        condition the next native tick clears): the next tick may go in a span."""
        return not self._dirty

    # --- parameters (read from the Python components when the run starts) ----------------

    def _fill_components(self, dt_s: float) -> None:
        s = self.s
        s["dt"] = dt_s
        sensor = self.sensor
        if type(sensor) is FlexiforceA201:
            p = sensor.params
            s["sensor_kind"] = _SENSOR_FLEXI
            for name, value in (
                ("range", p.range_n),
                ("full_scale", p.full_scale_n),
                ("linearity", p.linearity),
                ("hysteresis", p.hysteresis),
                ("drift", p.drift),
                ("noise_n", p.noise_n),
                ("levels", p.levels),
                ("vref", p.vref_v),
                ("delay", sensor.delay),
                ("sens_gain", p.gain),
                # flexiforce_step's decay of the drift's memory, evaluated the same way
                ("drift_recover", math.exp(-sensor.dt_s / p.recovery_s)),
                # flexiforce_step's expression, evaluated the same way
                ("blend", 1.0 - math.exp(-2.0 * math.pi * p.cutoff_hz * sensor.dt_s)),
            ):
                s[name] = value
            cal = sensor.calibration
            s["cal_n"] = 0 if cal is None else len(cal.coefficients)
            if cal is not None:
                s["cal_c"][: len(cal.coefficients)] = cal.coefficients
                s["cal_offset"] = cal.offset_n
            s["dt"] = sensor.dt_s
        elif type(sensor) is MeasuredForce:  # hardware: the board's calibrated reading
            s["sensor_kind"] = _SENSOR_MEASURED
        else:
            s["sensor_kind"] = _SENSOR_IDEAL
        a = self.controller.params
        s["force_ref"], s["gain"], s["alpha"], s["offset_limit"] = (
            a.force_ref_n,
            a.gain_m_per_n_s,
            a.alpha_s,
            a.offset_limit_m,
        )
        terms = _terms(self.trajectory)
        s["n_terms"] = len(terms)
        maxw = s.limits["MAXW"]
        for m, term in enumerate(terms):
            if type(term) is Waypoints:
                pts = term._points
                if pts is None or len(pts) > maxw:
                    raise Unsupported("waypoints not bound or more than the native path holds")
                s["term_kind"][m] = 0
                s["wp_n"][m] = len(pts)
                s["wp_linear"][m] = float(term.config.interpolation == "linear")
                s["wp_t"][m * maxw : m * maxw + len(pts)] = term.times
                s["wp_p"][m * maxw * 3 : (m * maxw + len(pts)) * 3] = np.asarray(pts).ravel()
            else:
                c = term.config
                s["term_kind"][m] = 1
                s["sin_axis"][3 * m : 3 * m + 3] = term.axis
                s["sin_center"][3 * m : 3 * m + 3] = term.center
                s["sin_amp"][m], s["sin_freq"][m], s["sin_phase"][m] = (
                    c.amplitude_m,
                    c.frequency_hz,
                    c.phase_rad,
                )
                s["sin_start"][m], s["sin_ramp"][m] = c.start_s, c.ramp_s
        motion = self.motion
        if self.kin is None:
            s["motion_kind"] = _MOTION_EE
            self.command = s["cmd"][:3]
            return
        kin = self.kin
        s["motion_kind"] = _MOTION_PID
        s["tip_offset"] = motion.tip_offset
        s["n_act"], s["act"] = kin.n_actuated, kin.act
        s["base_p"], s["base_RT"] = kin.base_p, kin._base_RT
        s["has_R"] = float(motion.R is not None)
        if motion.R is not None:
            s["target_R"] = motion.R
        s["tol"], s["max_iter"] = kin.tol, kin.max_iter
        s["lower"], s["upper"] = kin.robot.lower, kin.robot.upper
        s["n_pos"], s["pos_idx"] = len(kin.pos_rows), kin.pos_rows
        s["n_rot"], s["rot_idx"] = len(kin.rot_rows), kin.rot_rows
        s["ee_frame"] = kin._ee
        closures = kin.robot.closures
        s["n_closure"] = len(closures)
        for c, cl in enumerate(closures):
            s["cl_a"][c], s["cl_b"][c], s["cl_n"][c] = cl.frame_a, cl.frame_b, len(cl.axes)
            s["cl_axes"][3 * c : 3 * c + len(cl.axes)] = cl.axes
        g = motion.gains
        s["kp"], s["kd"], s["ki"], s["int_limit"] = g.kp, g.kd, g.ki, g.integral_limit
        self.command = s["cmd"][: kin.n_actuated]

    def _fill_supervisor(self, supervisor: Any, index: int, reading: Any) -> None:
        s = self.s
        s["robot"] = index
        st = supervisor.state[index]
        robot = st.robot
        lim = robot.limits
        s["approach"] = robot.approach
        s["sat_limit"] = lim.saturation_fraction * robot.range_n
        s["max_force"], s["max_step"] = lim.max_force_n, lim.max_step_m
        s["neg_limit"] = -lim.negative_force_n  # below it: a broken sensor (force.negative)
        s["has_box"] = float(lim.workspace_min_m is not None)
        if lim.workspace_min_m is not None:
            s["box_lo"], s["box_hi"] = lim.workspace_min_m, lim.workspace_max_m
        s["joint_margin"], s["vel_scale"] = lim.joint_margin_rad, lim.max_joint_velocity_fraction
        s["max_offset"] = lim.max_offset_m  # the supervisor's own bound (the law has its copy)
        # check_stuck's thresholds: the tick hands back wherever it could fire
        s["stuck_time"], s["stuck_moved"] = lim.stuck_time_s, lim.stuck_offset_m
        s["stuck_floor"] = lim.negative_force_n
        n_meas = reading.q_rad.size
        if n_meas and n_meas != robot.lower_rad.size:
            raise Unsupported("measured joints and supervised joint limits differ in number")
        s["n_meas"] = n_meas
        s["sup_lower"], s["sup_upper"] = robot.lower_rad, robot.upper_rad
        s["sup_vel"] = robot.velocity_rad_s

    # --- state, both ways ------------------------------------------------------------------

    def from_python(self) -> None:
        """Copy the Python components' state into the channel (after a Python tick)."""
        s, sensor = self.s, self.sensor
        if type(sensor) is FlexiforceA201:
            st = sensor.state
            s["filtered"], s["play"], s["last_n"], s["loaded"] = st
            s["counts"] = sensor.counts
            left = sensor._noise  # reversed: the next sample is the last
            n = len(left)
            self.noise[len(self.noise) - n :] = left[::-1]
            s["noise_pos"], s["need_noise"] = len(self.noise) - n, 0.0
            if sensor.delay:
                s["line"] = list(sensor.line)
                s["line_pos"] = 0.0
        c = self.controller
        s["integral"], s["error0"] = c.state
        s["last_error"] = c.last_error_n
        sup = self._supervised
        if sup is not None:  # the X_r in force, and the memory of the reading, are the
            # supervisor's (Supervisor.sense keeps them on a Python tick)
            s["offset"] = sup.offset_m
            s["mem_force"], s["mem_changed"] = sup.last_force_n, float(sup.changed)
            s["mem_t"], s["mem_offset"] = sup.changed_at_s, sup.offset_at_change_m
        else:
            s["mem_force"], s["mem_changed"], s["mem_t"], s["mem_offset"] = math.nan, 0, 0, 0
        if self.kin is not None:
            m, kin = self.motion, self.kin
            s["q_d"], s["dq_d"], s["pid_int"] = m.q_d, m.dq_d, m.integral
            s["kin_q"] = kin.q
            last = kin._err_for
            if last is not None and last[2] is m.R:
                s["err_valid"] = 1.0
                s["err_q"] = np.frombuffer(last[0], np.float64)
                s["err_target"] = last[1]
                s["err"] = kin._err
            else:
                s["err_valid"] = 0.0
        self._dirty = True

    def to_python(self) -> None:
        """Copy the channel's state into the Python components (before a Python tick)."""
        s, sensor = self.s, self.sensor
        g = s.get
        if type(sensor) is FlexiforceA201:
            sensor.state = FlexiState(g("filtered"), g("play"), g("last_n"), g("loaded"))
            sensor.counts = g("counts")
            sensor._noise = self.noise[int(g("noise_pos")) :].tolist()[::-1]
            if sensor.delay:
                ring = s["line"][: sensor.delay].tolist()
                pos = int(g("line_pos"))
                sensor.line = deque(ring[pos:] + ring[:pos], maxlen=sensor.delay + 1)
        c = self.controller
        c.state = AdmittanceState(g("integral"), g("error0"))
        c.last_error_n = g("last_error")
        c.clamped = False
        sup = self._supervised
        if sup is not None:  # as the native ticks left them (check_stuck's memory too)
            sup.offset_m = g("offset")
            sup.last_force_n, sup.changed = g("mem_force"), bool(g("mem_changed"))
            sup.changed_at_s, sup.offset_at_change_m = g("mem_t"), g("mem_offset")
        if self.kin is not None:
            m, kin = self.motion, self.kin
            n, nq = kin.n_actuated, kin.model.nq
            m.q_d = s["q_d"][:n].copy()
            m.dq_d = s["dq_d"][:n].copy()
            m.integral = s["pid_int"][:n].copy()
            m.target_ok = True  # every native tick's target was reachable
            kin.q = s["kin_q"][:nq].copy()
            kin._jacobians_at = None  # recomputed where needed (the same numbers)
            if g("err_valid"):
                kin._err[:] = s["err"][: kin._err.size]
                kin._err_for = (s["err_q"][:nq].tobytes(), s["err_target"][:3].copy(), m.R)
            else:
                kin._err_for = None

    # --- the loop's side ---------------------------------------------------------------------

    def bind(
        self,
        index: int,
        python_step: Callable[[int, float], float],
        backend: Any,
        supervisor: Any,
        faults: Any,
        target_offset: np.ndarray,
        history: Any,
        x_d: np.ndarray,
        x_c: np.ndarray,
    ) -> Callable[[int, float], float]:
        """The robot's tick function for the loop (pipeline/step.py's signature): the compiled
        tick, or `python_step` for a tick handed back. Points the channel at the reading, the
        History and the loop's X_d / X_c rows, and copies parameters and state from the Python
        components as they are now (after the build's resets)."""
        reading = backend.read(index)
        self._fill_supervisor(supervisor, index, reading)
        self._supervised = supervisor.state[index]
        self.from_python()
        self._dirty = False
        sl = self._core.layout()["slots"]
        bind, buf, n = self._core.bind, self.s.buf, len(history.robot_names)
        self._scratch = np.zeros(2)  # the force and offset outputs (the step returns the force)
        for slot, array, offset, stride in (
            ("in_q", reading.q_rad, 0, 0),
            ("in_dq", reading.dq_rad_s, 0, 0),
            ("in_tau", reading.tau_nm, 0, 0),
            ("in_ee", reading.ee_position_m, 0, 0),
            ("in_toff", target_offset, 0, 0),
            ("in_noise", self.noise, 0, 0),
            ("io_prev", self._supervised.previous, 0, 0),
            ("out_force", self._scratch, 0, 0),
            ("out_offset", self._scratch, 1, 0),
            ("out_xd", x_d, 0, 0),
            ("out_xc", x_c, 0, 0),
            ("h_q", history.q[index], 0, history.q[index].shape[1]),
            ("h_dq", history.dq[index], 0, history.dq[index].shape[1]),
            ("h_tau", history.tau[index], 0, history.tau[index].shape[1]),
            ("h_qd", history.q_d[index], 0, history.q_d[index].shape[1]),
            ("h_x", history.x, 3 * index, 3 * n),
            ("h_ftrue", history.force_true, index, n),
            ("h_xr", history.x_r, index, n),
            ("h_fref", history.force_ref, index, n),
            ("h_err", history.error, index, n),
        ):
            bind(buf, sl[slot], array, offset, stride)
        self._bound = True
        tick, why = self._core.tick, self.s.doubles[self.s.fields["why"][0] :]
        command, read, reading_of = backend.command, backend.read, reading
        passed = supervisor.passed
        cmd = self.command

        # hardware: the force is the board's own reading, and a reading that is not the answer
        # to the last command (age_s > 0) or a failed link is the supervisor's to judge
        measured = type(self.sensor) is MeasuredForce

        def step(k: int, t: float) -> float:  # k: the History row of this tick
            read(index)  # the live reading, as the Python step reads it (on hardware the tick's
            # first read takes in what the devices sent)
            if (
                faults.mode is None
                and supervisor.stopped_at is None
                and reading_of.age_s <= 0.0
                and not reading_of.fault
            ):
                f = tick(buf, k, t, reading_of.force_n if measured else reading_of.force_true_n)
                if f == f:  # not NaN: the tick completed
                    command(index, cmd)
                    faults.last = f  # the sensor line's memory, as SensorFaults.apply keeps it
                    faults.last_t = t
                    if self._dirty:  # what a Python tick left in force is over, as it would be
                        passed(index)
                        self._dirty = False
                    self.native_ticks += 1
                    return f
                reason = _WHY[int(why[0])]
                if reason == "noise":  # the block is used up: draw the next as the model would
                    self.noise[:] = self.sensor.rng.standard_normal(self.noise.size)
                    self.s["noise_pos"], self.s["need_noise"] = 0.0, 0.0
                    return step(k, t)
            elif faults.mode is not None:
                reason = "fault"
            elif supervisor.stopped_at is not None:
                reason = "stopped"
            else:
                reason = "link" if reading_of.fault else "stale"
            self.handed_back[reason] = self.handed_back.get(reason, 0) + 1
            self.python_ticks += 1
            self.to_python()
            f = python_step(k, t)
            self.from_python()
            return f

        return step

    def release(self) -> None:
        """End of the run: the Python components get the final state; the arrays are let go."""
        if self._bound:
            self.to_python()
            self._core.unbind(self.s.buf)
            self._bound = False
