"""Config models of the built-in pluggable components (each selected by its `type:`)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from coopgrasp.config.base import Config, Direction, Vec3
from coopgrasp.config.schema import EventBase

# --- backends -------------------------------------------------------------------------------


#: Most physics steps one control tick may take (backend.time_step_s against the control
#: period). The shipped experiments take 1 (1 kHz control, 1 ms steps); a contact study may want
#: a 10 us step at 100 Hz control (1000). Beyond, one tick is seconds of work that no signal
#: interrupts (time_step_s 1e-7 at 10 Hz: 10^6 steps a tick), and no contact model here needs it.
MAX_STEPS_PER_TICK = 1000


class RobotModelBackendConfig(Config):
    """Base of the backends that simulate or drive robot models: every robot needs a `spec:`."""


class IdealBackendConfig(Config):
    """The paper's own model: lagged end effectors, a rigid object, linear contact springs."""

    type: Literal["ideal"]  # backend kind
    lag_s: float = Field(0.0, ge=0)  # first-order lag of each end effector (0 = perfect motion)
    object_fixed: bool = False  # clamp the object in place (a wall) instead of letting it move


# --- sensors --------------------------------------------------------------------------------


class IdealSensorConfig(Config):
    """Passes the true contact force through unchanged."""

    type: Literal["ideal"] = "ideal"  # sensor kind


class CalibrationProcedureConfig(Config):
    """How a lab calibrates a force channel (Tekscan's FlexiForce guide), run by `coopgrasp
    calibrate` on the bench and simulated on the sensor model: condition the sensor (load it
    to `conditioning_fraction` x the largest load `conditioning_cycles` times), then a series
    of known loads, up and then down, each held `hold_s` and read as the mean of its last
    `read_s`; the mean of the two branches per load (the hysteresis loop's middle) against the
    load, fitted by a polynomial; re-zeroed unloaded. The run's length never enters it."""

    loads_n: list[float] = Field(min_length=2)  # the known loads (N), near the working force
    hold_s: float = Field(10.0, gt=0)  # the stated hold: each load held this long (s)
    read_s: float = Field(1.0, gt=0)  # ... and read as the mean of its last read_s (s)
    ramp_s: float = Field(1.0, gt=0)  # placing or taking off a load takes this long (s)
    conditioning_cycles: int = Field(4, ge=0)  # Tekscan: exercise the sensor 4-5 times ...
    conditioning_fraction: float = Field(1.1, ge=1.0)  # ... at 110 % of the largest load
    conditioning_hold_s: float = Field(3.0, gt=0)  # each conditioning load held this long (s)
    rest_s: float = Field(90.0, gt=0)  # unloaded between presses (s): the creep recovers
    # (3 x the A201 model's 30 s drift_recovery_s leaves 5 % of the time under load)
    sample_hz: float = Field(100.0, gt=0)  # the calibration logger's rate (not the run's)
    degree: int = Field(2, ge=1, le=3)  # degree of the fitted load(reading) polynomial
    rezero: bool = True  # subtract the unloaded reading's offset at the end

    @model_validator(mode="after")
    def _loads(self) -> CalibrationProcedureConfig:
        if any(v <= 0 for v in self.loads_n):
            raise ValueError("calibration loads must be positive (N); zero is the re-zeroing")
        if len(set(self.loads_n)) <= self.degree:
            raise ValueError(f"a degree-{self.degree} fit needs more than {self.degree} loads")
        if self.read_s > self.hold_s:
            raise ValueError("read_s must not exceed hold_s")
        return self


class CalibrationFitConfig(Config):
    """The numbers a calibration produced (`coopgrasp calibrate` prints them): the load (N) is
    polyval(reading) - offset_n, the reading being the uncalibrated one (N)."""

    coefficients: list[float] = Field(min_length=2, max_length=4)  # lowest degree first
    offset_n: float = 0.0  # the re-zeroing offset (N)


