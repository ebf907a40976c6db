"""Write the project's robot descriptions into static/.

The arm follows the published Franka Emika Panda kinematics (franka_description): joint
origins, axes, position limits, velocity limits (2.175 rad/s for joints 1-4, 2.61 rad/s
for joints 5-7) and torque limits (87 N·m, 12 N·m). The geometry is simplified to cylinders
and boxes (FCL in the dartpy wheel cannot collide capsules). Masses, centres of mass and
inertia tensors are the published ones of franka_description (franka_ros), which come from
the identification of C. Gaz, M. Cognetti, A. Oliva, P. Robuffo Giordano and A. De Luca,
"Dynamic Identification of the Franka Emika Panda Robot With Retrieval of Feasible
Parameters Using Penalty-Based Optimization", IEEE RA-L 4(4), 2019.

Run `python tools/make_urdf.py` after changing this file; the URDFs are committed.
"""

from __future__ import annotations

import math
from pathlib import Path

HALF_PI = math.pi / 2

# name, origin xyz, origin rpy, lower, upper, velocity limit, effort
JOINTS = [
    ("joint1", (0, 0, 0.333), (0, 0, 0), -2.8973, 2.8973, 2.175, 87),
    ("joint2", (0, 0, 0), (-HALF_PI, 0, 0), -1.7628, 1.7628, 2.175, 87),
    ("joint3", (0, -0.316, 0), (HALF_PI, 0, 0), -2.8973, 2.8973, 2.175, 87),
    ("joint4", (0.0825, 0, 0), (HALF_PI, 0, 0), -3.0718, -0.0698, 2.175, 87),
    ("joint5", (-0.0825, 0.384, 0), (-HALF_PI, 0, 0), -2.8973, 2.8973, 2.61, 12),
    ("joint6", (0, 0, 0), (HALF_PI, 0, 0), -0.0175, 3.7525, 2.61, 12),
    ("joint7", (0.088, 0, 0), (HALF_PI, 0, 0), -2.8973, 2.8973, 2.61, 12),
]
# per link 0-7: mass [kg], centre of mass [m] and inertia about it (ixx, ixy, ixz, iyy, iyz,
# izz) [kg m²], in the link's frame (franka_description's values, see the docstring)
INERTIALS = [
    (
        0.629769,
        (-0.041018, -0.00014, 0.049974),
        (0.00315, 8.2904e-07, 0.00015, 0.00388, 8.2299e-06, 0.004285),
    ),
    (
        4.970684,
        (0.003875, 0.002081, -0.175),
        (0.70337, -0.000139, 0.006772, 0.70661, 0.019169, 0.009117),
    ),
    (
        0.646926,
        (-0.003141, -0.02872, 0.003495),
        (0.007962, -0.003925, 0.010254, 0.02811, 0.000704, 0.025995),
    ),
    (
        3.228604,
        (0.027518, 0.039252, -0.066502),
        (0.037242, -0.004761, -0.011396, 0.036155, -0.012805, 0.01083),
    ),
    (
        3.587895,
        (-0.05317, 0.104419, 0.027454),
        (0.025853, 0.007796, -0.001332, 0.019552, 0.008641, 0.028323),
    ),
    (
        1.225946,
        (-0.011953, 0.041065, -0.038437),
        (0.035549, -0.002117, -0.004037, 0.029474, 0.000229, 0.008627),
    ),
    (
        1.666555,
        (0.060149, -0.014117, -0.010517),
        (0.001964, 0.000109, -0.001158, 0.004354, 0.000341, 0.005433),
    ),
    (
        0.735522,
        (0.010517, -0.004252, 0.061597),
        (0.012516, -0.000428, -0.001196, 0.010027, -0.000741, 0.004815),
    ),
]
# Simplified geometry per link: (kind, size, origin xyz, origin rpy). A cylinder's size is
# (radius, length) along its local z.
SHAPES = [
    [("cylinder", (0.07, 0.20), (0, 0, 0.10), (0, 0, 0))],
    [("cylinder", (0.06, 0.20), (0, 0, -0.10), (0, 0, 0))],
    [("cylinder", (0.06, 0.30), (0, -0.15, 0), (HALF_PI, 0, 0))],
    [("cylinder", (0.055, 0.12), (0.04, 0, 0), (0, 0, 0))],
    [("cylinder", (0.055, 0.30), (-0.0825, 0.18, 0), (HALF_PI, 0, 0))],
    [("cylinder", (0.05, 0.12), (0, 0, -0.03), (0, 0, 0))],
    [("cylinder", (0.045, 0.12), (0.05, 0, 0), (0, HALF_PI, 0))],
    [("cylinder", (0.04, 0.10), (0, 0, 0.05), (0, 0, 0))],
]
FLANGE = (0, 0, 0.107)


