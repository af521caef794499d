"""Writes the URDFs of two robots like the paper's (run once; the URDFs are committed).

The paper (section 5.1) gives the robots' kinds — a 3-DOF planar serial arm and a five-bar
closed-chain parallel robot with its waist locked — and the 9.525 mm thickness of their
aluminium bar (6063-T5), nothing else of their geometry. Every other number here is this
file's own assumption, chosen so both fingertips reach a block between them: the link lengths
(0.15/0.12/0.07 m; 0.10 m base spacing, 0.10 and 0.14 m links), the bar width, the masses,
the fingertip's radius. Both move in their base's x-y plane (revolute joints about z); the
experiments put that plane horizontal, so gravity does not load the joints (the paper does
not say how its plane faces gravity). Each carries a FlexiForce A201
sensor behind a soft silicone fingertip, a sphere centred on the `fingertip` frame (robot.yaml
gives its radius, so the contact point is the centre plus the radius along the approach).

    python robots/generate_robots.py
"""

from __future__ import annotations

from pathlib import Path

HERE = Path(__file__).resolve().parent
RHO = 2700.0  # aluminium, kg/m^3
THICK = 0.009525  # bar thickness (m)
WIDTH = 0.02  # bar width (m)
TIP_R = 0.008  # silicone fingertip radius (m)
TIP_MASS = 0.01  # fingertip + sensor + cover (kg)


