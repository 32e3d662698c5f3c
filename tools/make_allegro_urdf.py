"""Write the built-in Allegro right hand URDF (``src/respilot/hands/data/allegro_right.urdf``).

The model is written from the Allegro hand's published kinematics (Wonik Robotics; the public URDF descriptions agree)
(joint origins, axes, limits, link collision boxes). It has no meshes: every link carries a box
collision shape with the inertia of a solid box (density 800 kg/m^3; the palm has its measured mass),
and every fingertip a sphere of radius 0.012 m centred on its ``link_N_tip`` frame, which sits at the
sphere centre (the vendor convention, not the outer surface).

Run ``python tools/make_allegro_urdf.py > src/respilot/hands/data/allegro_right.urdf``; the output is
committed so that installing respilot needs nothing but the file.
"""

from __future__ import annotations

import math

DENSITY_KG_M3 = 800.0
PALM_MASS_KG = 0.4154
FINGER_HALF_XY = (0.0098, 0.01375)
FINGER_LINK_HALF_Z = (0.0082, 0.027, 0.0192, 0.008)  # base, proximal, medial, distal
THUMB_LINK_HALF_Z = (0.00885, 0.0257, 0.0157)  # proximal, medial, distal (after the thumb base)
FINGER_OFFSETS_M = (0.0164, 0.054, 0.0384, 0.0267)  # joint0->1, 1->2, 2->3, 3->tip
THUMB_OFFSETS_M = (0.0177, 0.0514, 0.0423)  # joint13->14, 14->15, 15->tip
FINGER_LIMITS = ((-0.47, 0.47), (-0.196, 1.61), (-0.174, 1.709), (-0.227, 1.618))
THUMB_LIMITS = ((0.263, 1.396), (-0.105, 1.163), (-0.189, 1.644), (-0.162, 1.719))
TIP_RADIUS_M = 0.012


