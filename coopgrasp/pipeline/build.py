"""Config -> Runtime: every component built by its registered factory, nothing by type name.

What only some backends can do is asked for with their capability Protocols
(coopgrasp.core.protocols) here, once, never guessed at run time."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from coopgrasp.config.errors import ConfigError
from coopgrasp.config.load import Loaded
from coopgrasp.control.safety import SupervisedRobot, Supervisor
from coopgrasp.core.errors import BuildError
from coopgrasp.core.history import History
from coopgrasp.core.protocols import (
    Backend,
    Controller,
    Event,
    Motion,
    OwnForceSensors,
    ProvidesAttachments,
    Sensor,
    Simulated,
    Trajectory,
    capabilities_of,
)
from coopgrasp.core.setup import BackendSetup, ComponentContext, RobotSetup, component_rng
from coopgrasp.pipeline.clock import SimClock, WallClock
from coopgrasp.pipeline.events import World
from coopgrasp.pipeline.faults import SensorFaults
from coopgrasp.registry import Registries
from coopgrasp.robots.meshes import mesh_attachments

#: two approach directions this opposed (cosine) make an opposing pair: a pinch
OPPOSED_COS = -0.99


@dataclass
class Channel:
    """One robot's control chain: sensor -> controller -> (X_d + X_r a) -> motion."""

    name: str
    approach: np.ndarray  # unit approach direction (world)
    sensor: Sensor
    controller: Controller
    motion: Motion
    trajectory: Trajectory
    native: Any = None  # its NativeChannel when the compiled path runs it (see native_dispatch)


@dataclass
class Runtime:
    """Everything the loop needs, built and reset, ready to run."""

    experiment: Any
    backend: Backend
    channels: list[Channel]
    events: list[Event]
    clock: SimClock
    history: History
    resolved_yaml: str
    kinematics: list[Any]  # per robot: its Kinematics, or None for a point end effector
    supervisor: Supervisor  # the safety supervisor (docs/safety.md)
    world: World  # what events act on (backend, sensor faults, X_d offsets)
    grasp_pair: tuple[int, int] | None  # the first two robots that pinch (opposed approaches)
    grasp_width_m: float | None  # the object's width along that pair's axis (None without one)
    attachments: dict[str, bytes] = field(default_factory=dict)  # e.g. URDFs for the log
    simulated: bool = True  # the backend's time is simulated and knows the true force
    control_path: str = "python"  # 'native', 'python' or 'mixed' (per robot: native_dispatch)
    native_build: str = ""  # hash of the native build's sources, when any robot runs native
    python_path_why: dict[str, str] = field(default_factory=dict)  # robot -> why it runs Python
    spans: bool = True  # whole ticks may go in one compiled call where they can (pipeline/span)
    span: Any = None  # the run's NativeSpan once the loop made one (its counters: tests)


def contact_point(
    ee_position_m: np.ndarray, approach: np.ndarray, tip_radius_m: float
) -> np.ndarray:
    """X: the fingertip's leading point along the approach (world, m) from its centre."""
    return ee_position_m + tip_radius_m * approach


def robot_kinematics(
    entry: Any, path: tuple[str | int, ...], obstacles: list[Any] | None = None
) -> Any:
    """The Kinematics of a robot entry at its base pose (None for a point end effector); with
    `start_position_m` its home is solved by IK, clear of `obstacles` (world; None: of
    nothing, not even its own links)."""
    kin = robot_model_kinematics(entry, path)
    if kin is not None and entry.start_position_m is not None:
        solve_start_home(kin, entry, path, obstacles)
    return kin


def robot_model_kinematics(entry: Any, path: tuple[str | int, ...]) -> Any:
    """The Kinematics of a robot entry at its base pose, home as robot.yaml says (None for a
    point end effector)."""
    if entry.spec is None:
        return None
    from coopgrasp.robots.kinematics import Kinematics
    from coopgrasp.robots.model import load_robot_model

    model = load_robot_model(entry.spec, (*path, "spec"))
    return Kinematics(model, entry.base.position_m, entry.base.rpy_rad)