class SensorCalibrationConfig(Config):
    """A force channel's calibration, done before the run (sensors/calibration.py): the
    procedure a lab runs and, once it has run, the fit it produced. With `fit:` the numbers
    are used as they are; without, the procedure runs on the sensor model once (cached on
    disk by its inputs). What it cannot remove stays: the hysteresis half-band, the drift away
    from the calibration's time under load, repeatability, noise."""

    procedure: CalibrationProcedureConfig  # how the lab calibrates (the loads, holds, fit)
    fit: CalibrationFitConfig | None = None  # its result (None: simulate the procedure)


class FlexiforceA201Config(Config):
    """Tekscan FlexiForce A201 behind an op-amp, an RC low-pass and an ADC (data-sheet defaults)."""

    type: Literal["flexiforce_a201"]  # sensor kind
    range_n: float = Field(100.0, gt=0)  # rated range: the sensor saturates here (paper: 0-100 N)
    full_scale_n: float | None = Field(None, gt=0)  # force giving V_ref after the op-amp
    # (the circuit's gain; None = range_n). A smaller full scale buys resolution at low force.
    linearity_error_fs: float = Field(0.03, ge=0)  # < +-3 % of full scale: a bow, 0 at the ends
    hysteresis_fs: float = Field(0.045, ge=0)  # < 4.5 % of full scale, scaled to the reading
    drift_per_decade: float = Field(0.05, ge=0)  # < 5 % per decade of time under constant load
    drift_recovery_s: float = Field(30.0, gt=0)  # unloaded, the drift's memory (time under
    # load) decays with this time constant (this model's assumption: creep recovers over
    # seconds; the data sheet gives no number)
    repeatability_fs: float = Field(0.025, ge=0)  # +-2.5 %: two sessions (a calibration and
    # a run) differ by up to this; each session's sensitivity factor is drawn within +-half
    unit_spread_fraction: float = Field(0.05, ge=0, lt=1)  # unit-to-unit sensitivity spread:
    # each sensor's own factor drawn within +-this from the run's seed (this model's
    # assumption; a calibration removes it)
    noise_n: float = Field(0.005, ge=0)  # white noise (std, N) of the amplified signal
    cutoff_hz: float = Field(30.0, gt=0)  # analog first-order low-pass cut-off
    adc_bits: int = Field(10, ge=1, le=24)  # ADC resolution
    vref_v: float = Field(5.0, gt=0)  # ADC reference voltage (= the op-amp's full-scale output)
    latency_s: float = Field(0.0, ge=0)  # sample latency (whole control periods)
    # None: uncalibrated, the data sheet's errors at their bounds reach the controller
    calibration: SensorCalibrationConfig | None = None  # the lab's calibration before the run


# --- controllers ----------------------------------------------------------------------------


class OptimalAdmittanceConfig(Config):
    """The paper's optimal admittance controller (eqs. 7-11, integral form of eq. 10)."""

    type: Literal["optimal_admittance"]  # controller kind
    force_ref_n: float = Field(1.0, ge=0)  # desired contact force F_r
    gamma: float = Field(gt=0)  # gradient-flow gain (paper: 0.00022 parallel, 0.001 serial)
    alpha: float = Field(0.1, ge=0)  # weight of the force-error derivative (paper: 0.1)
    stiffness: float = Field(1.0, gt=0)  # desired impedance stiffness K (only gamma*K matters)


# --- motion controllers ---------------------------------------------------------------------


class EePositionMotionConfig(Config):
    """Sends the commanded end-effector position X_c straight to the backend."""

    type: Literal["ee_position"] = "ee_position"  # motion-controller kind


class KinematicMotionConfig(Config):
    """Perfect joint tracking: q_d = IK(X_c), and the end effector goes to FK(q_d).

    For backends that take end-effector positions (ideal): the robot's reach, joint limits and
    orientation constraint then shape the motion. Needs a robot `spec`.
    """

    type: Literal["kinematic"]  # motion-controller kind


