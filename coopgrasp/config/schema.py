"""The experiment schema: static models plus the pluggable unions built from the registries.

Every pluggable block (backend, sensor, controller, motion, trajectory, event) is a tagged union
over the config classes registered for its kind, so a plugin adds a `type:` without editing this
file. `experiment_model(registries)` returns the Experiment model for one set of registries.
"""

from __future__ import annotations

import math
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal, Union

from pydantic import (
    BeforeValidator,
    Discriminator,
    Field,
    Tag,
    create_model,
    field_validator,
    model_validator,
)

from coopgrasp.config.base import Config, Direction, FilePath, Vec3, _resolve_path
from coopgrasp.config.claims import ExpectConfig, UncertainConfig

if TYPE_CHECKING:
    from coopgrasp.registry import Registries

NAME_PATTERN = r"^[A-Za-z][A-Za-z0-9_]*$"
TASK_AXES = ("x", "y", "z", "roll", "pitch", "yaw")


class BoxShape(Config):
    """A rectangular block."""

    type: Literal["box"] = "box"  # shape kind
    size_m: Vec3 = (0.05, 0.06, 0.06)  # full edge lengths along world x (the grasp axis), y, z

    def half_extents_m(self) -> tuple[float, float, float]:
        """Half the edge lengths along world x, y, z (m)."""
        x, y, z = self.size_m
        return (x / 2, y / 2, z / 2)

    def half_extent_along(self, direction: tuple[float, float, float]) -> float:
        """Half the block's width along a world direction (its support function), in metres."""
        return sum(abs(d) * h for d, h in zip(direction, self.half_extents_m(), strict=True))


class CylinderShape(Config):
    """An upright cylinder (its axis along world z), e.g. for fingers around it in a plane."""

    type: Literal["cylinder"]  # shape kind
    radius_m: float = Field(gt=0)  # radius
    height_m: float = Field(gt=0)  # length along world z

    def half_extents_m(self) -> tuple[float, float, float]:
        """Half the bounding box's edges along world x, y, z (m)."""
        return (self.radius_m, self.radius_m, self.height_m / 2)

    def half_extent_along(self, direction: tuple[float, float, float]) -> float:
        """Half the cylinder's width along a world direction (its support function), in m."""
        dx, dy, dz = direction
        return self.radius_m * math.hypot(dx, dy) + self.height_m / 2 * abs(dz)


def _shape_kind(value: Any) -> str:
    """The shape's `type:`; a block without one is a box (files written before cylinders)."""
    if isinstance(value, dict):
        return value.get("type", "box")
    return value.type if isinstance(value, BoxShape | CylinderShape) else "box"


#: the object's shape: a box (the default kind) or an upright cylinder
ObjectShape = Annotated[
    Annotated[BoxShape, Tag("box")] | Annotated[CylinderShape, Tag("cylinder")],
    Discriminator(_shape_kind),
]


class ObjectConfig(Config):
    """The grasped object: true properties (unknown to the controllers) and the planner's belief."""

    shape: ObjectShape = BoxShape()  # geometry: {size_m} (a box: `type: box` may be left
    # out, as before cylinders) or {type: cylinder, radius_m, height_m}
    mass_kg: float = Field(0.03, gt=0)  # mass
    friction: float = Field(0.5, ge=0)  # Coulomb friction coefficient against the fingertips
    stiffness_n_per_m: float = Field(800.0, gt=0)  # true contact stiffness K_o of eq. 4
    damping_n_s_per_m: float = Field(0.5, ge=0)  # contact damping (0 = the paper's pure spring)
    position_m: Vec3  # true centre position in the world frame
    nominal_position_m: Vec3 | None = None  # where the planner believes it is (None = true)

    def half_extent_along(self, direction: tuple[float, float, float]) -> float:
        """Half the object's width along a world direction (its support function), in metres."""
        return self.shape.half_extent_along(direction)


class LoopClosure(Config):
    """Two frames of the URDF tree that coincide on the real (closed-chain) robot."""

    frame_a: str  # frame on one branch
    frame_b: str  # frame on the other branch that must coincide with frame_a
    axes: list[Literal["x", "y", "z"]] = ["x", "y", "z"]  # world position axes constrained


class RobotLimits(Config):
    """Per-robot motion limits (URDF limits apply on top of these)."""

    max_joint_velocity_rad_s: float | None = Field(None, gt=0)  # None = URDF value
    joint_margin_rad: float = Field(0.0, ge=0)  # keep this far from URDF position limits


