"""MJCF for the sandwich kitchen: an FR3-kinematics arm with a parallel gripper, the tabletop objects
and three cameras, all from primitive geoms so three cameras render fast on a CPU.

The arm is generated from the FR3's modified (Craig) DH parameters rather than loaded from MuJoCo
Menagerie, which downloads its meshes at run time and renders at ~10 Hz on a CPU (see
shared/notes/sim-and-data.md). The same generator builds a robot-only model for inverse kinematics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# --- Franka FR3 facts (modified DH, shared with Panda; FR3 datasheet joint limits) -----------------
DH_A = (0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088)
DH_D = (0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0)
DH_ALPHA = (0.0, -math.pi / 2, math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, math.pi / 2)
FLANGE_D = 0.107
Q_MIN = (-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159)
Q_MAX = (2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159)
# Franka's 'ready' pose: hand over the table's near edge, pointing down, clear of the top camera.
HOME_Q = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, -0.7853)
# Position-servo gains of Menagerie's franka_fr3 (kv = kp / 10) and its torque limits.
KP = (4500, 4500, 3500, 3500, 2000, 2000, 2000)
FORCE = (87, 87, 87, 87, 12, 12, 12)
LINK_MASS = (4.0, 4.0, 3.0, 3.0, 2.5, 1.5, 0.5)

ARM_JOINTS = tuple(f"joint{i + 1}" for i in range(7))
FINGER_JOINTS = ("finger_left", "finger_right")
GRIPPER_MAX = 0.08  # total finger opening, m (each finger travels 0-0.04 m)
TCP_OFFSET = 0.1034  # flange to the point between the fingertips, m

CAMERAS = ("front", "top", "wrist")

# --- Kitchen objects: half sizes (m) and colours --------------------------------------------------
BREAD = (0.03, 0.03, 0.0075)
CHEESE_SLICE = (0.0275, 0.0275, 0.003)
LETTUCE = (0.031, 0.031, 0.004)
TOMATO = (0.027, 0.004)  # cylinder radius, half height
PLATE = (0.085, 0.006)
BOARD = (0.16, 0.08, 0.01)
CHEESE_BLOCK = (0.045, 0.025, 0.02)
BUTTER_DISH = (0.04, 0.01)
BUTTER_GRID = 8  # butter coverage cells per side on the bottom bread's top
PEPPER_COUNT = 40
PEPPER_RADIUS = 0.004
SERVING_AREA = ((0.42, -0.32), (0.07, 0.07))  # centre (x, y) and half extents on the table

# Tool geometry in the TCP frame (z = approach direction, y = finger opening axis).
SPATULA_BLADE = (0.035, 0.025, 0.0015)  # half sizes
SPATULA_BLADE_Z = 0.10  # blade centre below the TCP along the approach axis
KNIFE_BLADE = (0.05, 0.001, 0.018)
KNIFE_BLADE_Z = 0.075
SHAKER = (0.02, 0.045)  # radius, half length; held with its axis along TCP x, mouth at +x
SHAKER_X = 0.02  # shaker centre along TCP x

OBJECTS = (
    "plate", "board", "bread_bottom", "bread_top", "cheese_slice", "lettuce", "tomato",
    "cheese_block", "butter_dish", "spatula", "knife", "shaker",
)
TOOLS = ("spatula", "knife", "shaker")


@dataclass(frozen=True)
class SceneConfig:
    """What the generated scene looks like; defaults suit CPU training."""

    image_height: int = 96
    """Camera image height in pixels."""
    image_width: int = 96
    """Camera image width in pixels."""
    timestep: float = 0.002
    """Physics step (s); 25 physics steps make one 20 Hz control step."""


def _quat_x(angle: float) -> np.ndarray:
    return np.array([math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0])


def _fmt(values) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


def _arm_xml(with_visual_links: bool = True) -> str:
    """The 7 links as nested bodies, each from its modified-DH transform, ending in the hand."""
    xml = []
    for i in range(7):
        a, d, alpha = DH_A[i], DH_D[i], DH_ALPHA[i]
        pos = (a, -d * math.sin(alpha), d * math.cos(alpha))
        xml.append(
            f'<body name="link{i + 1}" pos="{_fmt(pos)}" quat="{_fmt(_quat_x(alpha))}" gravcomp="1">'
            f'<inertial pos="0 0 0" mass="{LINK_MASS[i]}" diaginertia="0.02 0.02 0.01"/>'
            f'<joint name="{ARM_JOINTS[i]}" axis="0 0 1" range="{Q_MIN[i]} {Q_MAX[i]}" armature="0.1" damping="1"/>'
            f'<geom class="link" type="sphere" size="0.055"/>'
        )
        # Draw the link as a capsule towards the next joint's origin (in this body's frame).
        if i < 6:
            na, nd, nalpha = DH_A[i + 1], DH_D[i + 1], DH_ALPHA[i + 1]
            nxt = (na, -nd * math.sin(nalpha), nd * math.cos(nalpha))
        else:
            nxt = (0.0, 0.0, FLANGE_D)
        if with_visual_links and np.linalg.norm(nxt) > 1e-6:
            xml.append(f'<geom class="link" type="capsule" size="0.045" fromto="0 0 0 {_fmt(nxt)}"/>')
    xml.append(_hand_xml())
    xml.append("</body>" * 7)
    return "".join(xml)


def _hand_xml() -> str:
    """Franka-like hand: rotated -45 deg about the flange axis, two slide fingers, TCP site, wrist camera."""
    c, s = math.cos(-math.pi / 8), math.sin(-math.pi / 8)
    return (
        f'<body name="hand" pos="0 0 {FLANGE_D}" quat="{c:.6g} 0 0 {s:.6g}" gravcomp="1">'
        '<inertial pos="0 0 0.03" mass="0.7" diaginertia="0.002 0.002 0.002"/>'
        '<geom class="hand" type="box" size="0.025 0.095 0.03" pos="0 0 0.03"/>'
        '<geom class="link" type="cylinder" size="0.04 0.01" pos="0 0 0.0"/>'
        f'<site name="tcp" pos="0 0 {TCP_OFFSET}" size="0.004" rgba="1 0 0 0"/>'
        '<camera name="wrist" pos="0.07 0 0.02" xyaxes="0 1 0 0.95 0 0.3" fovy="80"/>'
        '<body name="finger_left_body" pos="0 0 0.0584" gravcomp="1">'
        '<inertial pos="0 0 0.02" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>'
        '<joint name="finger_left" type="slide" axis="0 1 0" range="0 0.04" damping="2" armature="0.01"/>'
        '<geom class="finger" type="box" size="0.011 0.006 0.026" pos="0 0.006 0.026"/>'
        '</body>'
        '<body name="finger_right_body" pos="0 0 0.0584" gravcomp="1">'
        '<inertial pos="0 0 0.02" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>'
        '<joint name="finger_right" type="slide" axis="0 -1 0" range="0 0.04" damping="2" armature="0.01"/>'
        '<geom class="finger" type="box" size="0.011 0.006 0.026" pos="0 -0.006 0.026"/>'
        '</body>'
        '</body>'
    )


def _defaults() -> str:
    return (
        "<default>"
        '<geom solref="0.004 1" solimp="0.95 0.99 0.001"/>'
        '<default class="link"><geom contype="0" conaffinity="0" rgba="0.92 0.92 0.94 1" group="1"/></default>'
        '<default class="hand"><geom contype="1" conaffinity="1" rgba="0.25 0.25 0.28 1" friction="1 0.02 0.001"/></default>'
        '<default class="finger"><geom contype="1" conaffinity="1" rgba="0.2 0.2 0.22 1" friction="2 0.05 0.001" condim="4" solref="0.002 1"/></default>'
        '<default class="food"><geom contype="1" conaffinity="1" friction="1.2 0.02 0.001" condim="4" density="600"/></default>'
        '<default class="visual"><geom contype="0" conaffinity="0" group="2"/></default>'
        "</default>"
    )


def _actuators() -> str:
    xml = ["<actuator>"]
    for i, name in enumerate(ARM_JOINTS):
        xml.append(
            f'<position name="act_{name}" joint="{name}" kp="{KP[i]}" kv="{KP[i] / 10}" '
            f'ctrlrange="{Q_MIN[i]} {Q_MAX[i]}" forcerange="-{FORCE[i]} {FORCE[i]}"/>'
        )
    for name in FINGER_JOINTS:
        xml.append(
            f'<position name="act_{name}" joint="{name}" kp="400" kv="20" ctrlrange="0 0.04" forcerange="-25 25"/>'
        )
    xml.append("</actuator>")
    return "".join(xml)


def robot_xml() -> str:
    """A robot-only model (arm, hand, fingers) for inverse kinematics."""
    return (
        '<mujoco model="fr3_ik"><compiler angle="radian"/>'
        f"{_defaults()}"
        f'<worldbody><body name="base">{_arm_xml(with_visual_links=False)}</body></worldbody>'
        "</mujoco>"
    )


def _food_box(name: str, half: tuple[float, float, float], rgba: str, mass: float, extra: str = "") -> str:
    return (
        f'<body name="{name}" pos="0 0 -1"><freejoint name="{name}_joint"/>'
        f'<geom name="{name}_geom" class="food" type="box" size="{_fmt(half)}" rgba="{rgba}" mass="{mass}"/>'
        f"{extra}</body>"
    )


def _butter_cells() -> str:
    """Hidden butter patches on the bottom bread's top; the kitchen reveals them as the spatula spreads."""
    n, (hx, hy, hz) = BUTTER_GRID, BREAD
    cell = 2 * hx / n
    cells = []
    for i in range(n):
        for j in range(n):
            x, y = -hx + cell * (i + 0.5), -hy + cell * (j + 0.5)
            cells.append(
                f'<geom name="butter_{i}_{j}" class="visual" type="box" size="{cell / 2:.5f} {cell / 2:.5f} 0.0008" '
                f'pos="{x:.5f} {y:.5f} {hz + 0.0008:.5f}" rgba="1 0.88 0.2 0"/>'
            )
    return "".join(cells)