def quat_to_rpy(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw (fixed-axis x, y, z) of a unit quaternion."""
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def box_inertial(half: tuple[float, float, float], centre: tuple[float, float, float], mass: float | None = None) -> str:
    hx, hy, hz = half
    m = mass if mass is not None else DENSITY_KG_M3 * 8 * hx * hy * hz
    ixx = m / 3 * (hy * hy + hz * hz)
    iyy = m / 3 * (hx * hx + hz * hz)
    izz = m / 3 * (hx * hx + hy * hy)
    cx, cy, cz = centre
    return (
        f'    <inertial>\n      <origin xyz="{cx:g} {cy:g} {cz:g}" rpy="0 0 0"/>\n      <mass value="{m:.6g}"/>\n'
        f'      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>\n    </inertial>\n'
    )


def box_collision(half: tuple[float, float, float], centre: tuple[float, float, float]) -> str:
    hx, hy, hz = half
    cx, cy, cz = centre
    return (
        f'    <collision>\n      <origin xyz="{cx:g} {cy:g} {cz:g}" rpy="0 0 0"/>\n'
        f'      <geometry><box size="{2 * hx:g} {2 * hy:g} {2 * hz:g}"/></geometry>\n    </collision>\n'
    )


def link(name: str, half: tuple[float, float, float], centre: tuple[float, float, float], mass: float | None = None) -> str:
    return f'  <link name="{name}">\n' + box_inertial(half, centre, mass) + box_collision(half, centre) + "  </link>\n"


def tip_link(name: str) -> str:
    # A small inertial keeps every consumer (MuJoCo included) happy with the fixed tip body.
    m = DENSITY_KG_M3 * 4 / 3 * math.pi * TIP_RADIUS_M**3
    i = 2 / 5 * m * TIP_RADIUS_M**2
    return (
        f'  <link name="{name}">\n    <inertial>\n      <origin xyz="0 0 0" rpy="0 0 0"/>\n      <mass value="{m:.6g}"/>\n'
        f'      <inertia ixx="{i:.6g}" ixy="0" ixz="0" iyy="{i:.6g}" iyz="0" izz="{i:.6g}"/>\n    </inertial>\n'
        f'    <collision>\n      <origin xyz="0 0 0" rpy="0 0 0"/>\n'
        f'      <geometry><sphere radius="{TIP_RADIUS_M:g}"/></geometry>\n    </collision>\n  </link>\n'
    )


def joint(
    name: str,
    parent: str,
    child: str,
    xyz: tuple[float, float, float],
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0),
    axis: tuple[float, float, float] | None = None,
    limits: tuple[float, float] | None = None,
) -> str:
    kind = "fixed" if axis is None else "revolute"
    text = f'  <joint name="{name}" type="{kind}">\n    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
    text += f'    <origin xyz="{xyz[0]:g} {xyz[1]:g} {xyz[2]:g}" rpy="{rpy[0]:.9g} {rpy[1]:.9g} {rpy[2]:.9g}"/>\n'
    if axis is not None and limits is not None:
        text += f'    <axis xyz="{axis[0]:g} {axis[1]:g} {axis[2]:g}"/>\n'
        text += f'    <limit lower="{limits[0]:g}" upper="{limits[1]:g}" effort="10" velocity="3.14"/>\n'
    return text + "  </joint>\n"


def finger(first: int, base_xyz: tuple[float, float, float], base_rpy: tuple[float, float, float]) -> str:
    hx, hy = FINGER_HALF_XY
    text = ""
    parent = "base_link"
    for k in range(4):
        index = first + k
        hz = FINGER_LINK_HALF_Z[k]
        xyz = base_xyz if k == 0 else (0.0, 0.0, FINGER_OFFSETS_M[k - 1])
        rpy = base_rpy if k == 0 else (0.0, 0.0, 0.0)
        axis = (0.0, 0.0, 1.0) if k == 0 else (0.0, 1.0, 0.0)
        text += link(f"link_{index}.0", (hx, hy, hz), (0.0, 0.0, hz))
        text += joint(f"joint_{index}.0", parent, f"link_{index}.0", xyz, rpy, axis, FINGER_LIMITS[k])
        parent = f"link_{index}.0"
    tip = f"link_{first + 3}.0_tip"
    text += tip_link(tip) + joint(f"{tip}_joint", parent, tip, (0.0, 0.0, FINGER_OFFSETS_M[3]))
    return text


def thumb() -> str:
    hx, hy = FINGER_HALF_XY
    rpy = quat_to_rpy(0.477714, -0.521334, -0.521334, -0.477714)
    text = link("link_12.0", (0.0179, 0.017, 0.02275), (-0.0179, 0.009, 0.0145))
    text += joint("joint_12.0", "base_link", "link_12.0", (-0.0182, 0.019333, -0.045987), rpy, (-1.0, 0.0, 0.0), THUMB_LIMITS[0])
    offsets = ((-0.027, 0.005, 0.0399), (0.0, 0.0, THUMB_OFFSETS_M[0]), (0.0, 0.0, THUMB_OFFSETS_M[1]))
    axes = ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (0.0, 1.0, 0.0))
    parent = "link_12.0"
    for k in range(3):
        index = 13 + k
        hz = THUMB_LINK_HALF_Z[k]
        text += link(f"link_{index}.0", (hx, hy, hz), (0.0, 0.0, hz))
        text += joint(f"joint_{index}.0", parent, f"link_{index}.0", offsets[k], (0.0, 0.0, 0.0), axes[k], THUMB_LIMITS[k + 1])
        parent = f"link_{index}.0"
    text += tip_link("link_15.0_tip") + joint("link_15.0_tip_joint", parent, "link_15.0_tip", (0.0, 0.0, THUMB_OFFSETS_M[2]))
    return text


def main() -> None:
    five_deg = quat_to_rpy(0.999048, -0.0436194, 0.0, 0.0)
    ring_rpy = (-five_deg[0], 0.0, 0.0)
    out = '<?xml version="1.0"?>\n<!-- Allegro right hand (16 DoF). Written for respilot by tools/make_allegro_urdf.py; -->\n'
    out += "<!-- primitive collision shapes, no meshes. Tip frames sit at the fingertip sphere centres. -->\n"
    out += '<robot name="allegro_right">\n'
    out += link("base_link", (0.0204, 0.0565, 0.0475), (-0.0093, 0.0, -0.0475), mass=PALM_MASS_KG)
    out += finger(0, (0.0, 0.0435, -0.001542), five_deg)
    out += finger(4, (0.0, 0.0, 0.0007), (0.0, 0.0, 0.0))
    out += finger(8, (0.0, -0.0435, -0.001542), ring_rpy)
    out += thumb()
    out += "</robot>\n"
    print(out, end="")


if __name__ == "__main__":
    main()