def solve_start_home(
    kin: Any, entry: Any, path: tuple[str | int, ...], obstacles: list[Any] | None
) -> None:
    """Home by IK with the tip's leading point at `start_position_m`, clear of `obstacles` and
    of the robot's own links (with obstacles given); a located BuildError if there is none."""
    approach = np.asarray(entry.approach_axis, float)
    tip = np.asarray(entry.start_position_m, float) - entry.spec.tip_radius_m * approach
    collision = None
    if obstacles is not None:
        from coopgrasp.robots.collision import RobotCollision

        collision = RobotCollision(kin, obstacles)
    res = kin.solve_home(tip, approach, collision=collision)
    if res.ok:
        return
    from coopgrasp.robots.reach import base_that_reaches, binding_limits, miss_text

    found = base_that_reaches(kin, tip, approach, obstacles)
    fix = (
        f"with {found[0]} it reaches (a search over base turns and moves): set that, or move "
        "the start"
        if found
        else "no base turn or move of up to 0.5 m reaches it either: move the start or the base"
    )
    where = (*path, "base") if found else (*path, "start_position_m")
    start = [round(float(v), 4) for v in entry.start_position_m]
    if res.collisions:
        raise BuildError(
            where,
            f"no home with the tip at start_position_m {start} is clear of the scene: "
            f"{res.reason}; {fix} (or give working_mode joint angles of a pose that is clear)",
        )
    raise BuildError(
        where,
        f"no home puts the tip at start_position_m {start}: "
        f"{binding_limits(kin, tip, approach)}; {miss_text(kin, res, tip, approach)}; {fix}",
    )


def robot_kinematics_all(exp: Any) -> dict[str, Any]:
    """Every robot's Kinematics, homes solved: robots whose home robot.yaml fixes first, then
    those with `start_position_m` in the experiment's order, each clear of the scene (floor,
    support, object) and of the robots placed before it."""
    from coopgrasp.robots.collision import RobotCollision, scene_obstacles

    kins = {
        name: robot_model_kinematics(entry, ("robots", name)) for name, entry in exp.robots.items()
    }
    solving = [
        n for n, e in exp.robots.items() if kins[n] is not None and e.start_position_m is not None
    ]
    if not solving:
        return kins
    obstacles = scene_obstacles(exp)
    placed = [n for n in kins if kins[n] is not None and n not in solving]
    for name in placed:
        obstacles += RobotCollision(kins[name]).as_obstacles(kins[name].home_q, name)
    for name in solving:
        solve_start_home(kins[name], exp.robots[name], ("robots", name), obstacles)
        obstacles += RobotCollision(kins[name]).as_obstacles(kins[name].home_q, name)
    return kins


def resolved_yaml(experiment: Any) -> str:
    """The validated experiment with every default filled in, as YAML."""
    data = experiment.model_dump(mode="json")
    return yaml.safe_dump(data, sort_keys=False)


def grasp_pair(approaches: list[np.ndarray]) -> tuple[int, int] | None:
    """The first two robots whose approach directions oppose (a pinch), if any."""
    for i, a in enumerate(approaches):
        for j in range(i + 1, len(approaches)):
            if float(a @ approaches[j]) < OPPOSED_COS:
                return i, j
    return None


#: a ring History holds at least this many flush periods: the writer reads the rows of the flush
#: before while the loop writes the next (recording/process.py's back-pressure: two periods),
#: and keeps the timing columns of the period before that once they are complete
RING_FLUSHES = 4


def flush_period_ticks(exp: Any) -> int:
    """Ticks between two flushes of the log (and calls of the runner's `rows`)."""
    return max(1, int(round(exp.recording.flush_period_s * exp.rate_hz)))


def ring_rows(exp: Any) -> int:
    """Rows of a ring History for an experiment: `recording.history_s` of its ticks, at least
    RING_FLUSHES flush periods."""
    return max(
        int(np.ceil(exp.recording.history_s * exp.rate_hz)), RING_FLUSHES * flush_period_ticks(exp)
    )


