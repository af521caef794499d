"""Robot spec (robot.yaml) + URDF -> a checked Pinocchio model.

Every name robot.yaml uses (end-effector frame, actuated joints, loop-closure frames, home and
working-mode joints) is checked against the URDF; a wrong one is a located config error that
lists what the URDF has instead.
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coopgrasp.config.errors import ConfigError, Location, Problem
from coopgrasp.config.schema import RobotSpec
from coopgrasp.core.errors import BuildError

Path_ = tuple[str | int, ...]
_AXES = {"x": 0, "y": 1, "z": 2}
_PACKAGE_URI = re.compile(r"package://([^/\"']+)/([^\"']*)")


def _suggest(name: str, options: list[str]) -> str:
    close = difflib.get_close_matches(name, options, n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    return f"{hint}; it has: {', '.join(options)}"


def resolve_package_uri(uri_path: str, package: str, package_dirs: list[Path]) -> Path | None:
    """The file a `package://<package>/<uri_path>` names, searched in `package_dirs`."""
    for root in package_dirs:
        # a search root holds packages (root/<package>/...), or is the package itself
        candidates = [root / package / uri_path] + (
            [root / uri_path] if root.name == package else []
        )
        for candidate in candidates:
            if candidate.is_file():
                return candidate.resolve()
    return None


def resolved_urdf_text(text: str, urdf_path: Path, package_dirs: list[Path]) -> str:
    """URDF text with `package://` and relative mesh paths made absolute (for pybullet, Rerun)."""
    dirs = [*package_dirs, urdf_path.parent]

    def package(match: re.Match[str]) -> str:
        found = resolve_package_uri(match.group(2), match.group(1), dirs)
        return str(found) if found is not None else match.group(0)

    text = _PACKAGE_URI.sub(package, text)

    def relative(match: re.Match[str]) -> str:
        name = match.group(2)
        if name.startswith(("/", "package://", "file://")) or "://" in name:
            return match.group(0)
        return f'{match.group(1)}"{(urdf_path.parent / name).resolve()}"'

    return re.sub(r'(<mesh[^>]*filename=)"([^"]+)"', relative, text)


_MOVING_JOINTS = ("revolute", "continuous", "prismatic")


def _floats(text: str | None, n: int) -> list[float] | None:
    """`n` whitespace-separated numbers, or None if `text` is not that."""
    try:
        values = [float(v) for v in (text or "").split()]
    except ValueError:
        return None
    return values if len(values) == n else None


def check_urdf(text: str, urdf: Path, path: Path_) -> None:
    """Refuse URDF text the solvers would misread, located at its line and column in the URDF.

    No DOCTYPE or entity declarations (entity expansion is a denial of service and no URDF
    needs one); every moving joint has a non-zero, finite axis and finite limits with
    lower <= upper; masses are finite and non-negative. Raises ConfigError."""
    import xml.parsers.expat

    problems: list[Problem] = []
    parser = xml.parsers.expat.ParserCreate()
    joint: list[tuple[str, str]] = []  # (name, type) of the joint being read

    def here() -> Location:
        return Location(str(urdf), parser.CurrentLineNumber, parser.CurrentColumnNumber + 1)

    def refuse(message: str) -> None:
        problems.append(Problem(here(), path, message))

    def doctype(*_: object) -> None:
        refuse("the URDF declares a DOCTYPE; entity declarations are not read (remove it)")
        raise _StopURDF

    def entity(*_: object) -> None:
        refuse("the URDF declares an entity; entities are not expanded (remove it)")
        raise _StopURDF

    def start(tag: str, attrs: dict[str, str]) -> None:
        if tag == "joint":
            joint.append((attrs.get("name", "?"), attrs.get("type", "")))
            return
        if not joint or joint[-1][1] not in _MOVING_JOINTS:
            if tag == "mass":
                mass = _floats(attrs.get("value"), 1)
                if mass is None or not math.isfinite(mass[0]) or mass[0] < 0:
                    refuse(f"mass value {attrs.get('value')!r} is not a finite mass >= 0")
            return
        name, kind = joint[-1]
        if tag == "axis":
            xyz = _floats(attrs.get("xyz", "1 0 0"), 3)
            if xyz is None or not all(map(math.isfinite, xyz)):
                refuse(f"joint '{name}': axis xyz={attrs.get('xyz')!r} is not three numbers")
            elif math.hypot(*xyz) < 1e-9:
                refuse(f"joint '{name}': axis xyz={attrs.get('xyz')!r} is zero; give a direction")
        elif tag == "limit":
            values = {}
            for key in ("lower", "upper", "effort", "velocity"):
                if key in attrs:
                    v = _floats(attrs[key], 1)
                    if v is None or not math.isfinite(v[0]):
                        refuse(f"joint '{name}': limit {key}={attrs[key]!r} is not a finite number")
                        return
                    values[key] = v[0]
            lo, hi = values.get("lower", 0.0), values.get("upper", 0.0)
            if kind != "continuous" and lo > hi:
                refuse(f"joint '{name}': limit lower={lo:g} is above upper={hi:g}; swap them")

    def end(tag: str) -> None:
        if tag == "joint" and joint:
            joint.pop()

    parser.StartDoctypeDeclHandler = doctype
    parser.EntityDeclHandler = entity
    parser.StartElementHandler = start
    parser.EndElementHandler = end
    try:
        parser.Parse(text, True)
    except _StopURDF:
        pass
    except xml.parsers.expat.ExpatError as exc:
        loc = Location(str(urdf), exc.lineno, exc.offset + 1)
        problems.append(Problem(loc, path, f"URDF is not well-formed XML: {exc}"))
    if problems:
        raise ConfigError(problems)


class _StopURDF(Exception):
    """Stop reading a URDF at a declaration that is refused."""


@dataclass(frozen=True)
class Closure:
    """One loop closure in Pinocchio terms."""

    frame_a: int  # frame id on one branch
    frame_b: int  # frame id on the other branch
    axes: tuple[int, ...]  # position components (0=x, 1=y, 2=z) that must coincide


@dataclass
class RobotModel:
    """A checked Pinocchio model of one robot spec (tree of the URDF, closures from robot.yaml)."""

    spec: RobotSpec
    urdf_path: Path
    urdf_text: str  # with package:// and relative mesh paths resolved
    model: object  # pinocchio.Model
    ee_frame: int
    actuated: np.ndarray  # indices into q of the actuated joints, in spec order
    passive: np.ndarray  # indices into q of every other joint
    closures: list[Closure]
    lower: np.ndarray  # q lower limits (rad or m), margin applied
    upper: np.ndarray  # q upper limits
    effort: np.ndarray  # effort limits per q index (N*m or N)
    velocity: np.ndarray  # velocity limits per q index
    home: np.ndarray  # full home configuration
    seed: np.ndarray  # full configuration of the working mode (IK / closure seed)

    @property
    def joint_names(self) -> list[str]:
        """Names of the model's joints, in q order."""
        return list(self.model.names)[1:]

    @property
    def n_actuated(self) -> int:
        """Number of actuated joints."""
        return len(self.actuated)