class ToolSpec(Config):
    """The contact tip as a sphere fixed to any link (arms without a fingertip link): the
    framework adds its frame and collision sphere to the model, every backend and the log."""

    name: str = Field("tool", pattern=NAME_PATTERN)  # link/frame name added to the URDF tree
    parent_link: str  # the URDF link the tip is fixed to
    xyz_m: Vec3 = (0.0, 0.0, 0.0)  # tip-sphere centre in the parent link's frame
    rpy_rad: Vec3 = (0.0, 0.0, 0.0)  # tip frame orientation in the parent link's frame
    radius_m: float = Field(0.01, gt=0)  # contact sphere radius (the force is sensed on it)
    approach_axis: Direction = (0.0, 0.0, 1.0)  # tip-frame axis that points into the object
    mass_kg: float = Field(0.01, gt=0)  # mass of the sphere (its inertia: a solid sphere)


class RobotSpec(Config):
    """A robot as data: a URDF plus what the URDF cannot say (robot.yaml)."""

    name: str | None = None  # human-readable model name
    # URDF or xacro file (relative to this YAML file), or package://<package>/<path>
    urdf: Annotated[Path | str, BeforeValidator(_resolve_path)]
    xacro_args: dict[str, str] = {}  # arguments of a .xacro description (name: value)
    package_dirs: list[FilePath] = []  # roots searched for package:// URIs (before the others)
    ee_frame: str | None = None  # frame at the centre of the fingertip (None: the tool's)
    tip_radius_m: float = Field(0.0, ge=0)  # fingertip sphere radius (0 = a point contact)
    tool_axis: Direction = (1.0, 0.0, 0.0)  # ee-frame axis kept along the approach (orientation)
    tool: ToolSpec | None = None  # a contact tip on any link (sets ee_frame, radius and axis)
    actuated_joints: list[str] = []  # joints with motors, in command order ([] = every joint
    # that is neither locked nor a mimic follower, in URDF order)
    locked_joints: dict[str, float] = {}  # joints held fixed at this value (rad or m)
    task_axes: list[Literal["x", "y", "z", "roll", "pitch", "yaw"]] = ["x", "y", "z"]
    task_frame: Literal["base", "world"] = "base"  # the frame whose axes task_axes names
    loop_closures: list[LoopClosure] = []  # closed chains: frames that must coincide
    working_mode: dict[str, float] = {}  # joint angles (rad) near the assembly/working mode
    home: dict[str, float] = {}  # home joint angles in rad by joint name (missing = 0)
    ik_tolerance_m: float = Field(1e-9, gt=0)  # IK converged when the task residual is below
    ik_max_iterations: int = Field(50, ge=1)  # IK gives up (unreachable) after this many steps
    limits: RobotLimits = RobotLimits()  # extra motion limits

    @model_validator(mode="before")
    @classmethod
    def _tool_sets_tip(cls, data: Any) -> Any:
        # the tool is the fingertip: its frame, radius and approach axis fill the tip fields
        if not isinstance(data, dict) or not isinstance(data.get("tool"), dict):
            return data
        for key in ("ee_frame", "tip_radius_m", "tool_axis"):
            if key in data:
                raise ValueError(f"give either 'tool' or '{key}', not both (the tool sets it)")
        tool = data["tool"]
        return {
            **data,
            "ee_frame": tool.get("name", "tool"),
            "tip_radius_m": tool.get("radius_m", 0.01),
            "tool_axis": tool.get("approach_axis", (0.0, 0.0, 1.0)),
        }

    @model_validator(mode="after")
    def _tip(self) -> RobotSpec:
        if self.ee_frame is None:
            raise ValueError("say where the fingertip is: 'tool: {parent_link: ...}' or 'ee_frame'")
        return self


class BasePose(Config):
    """Where a robot's base sits in the world."""

    position_m: Vec3 = (0.0, 0.0, 0.0)  # base origin in the world frame
    rpy_rad: Vec3 = (0.0, 0.0, 0.0)  # base orientation, roll-pitch-yaw


class Condition(Config):
    """A condition on the run's state that triggers an event once it holds."""

    all_forces_above_n: float | None = None  # every measured force exceeds this
    hold_s: float = Field(0.0, ge=0)  # ... continuously for this long

    @model_validator(mode="after")
    def _one(self) -> Condition:
        if self.all_forces_above_n is None:
            raise ValueError("give a condition, e.g. all_forces_above_n: 0.8")
        return self