def _objects_xml() -> str:
    bread_rgba = "0.78 0.56 0.3 1"
    xml = [
        # Plate: a low cylinder with a rim, slides on the table for push_plate.
        '<body name="plate" pos="0 0 -1"><freejoint name="plate_joint"/>'
        f'<geom name="plate_geom" type="cylinder" size="{_fmt(PLATE)}" rgba="0.95 0.95 0.97 1" mass="0.3" friction="0.35 0.01 0.001" condim="4"/>'
        f'<geom class="visual" type="cylinder" size="{PLATE[0] * 0.75:.4f} 0.0002" pos="0 0 {PLATE[1]:.4f}" rgba="0.88 0.88 0.9 1"/>'
        "</body>",
        # Cutting board: static-ish heavy slab.
        '<body name="board" pos="0 0 -1"><freejoint name="board_joint"/>'
        f'<geom name="board_geom" type="box" size="{_fmt(BOARD)}" rgba="0.55 0.38 0.22 1" mass="2.0" friction="1 0.02 0.001"/>'
        "</body>",
        _food_box("bread_bottom", BREAD, bread_rgba, 0.02, _butter_cells()),
        _food_box("bread_top", BREAD, bread_rgba, 0.02),
        _food_box("cheese_slice", CHEESE_SLICE, "1 0.8 0.15 1", 0.012),
        _food_box("lettuce", LETTUCE, "0.3 0.75 0.2 1", 0.006,
                  f'<geom class="visual" type="ellipsoid" size="0.036 0.033 0.0041" rgba="0.35 0.8 0.25 1"/>'),
        '<body name="tomato" pos="0 0 -1"><freejoint name="tomato_joint"/>'
        f'<geom name="tomato_geom" class="food" type="cylinder" size="{_fmt(TOMATO)}" rgba="0.85 0.12 0.1 1" mass="0.012"/>'
        "</body>",
        # Cheese block with a hidden cut plane the kitchen grows as the knife saws through.
        '<body name="cheese_block" pos="0 0 -1"><freejoint name="cheese_block_joint"/>'
        f'<geom name="cheese_block_geom" class="food" type="box" size="{_fmt(CHEESE_BLOCK)}" rgba="1 0.78 0.1 1" mass="0.15"/>'
        f'<geom name="cheese_cut" class="visual" type="box" size="0.003 {CHEESE_BLOCK[1] + 0.0008:.4f} 0.0001" rgba="0.2 0.1 0.0 0"/>'
        "</body>",
        '<body name="butter_dish" pos="0 0 -1"><freejoint name="butter_dish_joint"/>'
        f'<geom name="butter_dish_geom" type="cylinder" size="{_fmt(BUTTER_DISH)}" rgba="0.3 0.45 0.8 1" mass="0.4"/>'
        f'<geom class="visual" type="cylinder" size="{BUTTER_DISH[0] * 0.75:.4f} 0.002" pos="0 0 {BUTTER_DISH[1]:.4f}" rgba="1 0.9 0.35 1"/>'
        "</body>",
        # Tools: free bodies parked beside the robot; a weld holds one in the gripper during its skill.
        '<body name="spatula" pos="0 0 -1"><freejoint name="spatula_joint"/>'
        f'<geom name="spatula_handle" type="capsule" size="0.006" fromto="0 0 0 0 0 {SPATULA_BLADE_Z - 0.01}" rgba="0.15 0.15 0.15 1" mass="0.03" contype="0" conaffinity="0"/>'
        f'<geom name="spatula_blade" type="box" size="{_fmt(SPATULA_BLADE)}" pos="0 0 {SPATULA_BLADE_Z}" rgba="0.75 0.75 0.8 1" mass="0.03" friction="0.4 0.01 0.001"/>'
        f'<geom name="spatula_butter" class="visual" type="box" size="{SPATULA_BLADE[0] * 0.7:.4f} {SPATULA_BLADE[1] * 0.7:.4f} 0.0015" pos="0 0 {SPATULA_BLADE_Z + SPATULA_BLADE[2] + 0.0012:.4f}" rgba="1 0.88 0.2 0"/>'
        "</body>",
        '<body name="knife" pos="0 0 -1"><freejoint name="knife_joint"/>'
        f'<geom name="knife_handle" type="capsule" size="0.007" fromto="0 0 0 0 0 {KNIFE_BLADE_Z - KNIFE_BLADE[2]}" rgba="0.1 0.1 0.1 1" mass="0.03" contype="0" conaffinity="0"/>'
        f'<geom name="knife_blade" type="box" size="{_fmt(KNIFE_BLADE)}" pos="0 0 {KNIFE_BLADE_Z}" rgba="0.82 0.84 0.88 1" mass="0.04" contype="0" conaffinity="0"/>'
        "</body>",
        '<body name="shaker" pos="0 0 -1"><freejoint name="shaker_joint"/>'
        f'<geom name="shaker_geom" type="cylinder" size="{_fmt(SHAKER)}" pos="{SHAKER_X} 0 0.015" zaxis="1 0 0" rgba="0.9 0.9 0.92 1" mass="0.08" contype="0" conaffinity="0"/>'
        f'<geom name="shaker_cap" type="cylinder" size="{SHAKER[0]:.4f} 0.005" pos="{SHAKER_X + SHAKER[1] + 0.005:.4f} 0 0.015" zaxis="1 0 0" rgba="0.3 0.3 0.3 1" mass="0.01" contype="0" conaffinity="0"/>'
        "</body>",
    ]
    for k in range(PEPPER_COUNT):
        xml.append(
            f'<body name="pepper_{k}" pos="{-0.3 + 0.03 * (k % 10):.3f} {-0.2 + 0.03 * (k // 10):.3f} -0.4">'
            f'<freejoint name="pepper_{k}_joint"/>'
            # Flakes are small boxes with soft, damped contacts: tiny spheres roll and bounce off the sandwich.
            f'<geom name="pepper_{k}_geom" type="box" size="{PEPPER_RADIUS} {PEPPER_RADIUS} {PEPPER_RADIUS * 0.6:.4f}" rgba="0.08 0.07 0.06 1" mass="0.0005" '
            'friction="1.5 0.005 0.0001" condim="3" solref="0.01 1.5" solimp="0.9 0.95 0.001" '
            'contype="2" conaffinity="1"/></body>'
        )
    return "".join(xml)