def load_robot_model(spec: RobotSpec, path: Path_ = ()) -> RobotModel:
    """Build the Pinocchio model of a robot spec; `path` locates the spec in the YAML."""
    import pinocchio as pin

    urdf = Path(spec.urdf)
    if not urdf.is_file():
        near = sorted(p.name for p in urdf.parent.glob("*.urdf")) if urdf.parent.is_dir() else []
        where = f"; URDF files there: {', '.join(near)}" if near else ""
        raise BuildError((*path, "urdf"), f"URDF file not found: {urdf}{where}")
    try:
        text = urdf.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise BuildError((*path, "urdf"), f"cannot read URDF {urdf}: {exc}") from None
    check_urdf(text, urdf, (*path, "urdf"))
    try:
        model = pin.buildModelFromXML(text)
    except Exception as exc:  # pinocchio raises plain exceptions for malformed URDF
        raise BuildError((*path, "urdf"), f"cannot parse URDF {urdf}: {exc}") from None
    names = list(model.names)[1:]
    for jid in range(1, model.njoints):
        if model.joints[jid].nq != 1 or model.joints[jid].nv != 1:
            raise BuildError(
                (*path, "urdf"),
                f"joint '{model.names[jid]}' has {model.joints[jid].nq} coordinates; only "
                "1-DOF joints (revolute with limits, prismatic) are supported",
            )
    frames = [f.name for f in model.frames]

    def frame(name: str, where: Path_) -> int:
        if not model.existFrame(name):
            raise BuildError(where, f"frame '{name}' is not in {urdf.name}{_suggest(name, frames)}")
        return model.getFrameId(name)

    def joint_q(name: str, where: Path_) -> int:
        if name not in names:
            raise BuildError(where, f"joint '{name}' is not in {urdf.name}{_suggest(name, names)}")
        return model.joints[model.getJointId(name)].idx_q

    ee = frame(spec.ee_frame, (*path, "ee_frame"))
    actuated = np.array(
        [joint_q(n, (*path, "actuated_joints", i)) for i, n in enumerate(spec.actuated_joints)],
        dtype=int,
    )
    if len(set(actuated.tolist())) != len(actuated):
        raise BuildError((*path, "actuated_joints"), "a joint is listed twice")
    passive = np.array([i for i in range(model.nq) if i not in set(actuated.tolist())], dtype=int)
    closures = [
        Closure(
            frame(c.frame_a, (*path, "loop_closures", i, "frame_a")),
            frame(c.frame_b, (*path, "loop_closures", i, "frame_b")),
            tuple(_AXES[a] for a in c.axes),
        )
        for i, c in enumerate(spec.loop_closures)
    ]
    n_constraints = sum(len(c.axes) for c in closures)
    if not closures and len(passive):
        raise BuildError(
            (*path, "actuated_joints"),
            f"joints {[names[i] for i in passive]} are not actuated and no loop closure "
            "determines them: list them in actuated_joints or declare loop_closures",
        )
    if closures and n_constraints < len(passive):
        raise BuildError(
            (*path, "loop_closures"),
            f"{len(passive)} passive joints but only {n_constraints} closure equations",
        )
    margin = spec.limits.joint_margin_rad
    lower = np.asarray(model.lowerPositionLimit, float) + margin
    upper = np.asarray(model.upperPositionLimit, float) - margin
    home = np.clip(np.zeros(model.nq), lower, upper)
    seed = home.copy()
    for table, key, target in (
        (spec.home, "home", home),
        (spec.working_mode, "working_mode", seed),
    ):
        for name, value in table.items():
            target[joint_q(name, (*path, key, name))] = value
    for name, value in spec.home.items():  # the seed keeps home's actuated angles unless given
        if name not in spec.working_mode:
            seed[joint_q(name, (*path, "home", name))] = value
    return RobotModel(
        spec=spec,
        urdf_path=urdf,
        urdf_text=resolved_urdf_text(text, urdf, [Path(p) for p in spec.package_dirs]),
        model=model,
        ee_frame=ee,
        actuated=actuated,
        passive=passive,
        closures=closures,
        lower=lower,
        upper=upper,
        effort=np.asarray(model.effortLimit, float).copy(),
        velocity=np.asarray(model.velocityLimit, float).copy(),
        home=home,
        seed=seed,
    )