class JointPidConfig(Config):
    """The paper's motion controller (eqs. 12-13): q_d = IK(X_c), joint PID torques.

    Give the gains (kp, kd, ki: one per actuated joint each), or a closed-loop bandwidth and
    damping ratio from which each joint's gains follow from its inertia at home (explicit
    gains win)."""

    type: Literal["joint_pid"]  # motion-controller kind
    kp: list[float] | None = None  # proportional gains per actuated joint (N*m/rad)
    kd: list[float] | None = None  # derivative gains per actuated joint (N*m*s/rad)
    ki: list[float] | None = None  # integral gains per actuated joint (N*m/(rad*s))
    bandwidth_hz: float | None = Field(None, gt=0)  # joint loop natural frequency (no kp given)
    damping_ratio: float = Field(1.0, gt=0)  # joint loop damping ratio (with bandwidth_hz)
    integral_fraction: float = Field(0.0, ge=0)  # ki = this x kp x omega (with bandwidth_hz)
    integral_limit_rad_s: float = Field(0.5, gt=0)  # anti-windup bound on each |integral of e|
    # add Pinocchio's gravity torque (the paper: off; None = on exactly when the gains come
    # from bandwidth_hz)
    gravity_compensation: bool | None = None

    @model_validator(mode="after")
    def _gains(self) -> JointPidConfig:
        given = [g for g in (self.kp, self.kd, self.ki) if g is not None]
        if self.bandwidth_hz is None and len(given) < 3:
            raise ValueError(
                "give kp, kd and ki (one gain per actuated joint each), or bandwidth_hz"
            )
        if len({len(g) for g in given}) > 1:
            raise ValueError(
                f"kp, kd and ki need one gain per actuated joint each; got "
                f"{[len(g) for g in given]} gains"
            )
        return self


# --- trajectories ---------------------------------------------------------------------------


class Waypoint(Config):
    """One timed waypoint of X_d."""

    t_s: float = Field(ge=0)  # time at which X_d reaches this point
    position_m: Vec3 | None = None  # world position ...
    at: Literal["start"] | None = None  # ... or 'start': where the end effector starts

    @model_validator(mode="after")
    def _one(self) -> Waypoint:
        if (self.position_m is None) == (self.at is None):
            raise ValueError("give exactly one of 'position_m' or 'at: start'")
        return self


class WaypointsConfig(Config):
    """Timed waypoints with smooth interpolation; holds the last point afterwards."""

    type: Literal["waypoints"]  # trajectory kind
    points: list[Waypoint] = Field(min_length=1)  # waypoints in increasing time
    interpolation: Literal["min_jerk", "linear"] = "min_jerk"  # segment shape

    @model_validator(mode="after")
    def _increasing(self) -> WaypointsConfig:
        times = [p.t_s for p in self.points]
        if any(b <= a for a, b in zip(times, times[1:], strict=False)):
            raise ValueError(f"waypoint times must increase strictly, got {times}")
        return self


class SinusoidConfig(Config):
    """An offset A*sin(2*pi*f*(t - start) + phase) along an axis, faded in over ramp_s."""

    type: Literal["sinusoid"]  # trajectory kind
    axis: Direction = (1.0, 0.0, 0.0)  # world direction of the motion
    amplitude_m: float  # amplitude A
    frequency_hz: float = Field(gt=0)  # frequency f
    phase_rad: float = 0.0  # phase at start_s
    start_s: float = Field(0.0, ge=0)  # zero before this time
    ramp_s: float = Field(0.0, ge=0)  # amplitude fades in linearly over this time
    center_m: Vec3 = (0.0, 0.0, 0.0)  # constant added to the offset


# --- events ---------------------------------------------------------------------------------


class PushObjectConfig(EventBase):
    """An external force on the object (the paper's unknown perturbation)."""

    type: Literal["push_object"]  # event kind
    force_n: Vec3  # force in the world frame
    duration_s: float = Field(gt=0)  # how long it acts


class WithdrawSupportConfig(EventBase):
    """Removes the support under the object, so only the grasp holds it."""

    type: Literal["withdraw_support"]  # event kind


class SetObjectStiffnessConfig(EventBase):
    """Changes the object's true contact stiffness mid-run."""

    type: Literal["set_object_stiffness"]  # event kind
    stiffness_n_per_m: float = Field(gt=0)  # new true stiffness K_o