class EventBase(Config):
    """Common trigger fields of every event: exactly one of `t_s` or `when`."""

    t_s: float | None = Field(None, ge=0)  # fire at this simulation time
    when: Condition | None = None  # ... or once this condition holds

    @model_validator(mode="after")
    def _one_trigger(self) -> EventBase:
        if (self.t_s is None) == (self.when is None):
            raise ValueError("give exactly one trigger: 't_s' (a time) or 'when' (a condition)")
        return self


class RecordingConfig(Config):
    """What is written to the MCAP log and how often."""

    enabled: bool = True  # write a log at all
    flush_period_s: float = Field(0.25, gt=0, le=0.25)  # encode, write, flush this often (run time)
    chunk_size_kib: int = Field(128, ge=64, le=256)  # MCAP chunk size
    tf_rate_hz: float = Field(100.0, gt=0)  # rate of /tf (robot links and the object)
    compression: Literal["zstd", "lz4", "none"] = "zstd"  # chunk compression
    writer: Literal["process", "thread"] = "process"  # where encoding and I/O run: a separate
    # process (the loop never waits for it) or a thread of the loop's (no start-up cost)
    history_s: float = Field(4.0, gt=0)  # `coopgrasp run` keeps this much of the run in memory
    # (a ring the writer drains; the log holds the run), so memory does not grow with its length


class SafetyConfig(Config):
    """Safety limits (docs/safety.md); a robot's own `safety:` block replaces them for it."""

    max_force_n: float = Field(10.0, gt=0)  # a measured force above this: SAFE_STOP
    saturation_fraction: float = Field(0.95, gt=0, le=1)  # reading above this x sensor range: stop
    max_offset_m: float = Field(0.02, gt=0)  # |X_r| clamped here, the integral frozen (anti-windup)
    max_step_m: float = Field(0.002, gt=0)  # largest change of X_c in one tick: CLAMP
    workspace_min_m: Vec3 | None = None  # X_c is clamped into the box [min, max] (world, m)
    workspace_max_m: Vec3 | None = None  # ... (both or neither)
    joint_margin_rad: float = Field(0.01, ge=0)  # measured q this close to a URDF limit: stop
    max_joint_velocity_fraction: float = Field(1.0, gt=0)  # |dq| above this x URDF limit: stop
    negative_force_n: float = Field(0.05, ge=0)  # a reading below -this (a force sensor reads
    # no pull: beyond its noise bound, it is broken or miswired): SAFE_STOP
    stuck_offset_m: float = Field(0.002, gt=0)  # once the reading has changed, a reading that
    # stays the same while X_r moves more than this ...
    stuck_time_s: float = Field(0.1, gt=0)  # ... for at least this long: the sensor is stuck
    sensor_timeout_s: float = Field(0.05, gt=0)  # no fresh force sample: HOLD, then SAFE_STOP
    unreachable_timeout_s: float = Field(0.2, gt=0)  # IK unreachable: HOLD, then SAFE_STOP
    max_consecutive_overruns: int = Field(10, ge=1)  # wall-clock loops: late ticks in a row
    stop_ramp_s: float = Field(1.0, gt=0)  # SAFE_STOP releases the grip over this time ...
    stop_retreat_m: float = Field(0.01, ge=0)  # ... backing off this far along the approach

    @model_validator(mode="after")
    def _box(self) -> SafetyConfig:
        if (self.workspace_min_m is None) != (self.workspace_max_m is None):
            raise ValueError("give both workspace_min_m and workspace_max_m, or neither")
        if self.workspace_min_m is not None and any(
            lo >= hi for lo, hi in zip(self.workspace_min_m, self.workspace_max_m, strict=True)
        ):
            raise ValueError("workspace_min_m must be below workspace_max_m on every axis")
        return self


class TruthConfig(Config):
    """Checks on the true contact force, known only in simulation (never a substitute for the
    supervisor, which acts on measured data alone)."""

    enabled: bool = True  # check the truth at all (simulated backends only)
    grasp_lost_force_n: float = Field(0.05, gt=0)  # after a contact above twice this, a true
    # force below it ...
    grasp_lost_s: float = Field(0.2, gt=0)  # ... for this long is a `grasp.lost` event


class RobotEntryBase(Config):
    """One robot of an experiment (the pluggable fields are added by `experiment_model`)."""

    spec: RobotSpec | None = None  # robot.yaml (a path is included); None = a point end effector
    base: BasePose = BasePose()  # base pose in the world
    approach_axis: Direction  # world direction the finger pushes into the object
    start_position_m: Vec3 | None = None  # initial end-effector position (None = home / X_d(0))
    safety: SafetyConfig | None = None  # this robot's limits (None = the experiment's)