def _v(t: tuple[float, ...]) -> str:
    return " ".join(f"{x:.6g}" for x in t)


def _geometry(kind: str, size: tuple[float, ...]) -> str:
    if kind == "cylinder":
        return f'<cylinder radius="{size[0]}" length="{size[1]}"/>'
    return f'<box size="{_v(size)}"/>'


def link(name: str, shapes, inertial: tuple, color: str) -> str:
    mass, com, (ixx, ixy, ixz, iyy, iyz, izz) = inertial
    out = [f'  <link name="{name}">']
    out.append(
        f'    <inertial><origin xyz="{_v(com)}" rpy="0 0 0"/><mass value="{mass}"/>'
        f'<inertia ixx="{ixx:.6g}" ixy="{ixy:.6g}" ixz="{ixz:.6g}" iyy="{iyy:.6g}" '
        f'iyz="{iyz:.6g}" izz="{izz:.6g}"/></inertial>'
    )
    for kind, size, xyz, rpy in shapes:
        g = _geometry(kind, size)
        o = f'<origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/>'
        out.append(f'    <visual>{o}<geometry>{g}</geometry><material name="{color}"/></visual>')
        out.append(f"    <collision>{o}<geometry>{g}</geometry></collision>")
    out.append("  </link>")
    return "\n".join(out)


def arm(prefix: str) -> list[str]:
    parts = []
    for i in range(8):
        color = "white" if i % 2 == 0 else "grey"
        parts.append(link(f"{prefix}link{i}", SHAPES[i], INERTIALS[i], color))
    for i, (name, xyz, rpy, lo, hi, vel, eff) in enumerate(JOINTS):
        parts.append(
            f'  <joint name="{prefix}{name}" type="revolute">\n'
            f'    <parent link="{prefix}link{i}"/><child link="{prefix}link{i + 1}"/>\n'
            f'    <origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/><axis xyz="0 0 1"/>\n'
            f'    <limit lower="{lo}" upper="{hi}" velocity="{vel}" effort="{eff}"/>\n'
            "  </joint>"
        )
    parts.append(
        f'  <link name="{prefix}flange">\n'
        '    <inertial><mass value="0.01"/>'
        '<inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial>\n'
        "  </link>"
    )
    parts.append(
        f'  <joint name="{prefix}joint8" type="fixed">\n'
        f'    <parent link="{prefix}link7"/><child link="{prefix}flange"/>\n'
        f'    <origin xyz="{_v(FLANGE)}" rpy="0 0 0"/>\n'
        "  </joint>"
    )
    return parts


MATERIALS = (
    '  <material name="white"><color rgba="0.92 0.92 0.92 1"/></material>\n'
    '  <material name="grey"><color rgba="0.45 0.47 0.5 1"/></material>\n'
    '  <material name="dark"><color rgba="0.2 0.22 0.25 1"/></material>'
)


def single_arm() -> str:
    body = "\n".join(arm("panda_"))
    return f'<?xml version="1.0"?>\n<robot name="panda_arm">\n{MATERIALS}\n{body}\n</robot>\n'


def dual_arm(half_spacing: float = 0.32) -> str:
    torso = (
        '  <link name="torso">\n'
        '    <inertial><origin xyz="-0.12 0 -0.35"/><mass value="20"/>'
        '<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>\n'
        '    <visual><origin xyz="-0.12 0 -0.35"/><geometry><box size="0.3 0.9 0.7"/></geometry>'
        '<material name="dark"/></visual>\n'
        '    <collision><origin xyz="-0.12 0 -0.35"/><geometry><box size="0.3 0.9 0.7"/>'
        "</geometry></collision>\n"
        "  </link>"
    )
    parts = [torso]
    for side, y in (("left_", half_spacing), ("right_", -half_spacing)):
        parts += arm(side)
        parts.append(
            f'  <joint name="{side}mount" type="fixed">\n'
            f'    <parent link="torso"/><child link="{side}link0"/>\n'
            f'    <origin xyz="0 {y} 0" rpy="0 0 0"/>\n'
            "  </joint>"
        )
    body = "\n".join(parts)
    return f'<?xml version="1.0"?>\n<robot name="dual_panda">\n{MATERIALS}\n{body}\n</robot>\n'


def main() -> None:
    static = Path(__file__).resolve().parent.parent / "static"
    (static / "panda_arm.urdf").write_text(single_arm())
    (static / "dual_panda.urdf").write_text(dual_arm())


if __name__ == "__main__":
    main()