class PybulletBackendConfig(RobotModelBackendConfig):
    """Rigid-body physics in pybullet (DIRECT mode): torque-driven robots, a soft-contact block."""

    type: Literal["pybullet"]  # backend kind
    time_step_s: float = Field(0.001, gt=0, le=0.01)  # physics step; divides the control period
    substeps: int = Field(1, ge=1, le=20)  # pybullet sub-steps per physics step
    gravity_m_s2: Vec3 = (0.0, 0.0, -9.81)  # gravity in the world frame
    solver_iterations: int = Field(50, ge=1)  # constraint solver iterations per step
    fingertip_friction: float = Field(1.0, ge=0)  # fingertip lateral friction (pybullet multiplies
    # it with the object's friction, so 1.0 leaves the object's coefficient as the contact's)
    fingertip_spin_friction: float = Field(0.01, ge=0)  # silicone resists spinning on the face
    fingertip_roll_friction: float = Field(0.01, ge=0)  # ... and rolling along it (as a link turns)
    support: bool = True  # the object starts on a support (withdraw_support removes it)
    support_friction: float = Field(0.3, ge=0)  # friction of the support's top
    floor: bool = True  # a ground plane at z = 0 catches a dropped object
    object_fixed: bool = False  # the object is static (a wall), e.g. to calibrate contacts


class MujocoBackendConfig(RobotModelBackendConfig):
    """Rigid-body physics in MuJoCo: torque-driven robots, a block with explicit N/m compliance."""

    type: Literal["mujoco"]  # backend kind
    time_step_s: float = Field(0.001, gt=0, le=0.01)  # physics step; divides the control period
    gravity_m_s2: Vec3 = (0.0, 0.0, -9.81)  # gravity in the world frame
    integrator: Literal["implicitfast", "Euler", "implicit"] = "implicitfast"  # joint
    # damping and actuator velocity terms implicit (stable with light links), no Coriolis cost
    cone: Literal["elliptic", "pyramidal"] = "elliptic"  # friction cone (elliptic: the true one)
    impratio: float = Field(10.0, ge=1)  # friction-to-normal impedance ratio: > 1 stiffens
    # the soft friction constraint, so a held block creeps less
    noslip_iterations: int = Field(10, ge=0)  # no-slip post-solve: removes the soft model's
    # creep under static friction (without it the block slides out of the grasp)
    solver_iterations: int = Field(100, ge=1)  # Newton solver iterations per step (a cap)
    condim: Literal[3, 4, 6] = 4  # fingertip-pad contact: 3 sliding, 4 + torsion, 6 + rolling
    torsional_friction_m: float = Field(0.0005, ge=0)  # silicone resists spinning on the face
    rolling_friction_m: float = Field(0.0005, ge=0)  # ... and rolling (condim 6 only)
    pad_fingertip_mass_ratio: float = Field(0.3, gt=0, le=1)  # a compliant pad weighs this x
    # the lightest fingertip link: light against the finger that presses it, heavy enough that
    # the near-rigid fingertip contact gives little (~15 um at 1 N) and holds under a push
    contact_damping_ratio: float = Field(1.5, ge=1)  # of the fingertip-pad contact (solref):
    # overdamped, so a sudden push cannot bounce the pad off the fingertip for a step (with 1
    # it did, and one step of zero force resets the FlexiForce model's drift)
    pad_min_period_steps: float = Field(6.0, ge=4)  # ... and at least what keeps the period
    # of its mass on its spring (at the run's stiffest K_o) this many physics steps: stable
    pad_thickness_m: float = Field(0.002, gt=0)  # thickness of a pad (flush with its face)
    support: bool = True  # the object starts on a support (withdraw_support removes it)
    support_friction: float = Field(0.3, ge=0)  # friction of the support's top
    floor: bool = True  # a ground plane at z = 0 catches a dropped object
    object_fixed: bool = False  # the object is static (a wall), e.g. to calibrate contacts


# --- fault injection (events) ---------------------------------------------------------------