def _cameras() -> str:
    return (
        # Frontal view from across the table, looking back at the robot and the workspace.
        '<camera name="front" pos="1.15 0 0.55" xyaxes="0 1 0 -0.45 0 0.89" fovy="48"/>'
        # Top-down view over the workspace.
        '<camera name="top" pos="0.50 -0.02 1.2" xyaxes="0 -1 0 1 0 0" fovy="42"/>'
    )


def kitchen_xml(config: SceneConfig = SceneConfig()) -> str:
    """The full kitchen scene as an MJCF string."""
    (sx, sy), (hx, hy) = SERVING_AREA
    welds = "".join(
        f'<weld name="hold_{tool}" body1="hand" body2="{tool}" active="false" solref="0.002 1"/>' for tool in TOOLS
    )
    excludes = "".join(
        f'<exclude body1="{b}" body2="{tool}"/>'
        for tool in TOOLS
        for b in ("hand", "finger_left_body", "finger_right_body")
    )
    return f"""<mujoco model="colada_kitchen">
<compiler angle="radian" autolimits="true"/>
<option timestep="{config.timestep}" integrator="implicitfast" cone="pyramidal" impratio="1"/>
<visual><quality shadowsize="0" offsamples="0"/><global offwidth="{max(640, config.image_width)}" offheight="{max(480, config.image_height)}"/>
<headlight ambient="0.45 0.45 0.45" diffuse="0.6 0.6 0.6" specular="0 0 0"/></visual>
<size memory="20M"/>
{_defaults()}
<worldbody>
<light pos="0.4 0 1.5" dir="0 0 -1" directional="true" castshadow="false" diffuse="0.4 0.4 0.4"/>
<geom name="floor" type="plane" size="3 3 0.1" pos="0 0 -0.75" rgba="0.6 0.6 0.62 1"/>
<geom name="table" type="box" size="0.6 0.6 0.05" pos="0.35 0 -0.05" rgba="0.45 0.52 0.6 1" friction="0.8 0.02 0.001"/>
<geom name="serving_area" class="visual" type="box" size="{hx} {hy} 0.0005" pos="{sx} {sy} 0.0005" rgba="0.3 0.7 0.35 1"/>
<geom name="robot_base" class="link" type="cylinder" size="0.09 0.03" pos="0 0 0.03"/>
{_cameras()}
<body name="base">{_arm_xml()}</body>
{_objects_xml()}
</worldbody>
<equality>{welds}</equality>
<contact>{excludes}</contact>
{_actuators()}
</mujoco>"""