class ExperimentBase(Config):
    """An experiment (the pluggable fields are added by `experiment_model`)."""

    name: str = Field(pattern=NAME_PATTERN)  # experiment name, used in log file names
    description: str = ""  # free text
    duration_s: float = Field(gt=0, le=24 * 3600)  # simulated (or real) run time
    rate_hz: float = Field(1000.0, gt=0, le=100_000)  # control loop rate
    seed: int = Field(0, ge=0, lt=2**63)  # seed of every random generator in the run
    object: ObjectConfig  # the grasped object
    safety: SafetyConfig = SafetyConfig()  # limits
    truth: TruthConfig = TruthConfig()  # simulation only: true force above max_force_n fails
    # the run (`truth.force_limit`), a lost grasp is an event (`grasp.lost`)
    recording: RecordingConfig = RecordingConfig()  # log options
    expect: ExpectConfig = ExpectConfig()  # what a run must show to count (config/claims.py)
    uncertain: UncertainConfig = UncertainConfig()  # the ranges of what is unknown that the
    # claims and checks hold over (config/claims.py, docs/claims.md)

    @field_validator("robots", check_fields=False)
    @classmethod
    def _robot_names(cls, robots: dict[str, Any]) -> dict[str, Any]:
        import re

        for name in robots:
            if not re.match(NAME_PATTERN, name):
                raise ValueError(
                    f"robot name {name!r} must start with a letter and use only letters, "
                    "digits and '_' (it becomes a topic name)"
                )
        if not robots:
            raise ValueError("declare at least one robot")
        return robots

    @property
    def dt_s(self) -> float:
        """Control period in seconds."""
        return 1.0 / self.rate_hz

    @property
    def n_ticks(self) -> int:
        """Number of control ticks in the run."""
        return int(round(self.duration_s * self.rate_hz))


def tagged_union(classes: tuple[type, ...], kind: str) -> Any:
    """A `type:`-discriminated union of config classes (a plain class if only one)."""
    if not classes:
        raise ValueError(f"no {kind} types are registered")
    return Annotated[Union[classes], Field(discriminator="type")]  # noqa: UP007


class SumTrajectoryConfig(Config):
    """The sum of several trajectories, e.g. waypoints plus a sinusoid."""

    type: Literal["sum"]
    # the terms: any other registered trajectory types (the experiment model narrows this to
    # their union, so each term is validated and located like a trajectory of its own)
    terms: list[Any] = Field(min_length=1)


def _trajectory_union(classes: tuple[type, ...]) -> Any:
    """The registered trajectories; a composite one (`sum`) takes the union of the leaves."""
    leaf_classes = tuple(c for c in classes if not issubclass(c, SumTrajectoryConfig))
    leaves = tagged_union(leaf_classes, "trajectory")
    union = []
    for c in classes:
        if issubclass(c, SumTrajectoryConfig):
            c = create_model(
                c.__name__, __base__=c, __doc__=c.__doc__, terms=(list[leaves], Field(min_length=1))
            )
        union.append(c)
    return tagged_union(tuple(union), "trajectory")


#: the `type:` a robot entry gets when it omits the block (a point finger's pass-throughs)
DEFAULT_TYPES = {"sensor": "ideal", "motion": "ee_position"}


def _default(classes: tuple[type, ...], kind: str) -> Any:
    """The default of a robot's `sensor:` or `motion:` block: the type DEFAULT_TYPES names
    (required where that type is not registered)."""
    from coopgrasp.registry import type_tag

    cls = next((c for c in classes if type_tag(c) == DEFAULT_TYPES[kind]), None)
    return ... if cls is None else Field(default_factory=lambda: cls(type=DEFAULT_TYPES[kind]))


def experiment_model(registries: Registries) -> type[ExperimentBase]:
    """The Experiment model whose pluggable fields accept every registered type."""
    key = tuple((r.kind, r.config_classes()) for r in registries.all())
    return _experiment_model(key)