def box_inertia(m: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    return (m * (y * y + z * z) / 12, m * (x * x + z * z) / 12, m * (x * x + y * y) / 12)


TRIM = 0.025  # collision boxes stop this short of a bar's far end, so only the fingertip touches


def link(
    name: str,
    mass: str,
    inertia: tuple[float, float, float],
    inertial_origin: str,
    visual: tuple[str, str, str] | None,
    collision: tuple[str, str] | None,
) -> str:
    """A <link>: mass and diagonal inertia at an origin, optional (origin, geometry, material)
    visual and (origin, geometry) collision; origins are xyz strings, '' for none."""

    def origin(xyz: str) -> str:
        return f'\n      <origin xyz="{xyz}"/>' if xyz else ""

    ixx, iyy, izz = inertia
    out = f"""
  <link name="{name}">
    <inertial>{origin(inertial_origin)}
      <mass value="{mass}"/>
      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>
    </inertial>"""
    if visual is not None:
        out += f"""
    <visual>{origin(visual[0])}
      <geometry>{visual[1]}</geometry>
      <material name="{visual[2]}"/>
    </visual>"""
    if collision is not None:
        out += f"""
    <collision>{origin(collision[0])}
      <geometry>{collision[1]}</geometry>
    </collision>"""
    return out + "\n  </link>"


def bar_link(name: str, length: float, z: float = 0.0, color: str = "grey") -> str:
    m = RHO * length * WIDTH * THICK
    hit = length - TRIM
    centre = f"{length / 2:.6g} 0 {z:.6g}"
    return link(
        name,
        f"{m:.6g}",
        box_inertia(m, length, WIDTH, THICK),
        centre,
        (centre, f'<box size="{length:.6g} {WIDTH} {THICK}"/>', color),
        (f"{hit / 2:.6g} 0 {z:.6g}", f'<box size="{hit:.6g} {WIDTH} {THICK}"/>'),
    )


def fingertip_link(name: str) -> str:
    """The silicone tip over the force sensor: a sphere centred on the frame origin."""
    i = 2 / 5 * TIP_MASS * TIP_R**2
    sphere = f'<sphere radius="{TIP_R}"/>'
    return link(name, f"{TIP_MASS}", (i, i, i), "", ("", sphere, "silicone"), ("", sphere))


def marker_link(name: str) -> str:
    """A frame-only link. It still gets a tiny inertia: pybullet gives a link without one 1 kg."""
    return link(name, "1e-5", (1e-12, 1e-12, 1e-12), "", None, None)


def revolute(
    name: str,
    parent: str,
    child: str,
    xyz: tuple[float, float, float],
    lo: float,
    hi: float,
    effort: float = 2.0,
    velocity: float = 4.0,
) -> str:
    return f"""
  <joint name="{name}" type="revolute">
    <parent link="{parent}"/>
    <child link="{child}"/>
    <origin xyz="{xyz[0]:.6g} {xyz[1]:.6g} {xyz[2]:.6g}"/>
    <axis xyz="0 0 1"/>
    <limit lower="{lo}" upper="{hi}" effort="{effort}" velocity="{velocity}"/>
    <dynamics damping="0.002" friction="0.0"/>
  </joint>"""


def fixed(name: str, parent: str, child: str, xyz: tuple[float, float, float]) -> str:
    return f"""
  <joint name="{name}" type="fixed">
    <parent link="{parent}"/>
    <child link="{child}"/>
    <origin xyz="{xyz[0]:.6g} {xyz[1]:.6g} {xyz[2]:.6g}"/>
  </joint>"""


def base_link(size: tuple[float, float, float], mass: float) -> str:
    geom = f'<box size="{size[0]} {size[1]} {size[2]}"/>'
    return link(
        "base_link",
        f"{mass}",
        box_inertia(mass, *size),
        f"0 0 {-size[2] / 2}",
        (f"0 0 {-size[2] / 2 - THICK}", geom, "dark"),
        None,
    )


MATERIALS = """
  <material name="grey"><color rgba="0.7 0.7 0.72 1"/></material>
  <material name="blue"><color rgba="0.35 0.5 0.8 1"/></material>
  <material name="dark"><color rgba="0.2 0.2 0.22 1"/></material>
  <material name="silicone"><color rgba="0.95 0.55 0.3 1"/></material>"""


def planar_3r() -> str:
    """A 3-DOF planar serial arm like the paper's: links 0.15, 0.12 and 0.07 m (this file's
    assumption; + the fingertip)."""
    l1, l2, l3 = 0.15, 0.12, 0.07
    body = "".join(
        [
            MATERIALS,
            base_link((0.06, 0.06, 0.04), 0.5),
            bar_link("link1", l1),
            bar_link("link2", l2, color="blue"),
            bar_link("link3", l3),
            fingertip_link("fingertip"),
            revolute("joint1", "base_link", "link1", (0, 0, 0), -2.9, 2.9),
            revolute("joint2", "link1", "link2", (l1, 0, 0), -2.9, 2.9),
            revolute("joint3", "link2", "link3", (l2, 0, 0), -2.9, 2.9),
            fixed("fingertip_joint", "link3", "fingertip", (l3, 0, 0)),
        ]
    )
    return f'<?xml version="1.0"?>\n<robot name="planar_3r">{body}\n</robot>\n'


def five_bar() -> str:
    """A planar five-bar like the paper's (waist locked): base joints 0.10 m apart, proximal
    links 0.10 m, distal links 0.14 m (this file's assumptions).

    The URDF is the tree of both branches; the right branch sits 12 mm above the left so the bars
    do not collide. robot.yaml closes the loop: left_tip and right_tip coincide in x and y.
    """
    d, l1, l2, dz = 0.10, 0.10, 0.14, 0.012
    body = "".join(
        [
            MATERIALS,
            base_link((0.16, 0.05, 0.04), 0.8),
            bar_link("left_proximal", l1),
            bar_link("left_distal", l2, color="blue"),
            bar_link("right_proximal", l1),
            bar_link("right_distal", l2, color="blue"),
            revolute("left_base", "base_link", "left_proximal", (-d / 2, 0, 0), -3.1, 3.1),
            revolute("left_elbow", "left_proximal", "left_distal", (l1, 0, 0), -3.1, 3.1),
            revolute("right_base", "base_link", "right_proximal", (d / 2, 0, dz), -3.1, 3.1),
            revolute("right_elbow", "right_proximal", "right_distal", (l1, 0, 0), -3.1, 3.1),
            marker_link("left_tip"),
            fixed("left_tip_joint", "left_distal", "left_tip", (l2, 0, 0)),
            marker_link("right_tip"),
            fixed("right_tip_joint", "right_distal", "right_tip", (l2, 0, 0)),
            # the end effector: the spherical fingertip on a pin at the distal joint, so the
            # contact works whatever the bar angles are
            fingertip_link("fingertip"),
            fixed("fingertip_joint", "left_tip", "fingertip", (0, 0, dz / 2)),
        ]
    )
    return f'<?xml version="1.0"?>\n<robot name="five_bar">{body}\n</robot>\n'


def main() -> None:
    (HERE / "planar_3r" / "planar_3r.urdf").write_text(planar_3r())
    (HERE / "five_bar" / "five_bar.urdf").write_text(five_bar())


if __name__ == "__main__":
    main()
