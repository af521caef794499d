"""Robot spec (robot.yaml) + URDF -> a checked Pinocchio model.

Every name robot.yaml uses (end-effector frame, actuated joints, loop-closure frames, home and
working-mode joints) is checked against the URDF; a wrong one is a located config error that
lists what the URDF has instead.
"""

from __future__ import annotations

import copy
import difflib
import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from coopgrasp.config.errors import ConfigError, Location, Problem
from coopgrasp.config.schema import RobotSpec, ToolSpec
from coopgrasp.config.yamldoc import installed_package_dirs
from coopgrasp.core.errors import BuildError

Path_ = tuple[str | int, ...]
_AXES = {"x": 0, "y": 1, "z": 2}
_PACKAGE_URI = re.compile(r"package://([^/\"']+)/([^\"'<>]*)")
#: the position bound given to a continuous joint (rad): none in practice
UNBOUNDED_RAD = 1e6


def _suggest(name: str, options: list[str]) -> str:
    close = difflib.get_close_matches(name, options, n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    return f"{hint}; it has: {', '.join(options)}"


def ros_package_dirs() -> list[Path]:
    """Package roots from the environment: $ROS_PACKAGE_PATH, then the description packages
    installed in this Python environment (their share/ folders, e.g. example-robot-data's)."""
    return installed_package_dirs()


def search_dirs(package_dirs: list[Path], urdf_dir: Path | None = None) -> list[Path]:
    """Every root a package:// URI is searched in, in order: robot.yaml's package_dirs, the
    URDF's own folder (and its parent), $ROS_PACKAGE_PATH, installed description packages."""
    dirs = list(package_dirs)
    if urdf_dir is not None:
        dirs += [urdf_dir, urdf_dir.parent]
    out: list[Path] = []
    for d in [*dirs, *ros_package_dirs()]:
        if d not in out:
            out.append(d)
    return out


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


def not_found(uri: str, dirs: list[Path]) -> str:
    """The message for a package:// URI found in none of `dirs`."""
    searched = "\n  ".join(str(d) for d in dirs) or "(none)"
    return (
        f"{uri} is in none of the package roots searched:\n  {searched}\n"
        "fix: add the folder holding the package to package_dirs (robot.yaml), to "
        "$ROS_PACKAGE_PATH, or install the description package"
    )


def resolve_urdf_path(spec: RobotSpec, path: Path_ = ()) -> Path:
    """The URDF (or xacro) file robot.yaml names: a path, or a package:// URI."""
    ref = spec.urdf
    if isinstance(ref, str) and ref.startswith("package://"):
        m = _PACKAGE_URI.fullmatch(ref)
        dirs = search_dirs([Path(p) for p in spec.package_dirs])
        found = resolve_package_uri(m.group(2), m.group(1), dirs) if m else None
        if found is None:
            raise BuildError((*path, "urdf"), not_found(ref, dirs))
        return found
    urdf = Path(ref)
    if not urdf.is_file():
        near = sorted(p.name for p in urdf.parent.glob("*.urdf")) if urdf.parent.is_dir() else []
        where = f"; URDF files there: {', '.join(near)}" if near else ""
        raise BuildError((*path, "urdf"), f"URDF file not found: {urdf}{where}")
    return urdf


def xacro_roots(urdf: Path, package_dirs: list[Path]) -> list[Path]:
    """The folders a .xacro may read files below (its includes, load_yaml): its own folder and
    that folder's parent (the robot's package), robot.yaml's package_dirs, and the roots of
    installed description packages ($ROS_PACKAGE_PATH, share/ folders)."""
    return [urdf.parent, urdf.parent.parent, *package_dirs, *ros_package_dirs()]


def expand_xacro(
    urdf: Path, args: dict[str, str], path: Path_ = (), package_dirs: list[Path] | None = None
) -> str:
    """A .xacro description expanded to URDF text, without Python: xacro's macros and
    properties, but `${...}` by a restricted evaluator, no `$(env)`/`$(optenv)`, and files
    only below `xacro_roots` (coopgrasp.robots.xacro_sandbox); a refusal is a BuildError at
    the spec's `urdf` key naming the construct."""
    try:
        import xacro  # noqa: F401
    except ImportError:
        raise BuildError(
            (*path, "urdf"), f"{urdf.name} is a xacro file: install the 'xacro' package"
        ) from None
    from coopgrasp.robots.xacro_sandbox import expand

    dirs = list(package_dirs or [])
    try:
        return expand(urdf, args, xacro_roots(urdf, dirs), search_dirs(dirs, urdf.parent))
    except Exception as exc:  # xacro raises its own XacroException and plain errors
        raise BuildError((*path, "urdf"), f"cannot expand {urdf}: {exc}") from None


def resolved_urdf_text(
    text: str, urdf_path: Path, package_dirs: list[Path], path: Path_ = ()
) -> str:
    """URDF text with `package://` and relative mesh paths made absolute (for pybullet, Rerun);
    a mesh found nowhere is a located error naming the URI and every directory searched."""
    dirs = search_dirs(package_dirs, urdf_path.parent)

    def package(match: re.Match[str]) -> str:
        found = resolve_package_uri(match.group(2), match.group(1), dirs)
        if found is None:
            raise BuildError((*path, "package_dirs"), not_found(match.group(0), dirs))
        return str(found)

    text = _PACKAGE_URI.sub(package, text)

    def relative(match: re.Match[str]) -> str:
        name = match.group(2)
        if name.startswith("file://"):
            name = name[len("file://") :]
        elif "://" in name:
            return match.group(0)
        full = (urdf_path.parent / name).resolve()
        if not full.is_file():
            raise BuildError((*path, "urdf"), f"mesh file not found: {name} (looked at {full})")
        return f'{match.group(1)}"{full}"'

    return re.sub(r'(<mesh[^>]*filename=)"([^"]+)"', relative, text)


def _urdf_element(text: str, path: Path_) -> ET.Element:
    try:
        return ET.fromstring(text)
    except ET.ParseError as exc:
        raise BuildError((*path, "urdf"), f"the URDF is not valid XML: {exc}") from None


def with_tool(text: str, root: ET.Element, tool: ToolSpec, path: Path_) -> str:
    """The URDF text with the tool: a link holding a collision sphere, fixed to its parent."""
    links = [link.get("name") for link in root.findall("link")]
    if tool.parent_link not in links:
        raise BuildError(
            (*path, "tool", "parent_link"),
            f"link '{tool.parent_link}' is not in the URDF{_suggest(tool.parent_link, links)}",
        )
    taken = links + [j.get("name") for j in root.findall("joint")]
    if tool.name in taken or f"{tool.name}_joint" in taken:
        raise BuildError((*path, "tool", "name"), f"the URDF already has '{tool.name}': rename it")
    r, m = tool.radius_m, tool.mass_kg
    inertia = 0.4 * m * r * r
    xyz = " ".join(repr(float(v)) for v in tool.xyz_m)
    rpy = " ".join(repr(float(v)) for v in tool.rpy_rad)
    snippet = (
        f'\n  <link name="{tool.name}">\n'
        f'    <inertial><origin xyz="0 0 0"/><mass value="{m!r}"/>'
        f'<inertia ixx="{inertia!r}" iyy="{inertia!r}" izz="{inertia!r}" ixy="0" ixz="0" '
        'iyz="0"/></inertial>\n'
        f'    <visual><geometry><sphere radius="{r!r}"/></geometry></visual>\n'
        f'    <collision><geometry><sphere radius="{r!r}"/></geometry></collision>\n'
        "  </link>\n"
        f'  <joint name="{tool.name}_joint" type="fixed">\n'
        f'    <parent link="{tool.parent_link}"/><child link="{tool.name}"/>\n'
        f'    <origin xyz="{xyz}" rpy="{rpy}"/>\n'
        "  </joint>\n"
    )
    end = text.rindex("</robot>")
    return text[:end] + snippet + text[end:]


def pinocchio_text(root: ET.Element) -> str:
    """The URDF as Pinocchio should read it: continuous joints as unbounded revolute ones (one
    coordinate, an angle, instead of Pinocchio's cos/sin pair), fixed joints named like a link
    renamed."""
    root = copy.deepcopy(root)
    links = {link.get("name") for link in root.findall("link")}
    for j in root.findall("joint"):
        if j.get("type") == "fixed" and j.get("name") in links:
            # a fixed joint named like a link: two frames of one name, which Pinocchio's
            # reduced model refuses; the joint's frame is the one renamed
            j.set("name", f"{j.get('name')}__joint")
        if j.get("type") == "continuous":
            j.set("type", "revolute")
            limit = j.find("limit")
            if limit is None:
                limit = ET.SubElement(j, "limit", {"effort": "0", "velocity": "0"})
            limit.set("lower", repr(-UNBOUNDED_RAD))
            limit.set("upper", repr(UNBOUNDED_RAD))
    return ET.tostring(root, encoding="unicode")


_MOVING_JOINTS = ("revolute", "continuous", "prismatic")


def _floats(text: str | None, n: int) -> list[float] | None:
    """`n` whitespace-separated numbers, or None if `text` is not that."""
    try:
        values = [float(v) for v in (text or "").split()]
    except ValueError:
        return None
    return values if len(values) == n else None


def check_urdf(text: str, urdf: Path, path: Path_) -> list[str]:
    """Refuse URDF text the solvers would misread, located at its line and column in the URDF.

    No DOCTYPE or entity declarations (entity expansion is a denial of service and no URDF
    needs one); every moving joint has a non-zero, finite axis and finite limits with
    lower <= upper; masses are finite and non-negative; inertias finite with a positive
    semi-definite tensor (kg*m^2); origins finite. Raises ConfigError naming the link or joint
    and the value. Returns warnings (`file:line: warning: ...`) for inertias whose principal
    moments break the triangle inequality A + B >= C."""
    import xml.parsers.expat

    problems: list[Problem] = []
    warnings: list[str] = []  # physically impossible but readable: reported, not refused
    parser = xml.parsers.expat.ParserCreate()
    joint: list[tuple[str, str]] = []  # (name, type) of the joint being read
    link: list[str] = []  # name of the link being read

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
        if tag == "link":
            link.append(attrs.get("name", "?"))
        if tag == "origin":
            _check_origin(attrs)
        if tag == "inertia" and not joint:
            _check_inertia(attrs)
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
        if tag == "link" and link:
            link.pop()

    def owner() -> str:
        if joint:
            return f"joint '{joint[-1][0]}'"
        return f"link '{link[-1]}'" if link else "the robot"

    def _check_origin(attrs: dict[str, str]) -> None:
        for key in ("xyz", "rpy"):
            if key in attrs:
                v = _floats(attrs[key], 3)
                if v is None or not all(map(math.isfinite, v)):
                    refuse(f"{owner()}: origin {key}={attrs[key]!r} is not three finite numbers")

    def _check_inertia(attrs: dict[str, str]) -> None:
        values = {}
        for key in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz"):
            v = _floats(attrs.get(key, "0"), 1)
            if v is None or not math.isfinite(v[0]):
                refuse(f"{owner()}: inertia {key}={attrs.get(key)!r} is not a finite number")
                return
            values[key] = v[0]
        for key in ("ixx", "iyy", "izz"):
            if values[key] < 0:
                refuse(f"{owner()}: inertia {key}={attrs[key]!r} is negative")
                return
        ixx, iyy, izz = values["ixx"], values["iyy"], values["izz"]
        ixy, ixz, iyz = values["ixy"], values["ixz"], values["iyz"]
        moments = np.linalg.eigvalsh(np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
        tol = 1e-9 * max(float(np.max(np.abs(moments))), 1e-30)
        if moments[0] < -tol:
            refuse(
                f"{owner()}: inertia is not positive semi-definite (principal moments "
                f"{', '.join(f'{m:.4g}' for m in moments)} kg*m^2)"
            )
            return
        a, b, c = moments
        if a + b < c - tol:  # c the largest: the other triangle inequalities then hold
            warnings.append(
                f"{urdf}:{parser.CurrentLineNumber}: warning: {owner()}: principal moments "
                f"{a:.4g} + {b:.4g} < {c:.4g} kg*m^2 break the triangle inequality (no rigid "
                "body has this inertia; simulators may reject or alter it)"
            )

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
    return warnings


class _StopURDF(Exception):
    """Stop reading a URDF at a declaration that is refused."""


@dataclass(frozen=True)
class Closure:
    """One loop closure in Pinocchio terms."""

    frame_a: int  # frame id on one branch
    frame_b: int  # frame id on the other branch
    axes: tuple[int, ...]  # position components (0=x, 1=y, 2=z) that must coincide


@dataclass(frozen=True)
class Mimic:
    """A mimic joint: q_follower = multiplier * q_master + offset (URDF <mimic>)."""

    follower: str  # the mimic joint's name
    master: str  # the joint it follows
    master_q: int  # index into q of the master
    multiplier: float
    offset: float  # rad or m


@dataclass
class RobotModel:
    """A checked Pinocchio model of one robot spec (tree of the URDF, closures from robot.yaml).

    Mimic joints are Pinocchio mimic joints (no coordinate of their own: they follow their
    master); locked joints are gone (Pinocchio's reduced model, fixed at their value)."""

    spec: RobotSpec
    urdf_path: Path
    urdf_text: str  # with package:// and relative mesh paths resolved, the tool added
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
    mimics: list[Mimic] = field(default_factory=list)  # followers of another joint
    locked: dict[str, float] = field(default_factory=dict)  # joints held fixed (rad or m)
    urdf_lower: np.ndarray | None = None  # the URDF's own q limits (no margin)
    urdf_upper: np.ndarray | None = None
    warnings: list[str] = field(default_factory=list)  # the URDF's oddities (check_urdf)

    @property
    def joint_names(self) -> list[str]:
        """Names of the joints that own a coordinate of q, in q order (no mimic followers)."""
        m = self.model
        owners = [
            (m.joints[j].idx_q, m.names[j])
            for j in range(1, m.njoints)
            if m.joints[j].nq == 1 and m.names[j] not in self._followers
        ]
        return [n for _, n in sorted(owners)]

    @property
    def actuated_names(self) -> list[str]:
        """Names of the actuated joints, in command order."""
        names = self.joint_names
        return [names[i] for i in self.actuated]

    @property
    def _followers(self) -> set[str]:
        return {mm.follower for mm in self.mimics}

    @property
    def n_actuated(self) -> int:
        """Number of actuated joints."""
        return len(self.actuated)


def _mimics(root: ET.Element) -> list[tuple[str, str, float, float]]:
    """(follower, master, multiplier, offset) of every <mimic> of the URDF's joints."""
    out = []
    for j in root.findall("joint"):
        m = j.find("mimic")
        if m is not None:
            out.append(
                (
                    j.get("name"),
                    m.get("joint"),
                    float(m.get("multiplier", 1.0)),
                    float(m.get("offset", 0.0)),
                )
            )
    return out


def load_robot_model(spec: RobotSpec, path: Path_ = ()) -> RobotModel:
    """Build the Pinocchio model of a robot spec; `path` locates the spec in the YAML."""
    import pinocchio as pin

    urdf = resolve_urdf_path(spec, path)
    if urdf.suffix == ".xacro":
        text = expand_xacro(urdf, spec.xacro_args, path, [Path(p) for p in spec.package_dirs])
    else:
        try:
            text = urdf.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise BuildError((*path, "urdf"), f"cannot read URDF {urdf}: {exc}") from None
    urdf_warnings = check_urdf(text, urdf, (*path, "urdf"))
    root = _urdf_element(text, path)
    if spec.tool is not None:
        text = with_tool(text, root, spec.tool, path)
        root = _urdf_element(text, path)
    try:
        full = pin.buildModelFromXML(pinocchio_text(root), mimic=True)
    except Exception as exc:  # pinocchio raises plain exceptions for malformed URDF
        raise BuildError((*path, "urdf"), f"cannot parse URDF {urdf}: {exc}") from None
    for jid in range(1, full.njoints):
        jm = full.joints[jid]
        if jm.shortname() != "JointModelMimic" and (jm.nq != 1 or jm.nv != 1):
            raise BuildError(
                (*path, "urdf"),
                f"joint '{full.names[jid]}' has {jm.nq} coordinates; only 1-DOF joints "
                "(revolute, continuous, prismatic) are supported",
            )
    all_names = list(full.names)[1:]
    mimic_rows = _mimics(root)
    followers = {f for f, *_ in mimic_rows}
    # locked joints: Pinocchio's reduced model, each fixed at its value
    q_ref = pin.neutral(full)
    lock_ids = []
    for name, value in spec.locked_joints.items():
        where = (*path, "locked_joints", name)
        if name not in all_names or name in followers:
            options = [n for n in all_names if n not in followers]
            raise BuildError(
                where, f"joint '{name}' is not in {urdf.name}{_suggest(name, options)}"
            )
        jid = full.getJointId(name)
        iq = full.joints[jid].idx_q
        lo, hi = full.lowerPositionLimit[iq], full.upperPositionLimit[iq]
        if not lo <= value <= hi:
            raise BuildError(where, f"{value} is outside the joint's limits [{lo:.4g}, {hi:.4g}]")
        if any(m == name for _, m, _, _ in mimic_rows):
            raise BuildError(where, f"joint '{name}' drives mimic joints: it cannot be locked")
        q_ref[iq] = value
        lock_ids.append(jid)
    model = pin.buildReducedModel(full, lock_ids, q_ref) if lock_ids else full
    names = [n for n in list(model.names)[1:] if n not in followers]
    frames = [f.name for f in model.frames]

    def frame(name: str, where: Path_) -> int:
        if not model.existFrame(name):
            raise BuildError(where, f"frame '{name}' is not in {urdf.name}{_suggest(name, frames)}")
        return model.getFrameId(name)

    def joint_q(name: str, where: Path_) -> int:
        if name in spec.locked_joints:
            raise BuildError(where, f"joint '{name}' is locked (locked_joints): it cannot move")
        if name in followers:
            master = next(m for f, m, _, _ in mimic_rows if f == name)
            raise BuildError(
                where, f"joint '{name}' is a mimic joint: it follows '{master}', give that one"
            )
        if name not in names:
            raise BuildError(where, f"joint '{name}' is not in {urdf.name}{_suggest(name, names)}")
        return model.joints[model.getJointId(name)].idx_q

    mimics = []
    for follower, master, mult, off in mimic_rows:
        if follower in model.names and master in model.names:
            mimics.append(
                Mimic(follower, master, model.joints[model.getJointId(master)].idx_q, mult, off)
            )
    ee = frame(spec.ee_frame, (*path, "ee_frame"))
    actuated_names = list(spec.actuated_joints) or sorted(
        names, key=lambda n: model.joints[model.getJointId(n)].idx_q
    )
    actuated = np.array(
        [joint_q(n, (*path, "actuated_joints", i)) for i, n in enumerate(spec.actuated_joints)]
        if spec.actuated_joints
        else [model.joints[model.getJointId(n)].idx_q for n in actuated_names],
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
    q_names = {model.joints[model.getJointId(n)].idx_q: n for n in names}
    if not closures and len(passive):
        raise BuildError(
            (*path, "actuated_joints"),
            f"joints {[q_names[i] for i in passive]} are not actuated and no loop closure "
            "determines them: list them in actuated_joints, lock them (locked_joints), or "
            "declare loop_closures",
        )
    if closures and n_constraints < len(passive):
        raise BuildError(
            (*path, "loop_closures"),
            f"{len(passive)} passive joints but only {n_constraints} closure equations",
        )
    margin = spec.limits.joint_margin_rad
    urdf_lower = np.asarray(model.lowerPositionLimit, float).copy()
    urdf_upper = np.asarray(model.upperPositionLimit, float).copy()
    lower = urdf_lower + margin
    upper = urdf_upper - margin
    home = np.clip(np.zeros(model.nq), lower, upper)
    seed = home.copy()
    for table, key, target in (
        (spec.home, "home", home),
        (spec.working_mode, "working_mode", seed),
    ):
        for name, value in table.items():
            iq = joint_q(name, (*path, key, name))
            if key == "home" and not lower[iq] <= value <= upper[iq]:
                raise BuildError(
                    (*path, key, name),
                    f"home {value:.4g} is outside joint '{name}''s limits "
                    f"[{lower[iq]:.4g}, {upper[iq]:.4g}] (the URDF's, less "
                    f"joint_margin_rad {margin:g}): give a value inside",
                )
            target[iq] = value
    for name, value in spec.home.items():  # the seed keeps home's actuated angles unless given
        if name not in spec.working_mode:
            seed[joint_q(name, (*path, "home", name))] = value
    return RobotModel(
        spec=spec,
        urdf_path=urdf,
        urdf_text=resolved_urdf_text(text, urdf, [Path(p) for p in spec.package_dirs], path),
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
        mimics=mimics,
        locked=dict(spec.locked_joints),
        urdf_lower=urdf_lower,
        urdf_upper=urdf_upper,
        warnings=urdf_warnings,
    )