def build(
    loaded: Loaded,
    registries: Registries,
    connect: bool = True,
    native: bool = True,
    ring: bool = False,
) -> Runtime:
    """Build and reset every component of a validated experiment; raise located ConfigError.

    With connect=False (`coopgrasp validate`) hardware backends do not open their ports; with
    native=False (`coopgrasp run --no-native`) everything runs the Python path. ring=True
    (`coopgrasp run`): the History is a ring of `recording.history_s` (memory that does not grow
    with the run; its end-of-run numbers then come from analysis.digest), else it holds every
    tick (what the Python API and the tests read after a run)."""
    try:
        runtime = _build(loaded.model, registries, connect, native, ring)
    except BuildError as exc:
        raise ConfigError([loaded.problem(exc.path, exc.message)]) from None
    native_dispatch(runtime, native)
    return runtime


def native_dispatch(runtime: Runtime, native: bool = True) -> None:
    """The one place that decides each robot's control path: a robot whose components are all
    built-ins runs them in one compiled call per tick (coopgrasp/native) when the native module
    is available and `native` is True; any other robot runs its Python components. Sets each
    channel's `native` and the runtime's `control_path` / `native_build` (for the log)."""
    dt = runtime.experiment.dt_s
    runtime.python_path_why = {}
    for ch in runtime.channels:
        ch.native = None
    if native:  # on hardware too: the robots' own sensors (MeasuredForce) are built-ins
        from coopgrasp import native as native_mod

        if native_mod.available():
            from coopgrasp.native.channel import NativeChannel

            for ch in runtime.channels:
                ch.native, why = NativeChannel.create(
                    ch.name, ch.sensor, ch.controller, ch.motion, ch.trajectory, dt
                )
                if why:
                    runtime.python_path_why[ch.name] = why
            runtime.native_build = native_mod.build_hash()
        else:
            native_mod.note_fallback()
    natives = sum(ch.native is not None for ch in runtime.channels)
    runtime.control_path = (
        "native" if natives == len(runtime.channels) else "mixed" if natives else "python"
    )


def _channel(
    exp: Any,
    registries: Registries,
    name: str,
    entry: Any,
    kin: Any,
) -> Channel:
    """One robot's components, each built by its registered factory."""
    path = ("robots", name)
    approach = np.asarray(entry.approach_axis, float)
    limits = entry.safety or exp.safety

    def create(kind: str, config: Any) -> Any:
        rng = component_rng(exp.seed, name, kind)
        ctx = ComponentContext(
            name, (*path, kind), exp.dt_s, rng, approach, kin, limits, registries
        )
        return registries.kind(kind).create(config, ctx, at=(*path, kind))

    return Channel(
        name=name,
        approach=approach,
        sensor=create("sensor", entry.sensor),
        controller=create("controller", entry.controller),
        motion=create("motion", entry.motion),
        trajectory=create("trajectory", entry.trajectory),
    )


def _build(
    exp: Any, registries: Registries, connect: bool = True, native: bool = True, ring: bool = False
) -> Runtime:
    channels: list[Channel] = []
    setups: list[RobotSetup] = []
    attachments: dict[str, bytes] = {}
    kins = robot_kinematics_all(exp)
    for name, entry in exp.robots.items():
        path = ("robots", name)
        kin = kins[name]
        if kin is not None:
            attachments[f"{name}.urdf"] = kin.robot.urdf_text.encode()
            # the meshes travel with the log: replay on another machine still draws them
            attachments.update(mesh_attachments(kin.robot.urdf_text, (*path, "spec", "urdf")))
        channel = _channel(exp, registries, name, entry, kin)
        if entry.start_position_m is not None:
            initial = np.asarray(entry.start_position_m, float)
        elif kin is not None:  # a real robot starts at home: its fingertip's leading point
            home = kin.fk(kin.home_q[kin.act])
            initial = contact_point(home, channel.approach, entry.spec.tip_radius_m)
        else:
            initial = channel.trajectory.initial_position()
        setups.append(RobotSetup(name, entry, path, initial, kin))
        channels.append(channel)

    setup = BackendSetup(exp, setups, exp.dt_s, registries, connect, native)
    backend = registries.backend.create(exp.backend, setup, at=("backend",))
    try:
        return _assemble(exp, registries, backend, channels, setups, attachments, ring)
    except BaseException:
        backend.close()  # ports and physics clients are released even when assembly fails
        raise


