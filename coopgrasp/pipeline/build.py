"""Config -> Runtime: every component built by its registered factory, nothing by type name."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from coopgrasp.backends.base import Backend, BackendSetup, BuildError, RobotSetup
from coopgrasp.config.errors import ConfigError
from coopgrasp.config.load import Loaded
from coopgrasp.control.safety import Supervisor
from coopgrasp.control.trajectory import SumTrajectory
from coopgrasp.pipeline.clock import SimClock, WallClock
from coopgrasp.pipeline.events import World
from coopgrasp.pipeline.faults import SensorFaults
from coopgrasp.pipeline.history import History
from coopgrasp.registry import Registries


@dataclass(frozen=True)
class ComponentContext:
    """What a component factory gets besides its config."""

    robot: str  # robot name ('' for experiment-wide components)
    path: tuple[str | int, ...]  # config path of the component, for located errors
    dt_s: float  # control period
    rng: np.random.Generator  # seeded per robot and component: same seed, same run
    approach: np.ndarray | None = None  # the robot's unit approach direction (world)
    kinematics: Any = None  # the robot's Kinematics (None: a point end effector)
    safety: Any = None  # the robot's SafetyConfig


@dataclass
class Channel:
    """One robot's control chain: sensor -> controller -> (X_d + X_r a) -> motion."""

    name: str
    approach: np.ndarray  # unit approach direction (world)
    sensor: Any
    controller: Any
    motion: Any
    trajectory: Any


@dataclass
class Runtime:
    """Everything the loop needs, built and reset, ready to run."""

    experiment: Any
    backend: Backend
    channels: list[Channel]
    events: list[Any]
    clock: SimClock
    history: History
    resolved_yaml: str
    kinematics: list[Any]  # per robot: its Kinematics, or None for a point end effector
    supervisor: Supervisor  # the safety supervisor (docs/safety.md)
    world: World  # what events act on (backend, sensor faults, X_d offsets)
    grasp_axis: np.ndarray  # the first robot's approach direction
    grasp_width_m: float | None  # object width along the grasp axis (None with one robot)
    attachments: dict[str, bytes] = field(default_factory=dict)  # e.g. URDFs for the log
    simulated: bool = True  # the backend knows the true force (simulation)


def contact_point(
    ee_position_m: np.ndarray, approach: np.ndarray, tip_radius_m: float
) -> np.ndarray:
    """X: the fingertip's leading point along the approach (world, m) from its centre."""
    return ee_position_m + tip_radius_m * approach


def _trajectory(registries: Registries, config: Any, ctx: ComponentContext) -> Any:
    # `sum` is the schema's own composition of registered trajectories, not a plugin type.
    terms = getattr(config, "terms", None)
    if getattr(config, "type", None) == "sum" and terms is not None:
        return SumTrajectory([registries.trajectory.create(t, ctx) for t in terms])
    return registries.trajectory.create(config, ctx)


def robot_kinematics(entry: Any, path: tuple[str | int, ...]) -> Any:
    """The Kinematics of a robot entry at its base pose (None for a point end effector)."""
    if entry.spec is None:
        return None
    from coopgrasp.robots.kinematics import Kinematics
    from coopgrasp.robots.model import load_robot_model

    model = load_robot_model(entry.spec, (*path, "spec"))
    return Kinematics(model, entry.base.position_m, entry.base.rpy_rad)


def resolved_yaml(experiment: Any) -> str:
    """The validated experiment with every default filled in, as YAML."""
    data = experiment.model_dump(mode="json")
    return yaml.safe_dump(data, sort_keys=False)


def build(loaded: Loaded, registries: Registries, connect: bool = True) -> Runtime:
    """Build and reset every component of a validated experiment; raise located ConfigError.

    With connect=False (`coopgrasp validate`) hardware backends do not open their ports."""
    try:
        return _build(loaded.model, registries, connect)
    except BuildError as exc:
        raise ConfigError([loaded.problem(exc.path, exc.message)]) from None