@cache
def _experiment_model(key: tuple[tuple[str, tuple[type, ...]], ...]) -> type[ExperimentBase]:
    # Keyed on the registered classes, so each distinct set of registries builds its model once.
    classes = dict(key)
    robot_entry = create_model(
        "RobotEntry",
        __base__=RobotEntryBase,
        __doc__="One robot of an experiment.",
        # the force sensor model; on hardware, what `coopgrasp emulate` simulates on the board
        # (the host reads the board's own calibrated force)
        sensor=(tagged_union(classes["sensor"], "sensor"), _default(classes["sensor"], "sensor")),
        controller=(tagged_union(classes["controller"], "controller"), ...),
        motion=(tagged_union(classes["motion"], "motion"), _default(classes["motion"], "motion")),
        trajectory=(_trajectory_union(classes["trajectory"]), ...),
        # how the hardware backend reaches this robot; simulators ignore it
        driver=(
            tagged_union(classes["driver"], "driver") | None if classes["driver"] else None,
            None,
        ),
    )
    return create_model(
        "Experiment",
        __base__=ExperimentBase,
        __doc__="A coopgrasp experiment file.",
        backend=(tagged_union(classes["backend"], "backend"), ...),
        robots=(dict[str, robot_entry], ...),
        events=(list[tagged_union(classes["event"], "event")], Field(default_factory=list)),
    )


# --- JSON Schema for editors ------------------------------------------------------------------

#: a block written `!include FILE.yaml`: an editor with the tag declared (`"!include scalar"`)
#: sees the file name as a string; the loader replaces it with the file's content
INCLUDE = {
    "type": "string",
    "pattern": r"\.ya?ml$",
    "description": "!include FILE.yaml (or, for spec:, a robot.yaml path): that file's content",
}


def field_comments(cls: type) -> dict[str, str]:
    """The one-line `# comment` after each field of a config class and its bases (the project's
    convention for saying what a field means), by field name."""
    import inspect
    import re

    found: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        try:
            source = inspect.getsource(klass)
        except (OSError, TypeError):  # built with create_model, or not from a file
            continue
        for m in re.finditer(r"^    (\w+): [^\n#]*?#\s*(.+)$", source, re.MULTILINE):
            found[m.group(1)] = m.group(2).strip()
    return found


def _is_block(schema: dict[str, Any]) -> bool:
    """Whether a property's schema is a mapping or a list (what an !include can stand for)."""
    if "$ref" in schema or schema.get("type") in ("object", "array"):
        return True
    options = [s for s in schema.get("anyOf", schema.get("oneOf", [])) if s.get("type") != "null"]
    return bool(options) and all(_is_block(s) for s in options)


def _allow_include(schema: dict[str, Any]) -> dict[str, Any]:
    """`schema`, or an include file name in its place; titles and defaults stay outside."""
    outer = {k: schema[k] for k in ("title", "description", "default") if k in schema}
    inner = {k: v for k, v in schema.items() if k not in outer}
    return {**outer, "anyOf": [inner, INCLUDE]}


def _walk(schema: Any) -> None:
    """Let every block (property value, list item, mapping value) be an !include."""
    if isinstance(schema, list):
        for s in schema:
            _walk(s)
        return
    if not isinstance(schema, dict):
        return
    for key in ("properties",):
        for name, prop in schema.get(key, {}).items():
            _walk(prop)
            if _is_block(prop):
                schema[key][name] = _allow_include(prop)
    for key in ("items", "additionalProperties"):
        sub = schema.get(key)
        if isinstance(sub, dict):
            _walk(sub)
            if _is_block(sub):
                schema[key] = _allow_include(sub)
    for key in ("anyOf", "oneOf", "allOf", "prefixItems"):
        if key in schema:
            _walk(schema[key])
    if "prefixItems" in schema:  # a tuple, in draft 7's words (what editors support)
        schema["items"] = schema.pop("prefixItems")
        schema["additionalItems"] = False
    for sub in schema.get("$defs", {}).values():
        _walk(sub)


def editor_schema(model: type, title: str) -> dict[str, Any]:
    """The JSON Schema (draft 7: what yaml-language-server supports) of a config file for
    editors: the model as validated, each field described by its comment, plus what the loader
    resolves before validation: any mapping or list may be `!include FILE.yaml`, and so `spec:`
    a robot.yaml."""
    from pydantic.json_schema import GenerateJsonSchema

    class _WithComments(GenerateJsonSchema):
        def model_schema(self, schema: Any) -> Any:
            out = super().model_schema(schema)
            comments = field_comments(schema["cls"])
            for name, prop in out.get("properties", {}).items():
                if name in comments and "description" not in prop:
                    prop["description"] = comments[name]
            return out

    doc = model.model_json_schema(schema_generator=_WithComments)
    _walk(doc)
    return {"$schema": "http://json-schema.org/draft-07/schema#", **doc, "title": title}