def _events(exp: Any, registries: Registries, backend: Backend) -> list[Event]:
    """The declared events, each refused at build if the backend lacks what it acts through."""
    events = []
    for i, ev_cfg in enumerate(exp.events):
        robot = ev_cfg.robot if "robot" in type(ev_cfg).model_fields else None
        if robot is not None and robot not in exp.robots:
            raise BuildError(
                ("events", i, "robot"),
                f"no robot '{robot}' in this experiment; robots: {', '.join(exp.robots)}",
            )
        rng = component_rng(exp.seed, "", f"events[{i}]")
        ev_ctx = ComponentContext("", ("events", i), exp.dt_s, rng, registries=registries)
        event = registries.event.create(ev_cfg, ev_ctx, at=("events", i))
        if event.requires is not None and not isinstance(backend, event.requires):
            has = ", ".join(capabilities_of(backend)) or "nothing"
            raise BuildError(
                ("events", i, "type"),
                f"backend '{exp.backend.type}' cannot do '{ev_cfg.type}': it lacks the "
                f"{event.requires.__name__} capability (it has: {has})",
            )
        events.append(event)
    return events


def _check_command_kinds(
    exp: Any, backend: Backend, channels: list[Channel], setups: list[RobotSetup]
) -> None:
    """Every robot's motion emits the kind of command (torque, position) the backend takes."""
    for ch, setup in zip(channels, setups, strict=True):
        if ch.motion.command_kind != backend.command_kind:
            raise BuildError(
                (*setup.path, "motion", "type"),
                f"motion type '{setup.entry.motion.type}' emits {ch.motion.command_kind} commands "
                f"but backend '{exp.backend.type}' takes {backend.command_kind}",
            )


def _assemble(
    exp: Any,
    registries: Registries,
    backend: Backend,
    channels: list[Channel],
    setups: list[RobotSetup],
    attachments: dict[str, bytes],
    ring: bool = False,
) -> Runtime:
    if isinstance(backend, ProvidesAttachments):  # e.g. the MJCF a simulator generated
        attachments = {**attachments, **backend.attachments}
    _check_command_kinds(exp, backend, channels, setups)
    events = _events(exp, registries, backend)
    _reset(backend, channels)
    for ch, setup in zip(channels, setups, strict=True):
        _check_full_scale(exp, ch, setup)
    names = list(exp.robots)
    supervisor = Supervisor(
        [
            _supervised(exp, backend, i, ch, s)
            for i, (ch, s) in enumerate(zip(channels, setups, strict=True))
        ]
    )
    world = World(
        backend,
        {ch.name: SensorFaults(ch.sensor.range_n) for ch in channels},
        {n: np.zeros(3) for n in names},
    )
    pair = grasp_pair([ch.approach for ch in channels])
    width = None
    if pair is not None:
        width = exp.object.half_extent_along(tuple(channels[pair[0]].approach)) * 2
    simulated = isinstance(backend, Simulated)
    return Runtime(
        experiment=exp,
        backend=backend,
        channels=channels,
        events=events,
        clock=SimClock(exp.rate_hz) if simulated else WallClock(exp.rate_hz),
        history=History(
            exp.n_ticks,
            names,
            [backend.read(i).q_rad.size for i in range(len(channels))],
            [ch.motion.q_target.size for ch in channels],
            rows=ring_rows(exp) if ring else 0,
        ),
        resolved_yaml=resolved_yaml(exp),
        kinematics=[s.kinematics for s in setups],
        supervisor=supervisor,
        world=world,
        grasp_pair=pair,
        grasp_width_m=width,
        attachments=attachments,
        simulated=simulated,
    )