def _build(exp: Any, registries: Registries, connect: bool = True) -> Runtime:
    dt = exp.dt_s
    channels: list[Channel] = []
    setups: list[RobotSetup] = []
    seeds = np.random.SeedSequence(exp.seed)
    attachments: dict[str, bytes] = {}
    for name, entry in exp.robots.items():
        path = ("robots", name)
        rngs = [np.random.default_rng(s) for s in seeds.spawn(4)]
        approach = np.asarray(entry.approach_axis, float)
        kin = robot_kinematics(entry, path)
        if kin is not None:
            attachments[f"{name}.urdf"] = kin.robot.urdf_text.encode()

        limits = entry.safety or exp.safety

        def ctx(
            part: str, k: int, name=name, path=path, rngs=rngs, kin=kin, a=approach, lim=limits
        ) -> ComponentContext:
            return ComponentContext(name, (*path, part), dt, rngs[k], a, kin, lim)

        channel = Channel(
            name=name,
            approach=approach,
            sensor=registries.sensor.create(entry.sensor, ctx("sensor", 0)),
            controller=registries.controller.create(entry.controller, ctx("controller", 1)),
            motion=registries.motion.create(entry.motion, ctx("motion", 2)),
            trajectory=_trajectory(registries, entry.trajectory, ctx("trajectory", 3)),
        )
        if entry.start_position_m is not None:
            initial = np.asarray(entry.start_position_m, float)
        elif kin is not None:  # a real robot starts at home: its fingertip's leading point
            initial = contact_point(kin.fk(kin.home_q[kin.act]), approach, entry.spec.tip_radius_m)
        else:
            initial = channel.trajectory.initial_position()
        setups.append(RobotSetup(name, entry, path, initial, kin))
        channels.append(channel)

    backend = registries.backend.create(
        exp.backend, BackendSetup(exp, setups, dt, registries, connect)
    )
    try:
        return _assemble(exp, registries, backend, channels, setups, attachments, seeds)
    except BaseException:
        backend.close()  # ports and physics clients are released even when assembly fails
        raise


def _assemble(
    exp: Any,
    registries: Registries,
    backend: Backend,
    channels: list[Channel],
    setups: list[RobotSetup],
    attachments: dict[str, bytes],
    seeds: np.random.SeedSequence,
) -> Runtime:
    dt = exp.dt_s
    simulated = getattr(backend, "simulated", True)
    for ch, setup in zip(channels, setups, strict=True):
        if ch.motion.command_kind != backend.command_kind:
            raise BuildError(
                (*setup.path, "motion", "type"),
                f"motion type '{setup.entry.motion.type}' emits {ch.motion.command_kind} commands "
                f"but backend '{exp.backend.type}' takes {backend.command_kind}",
            )
    events = []
    for i, ev_cfg in enumerate(exp.events):
        robot = getattr(ev_cfg, "robot", None)
        if robot is not None and robot not in exp.robots:
            raise BuildError(
                ("events", i, "robot"),
                f"no robot '{robot}' in this experiment; robots: {', '.join(exp.robots)}",
            )
        ev_ctx = ComponentContext("", ("events", i), dt, np.random.default_rng(seeds.spawn(1)[0]))
        event = registries.event.create(ev_cfg, ev_ctx)
        if event.requires and event.requires not in backend.supports:
            raise BuildError(
                ("events", i, "type"),
                f"backend '{exp.backend.type}' cannot do '{event.requires}' "
                f"(it supports: {', '.join(sorted(backend.supports)) or 'nothing'})",
            )
        events.append(event)

    backend.reset()
    if not simulated:  # the robots' own sensors replace the simulated sensor models
        from coopgrasp.sensors.measured import MeasuredForce

        for i, ch in enumerate(channels):
            ch.sensor = MeasuredForce(backend.read(i))
    for i, ch in enumerate(channels):
        ch.sensor.reset()
        ch.controller.reset()
        reading = backend.read(i)
        ch.trajectory.bind_start(reading.ee_position_m.copy())
        ch.motion.reset(reading)

    names = list(exp.robots)
    # what a saturated sensor chain reads: the ADC's full scale, else the element's range
    ranges = [
        float(getattr(e.sensor, "full_scale_n", None) or getattr(e.sensor, "range_n", np.inf))
        if simulated
        else backend.sensor_range_n(i)
        for i, e in enumerate(exp.robots.values())
    ]
    supervisor = Supervisor(
        [
            (
                ch.name,
                e.safety or exp.safety,
                ch.approach,
                rng_n,
                backend.read(i).ee_position_m.copy(),
                s.kinematics,
            )
            for i, (ch, e, rng_n, s) in enumerate(
                zip(channels, exp.robots.values(), ranges, setups, strict=True)
            )
        ]
    )
    world = World(
        backend,
        {n: SensorFaults(r) for n, r in zip(names, ranges, strict=True)},
        {n: np.zeros(3) for n in names},
    )
    grasp_axis = channels[0].approach
    width = exp.object.half_extent_along(tuple(grasp_axis)) * 2 if len(channels) >= 2 else None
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
        ),
        resolved_yaml=resolved_yaml(exp),
        kinematics=[s.kinematics for s in setups],
        supervisor=supervisor,
        world=world,
        grasp_axis=grasp_axis,
        grasp_width_m=width,
        attachments=attachments,
        simulated=simulated,
    )


def default_log_path(experiment_name: str, logs_dir: Path = Path("logs")) -> Path:
    """logs/<experiment>-<UTC timestamp>.mcap"""
    import time

    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    return logs_dir / f"{experiment_name}-{stamp}.mcap"