class SensorFaultConfig(EventBase):
    """A force-sensor fault on one robot, for a while (docs/safety.md)."""

    type: Literal["sensor_fault"]  # event kind
    robot: str  # which robot's sensor
    fault: Literal["nan", "stuck", "dropout", "saturation", "spike"]  # what goes wrong
    duration_s: float = Field(float("inf"), gt=0)  # how long (default: until the run ends)
    magnitude_n: float = 0.0  # spike height (N); saturation: reading (0 = the sensor's range)


class ContactLossConfig(EventBase):
    """The object is pulled out of the grasp: moved by offset_m at once."""

    type: Literal["contact_loss"]  # event kind
    offset_m: Vec3 = (0.0, 0.0, 0.15)  # displacement of the object (world, m)


class TargetOffsetConfig(EventBase):
    """Adds an offset to one robot's X_d for a while (unreachable targets, joint limits)."""

    type: Literal["target_offset"]  # event kind
    robot: str  # which robot
    offset_m: Vec3  # added to X_d (world, m)
    duration_s: float = Field(float("inf"), gt=0)  # how long


class SetObjectFrictionConfig(EventBase):
    """Changes the object's friction (a slippery object: slip)."""

    type: Literal["set_object_friction"]  # event kind
    friction: float = Field(ge=0)  # new friction coefficient


# --- hardware ---------------------------------------------------------------------------------


class HardwareBackendConfig(RobotModelBackendConfig):
    """Real robots through their drivers (each robot's `driver:`), on the wall clock."""

    type: Literal["hardware"]  # backend kind
    reply_wait_fraction: float = Field(5.0, ge=0, le=20)  # wait at most this x the period for
    # the device's fresh state at the start of a tick: the loop would rather be late (the
    # overrun limit watches that) than run its PID on an old state
    link_timeout_s: float = Field(0.02, gt=0)  # no frame from a device for this long: SAFE_STOP
    link_report_period_s: float = Field(1.0, gt=0)  # link errors are logged at most this often
    emulator: PybulletBackendConfig = PybulletBackendConfig(type="pybullet")  # the physics
    # behind `coopgrasp emulate` (not used by `coopgrasp run`)


class ForceCalibrationConfig(Config):
    """Two-point calibration of the force channel: two (ADC counts, force) pairs on a line."""

    adc_counts: tuple[float, float] = (0.0, 1023.0)  # raw readings at the two loads
    force_n: tuple[float, float] = (0.0, 10.0)  # the loads (N)

    @model_validator(mode="after")
    def _distinct(self) -> ForceCalibrationConfig:
        if self.adc_counts[0] == self.adc_counts[1]:
            raise ValueError("the two calibration points need different adc_counts")
        return self


class SerialDriverConfig(Config):
    """A microcontroller board speaking the coopgrasp serial protocol (docs/hardware-protocol)."""

    type: Literal["serial"]  # driver kind
    port: str  # serial device, e.g. /dev/ttyACM0 (coopgrasp emulate links a pty here)
    baud: int = Field(1_000_000, gt=0)  # line rate; a 1 kHz loop needs >= 1 Mbaud
    low_latency: bool = True  # ask the adapter for low-latency mode where it supports it
    handshake_timeout_s: float = Field(2.0, gt=0)  # wait this long for HELLO_ACK
    counts_per_rev: float = Field(4000.0, gt=0)  # encoder counts per motor turn (1000 ppr x4)
    gear_ratio: list[float] | None = None  # motor turns per joint turn, per joint (None: 1)
    direction: list[Literal[-1, 1]] | None = None  # encoder and motor sign per joint (None: +1)
    zero_rad: list[float] | None = None  # joint angle at count 0 (None: the spec's home pose)
    torque_full_scale_nm: list[float] | None = None  # joint torque at command 1000 (None: the
    # URDF effort limits)
    adc_bits: int = Field(10, ge=1, le=16)  # the force channel's ADC resolution
    force_calibration: ForceCalibrationConfig = ForceCalibrationConfig()  # ADC counts -> N
    velocity_cutoff_hz: float = Field(150.0, gt=0)  # low-pass of the encoder-difference velocity