def _reset(backend: Backend, channels: list[Channel]) -> None:
    """The backend and every robot's chain at their initial state (the robots' own sensors in
    place of the models on a backend that has them)."""
    backend.reset()
    if isinstance(backend, OwnForceSensors):
        from coopgrasp.sensors.measured import MeasuredForce

        for i, ch in enumerate(channels):
            ch.sensor = MeasuredForce(backend.read(i), backend.sensor_range_n(i))
    for i, ch in enumerate(channels):
        ch.sensor.reset()
        ch.controller.reset()
        reading = backend.read(i)
        ch.trajectory.bind_start(reading.ee_position_m.copy())
        ch.motion.reset(reading)


def _check_full_scale(exp: Any, ch: Channel, setup: RobotSetup) -> None:
    """A force the supervisor must see over safety.max_force_n has to be readable: the force
    channel's calibrated full scale (where its reading saturates) may not lie below the limit.
    At the limit or above, a force past it reads over it or saturates, and both stop at once."""
    limits = setup.entry.safety or exp.safety
    full_scale = float(ch.sensor.range_n)
    if full_scale >= limits.max_force_n:
        return
    where = "robots." + ch.name + ".safety" if setup.entry.safety else "safety"
    from coopgrasp.sensors.flexiforce import FlexiforceA201
    from coopgrasp.sensors.measured import MeasuredForce

    if isinstance(ch.sensor, MeasuredForce):  # the robot's own sensor: its driver's calibration
        path = (*setup.path, "driver", "force_calibration")
        what = "the force the driver's force_calibration gives the top ADC count"
    elif isinstance(ch.sensor, FlexiforceA201):
        path = (*setup.path, "sensor", "full_scale_n")
        what = f"full_scale_n {ch.sensor.params.full_scale_n:g} N through the sensor's calibration"
    else:
        path, what = (*setup.path, "sensor"), "the sensor's range_n"
    raise BuildError(
        path,
        f"the force channel's calibrated full scale is {full_scale:.3g} N ({what}), below "
        f"{where}.max_force_n = {limits.max_force_n:g} N: a force above {full_scale:.3g} N reads "
        f"{full_scale:.3g} N and the supervisor cannot see it over its limit; raise the full "
        f"scale (the op-amp's gain) or lower {where}.max_force_n",
    )


def _supervised(exp: Any, backend: Backend, i: int, ch: Channel, s: RobotSetup) -> SupervisedRobot:
    """What the supervisor must know of robot i: its limits, its sensor's range, its joints."""
    reading = backend.read(i)
    joints: dict[str, Any] = {}
    if s.kinematics is not None:
        m = s.kinematics.robot
        joints = {
            # the URDF's own limits: the supervisor's margin is measured from them
            "lower_rad": m.urdf_lower[m.actuated],
            "upper_rad": m.urdf_upper[m.actuated],
            "velocity_rad_s": m.velocity[m.actuated],
            "joint_names": tuple(m.actuated_names),
        }
    return SupervisedRobot(
        name=ch.name,
        limits=s.entry.safety or exp.safety,
        approach=ch.approach,
        range_n=float(ch.sensor.range_n),
        initial_command_m=reading.ee_position_m.copy(),
        position_m=reading.ee_position_m,
        **joints,
    )


def default_log_path(experiment_name: str, logs_dir: Path = Path("logs")) -> Path:
    """logs/<experiment>-<UTC time to the millisecond>Z.mcap, reserved exclusively (O_EXCL) by
    creating its empty `.partial` (the log's writer takes it over; nothing appears under the
    final name before the log's first flush), so two runs never share a log: a name already
    taken, or whose `.partial` is, gets -2, -3, ..."""
    import itertools
    import os
    import time

    from coopgrasp.recording.writer import partial_path

    now = time.time()
    stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime(now)) + f".{int(now % 1 * 1000):03d}Z"
    logs_dir.mkdir(parents=True, exist_ok=True)
    for n in itertools.count(1):
        path = logs_dir / f"{experiment_name}-{stamp}{'' if n == 1 else f'-{n}'}.mcap"
        try:
            os.close(os.open(partial_path(path), os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644))
        except FileExistsError:
            continue
        if path.exists():  # published by a run that reserved this name before us
            os.unlink(partial_path(path))
            continue
        return path
    raise AssertionError("unreachable")  # pragma: no cover
