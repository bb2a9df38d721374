"""Scripted experts: Cartesian waypoints planned from the scene at the skill's start, interpolated
with minimum-jerk timing and turned into joint targets through IK (as the original ACT's scripted
demonstrations were). They stand in for a human demonstrator, optionally with noise and pauses."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from sim import scene
from sim.ik import ArmIK, down, rot_y
from sim.kitchen import BOARD_TOP, HALF_HEIGHT, Kitchen, yaw_of
from sim.skills import get_skill

FINGERTIP = 0.007  # fingertips reach this far beyond the TCP along the approach axis
SPREAD_STROKE_MARGIN = 0.008  # m the spread stroke reaches beyond what covers the bread edge to edge
OPEN, CLOSED = scene.GRIPPER_MAX, 0.0


@dataclass
class Waypoint:
    """Move the TCP to `position` / `rotation` with the gripper at `gripper`, taking `duration` s."""

    position: np.ndarray
    rotation: np.ndarray
    gripper: float
    duration: float


def _quarter(angle: float) -> float:
    """Wrap an angle into [-pi/4, pi/4) (a box looks the same every quarter turn)."""
    return (angle + math.pi / 4) % (math.pi / 2) - math.pi / 4


def _half(angle: float) -> float:
    return (angle + math.pi / 2) % math.pi - math.pi / 2


class ScriptedExpert:
    """Plays a waypoint plan for one skill; `act()` returns the next 8-d joint-position action."""

    def __init__(self, kitchen: Kitchen, plan: list[Waypoint], rng: np.random.Generator,
                 noise: float = 0.0, pause_probability: float = 0.0):
        self.kitchen = kitchen
        self.ik = ArmIK()
        self.ik.reset(kitchen.joint_state())
        start_pos, start_quat = kitchen.ee_pose()
        start_rot = Rotation.from_quat(start_quat, scalar_first=True).as_matrix()
        gripper = float(kitchen.joint_state()[7]) if kitchen.tool is None else CLOSED
        self._segments: list[tuple[Waypoint, Waypoint]] = []
        previous = Waypoint(start_pos, start_rot, gripper, 0.0)
        for waypoint in plan:
            if noise > 0:
                waypoint = Waypoint(waypoint.position + rng.normal(0, noise, 3), waypoint.rotation,
                                    waypoint.gripper, waypoint.duration * rng.uniform(0.9, 1.2))
            if pause_probability > 0 and rng.random() < pause_probability:
                self._segments.append((previous, Waypoint(previous.position, previous.rotation, previous.gripper,
                                                          rng.uniform(0.3, 1.0))))
            self._segments.append((previous, waypoint))
            previous = waypoint
        self._segments.append((previous, Waypoint(previous.position, previous.rotation, previous.gripper, 0.5)))
        self._index, self._t = 0, 0.0
        self.ee_target: tuple[np.ndarray, np.ndarray] = (start_pos, start_quat)

    @property
    def done(self) -> bool:
        return self._index >= len(self._segments)

    def _target(self) -> tuple[np.ndarray, np.ndarray, float]:
        if self.done:
            last = self._segments[-1][1]
            return last.position, last.rotation, last.gripper
        a, b = self._segments[self._index]
        tau = min(1.0, self._t / max(b.duration, 1e-6))
        s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5  # minimum-jerk time scaling
        rotations = Rotation.from_matrix(np.stack([a.rotation, b.rotation]))
        rot = Slerp([0.0, 1.0], rotations)([s]).as_matrix()[0]
        return a.position + s * (b.position - a.position), rot, a.gripper + s * (b.gripper - a.gripper)

    def act(self) -> np.ndarray:
        """The next action: joint targets (7) + gripper opening, float32."""
        position, rotation, gripper = self._target()
        q = self.ik.solve(position, rotation)
        self.ee_target = (position, Rotation.from_matrix(rotation).as_quat(scalar_first=True))
        if not self.done:
            self._t += 1.0 / self.kitchen.fps
            if self._t >= self._segments[self._index][1].duration:
                self._t = 0.0
                self._index += 1
        return np.concatenate([q, [gripper]]).astype(np.float32)


# --------------------------------------------------------------------------------------- plans
def _grasp_z(center_z: float, half_height: float) -> float:
    return center_z - half_height + 0.0015 + FINGERTIP


ROUND_ITEMS = ("tomato",)  # any finger axis fits a cylinder: its yaw does not matter


def _grasp_yaw(k: Kitchen, item: str) -> float:
    """Of the two finger axes that fit the item's sides, the one whose open fingers land farthest
    from the neighbouring objects (e.g. along the board's short side, away from the cheese block).

    The yaw is a continuous function of the item's yaw: the two-finger hand looks the same turned by
    pi, so wrapping the crossed axis into [-pi/2, pi/2) would flip the wrist by pi whenever the
    item's yaw changed sign (bread at +2 deg: grasp at -88 deg; at -2 deg: +88 deg), and a policy
    learning from such demonstrations averages the two wrist angles into a grasp 90 deg off."""
    pos, quat = k.object_pose(item)
    item_yaw = 0.0 if item in ROUND_ITEMS else _quarter(yaw_of(quat))
    best, best_clearance = 0.0, -1.0
    for yaw in (item_yaw, item_yaw + math.pi / 2):
        axis = np.array([math.cos(yaw), math.sin(yaw)]) * (OPEN / 2 + 0.006)
        fingers = [pos[:2] + axis, pos[:2] - axis]
        others = [k.object_pose(o)[0][:2] for o in scene.OBJECTS if o not in (item, "board", "plate")]
        clearance = min(np.linalg.norm(f - o) for f in fingers for o in others)
        if clearance > best_clearance + 0.01:
            best, best_clearance = yaw, clearance
    return best


def _pick_and_place(k: Kitchen, item: str) -> list[Waypoint]:
    pos, quat = k.object_pose(item)
    item_yaw = yaw_of(quat)
    grasp_yaw = _grasp_yaw(k, item)
    h = HALF_HEIGHT[item]
    z_grasp = _grasp_z(pos[2], h)
    if item == "bread_bottom":
        target, place_yaw = k.plate_center()[:2], grasp_yaw
    else:
        bread_pos, bread_quat = k.object_pose("bread_bottom")
        target = bread_pos[:2]
        place_yaw = grasp_yaw if item == "tomato" else grasp_yaw + _quarter(yaw_of(bread_quat) - item_yaw)
    top = k.stack_top(exclude=item)
    z_place = top + 0.003 + 0.0015 + FINGERTIP
    z_carry = max(top, pos[2]) + 0.10
    g, p = down(grasp_yaw), down(place_yaw)
    return [
        Waypoint(np.array([pos[0], pos[1], z_grasp + 0.10]), g, OPEN, 1.2),
        Waypoint(np.array([pos[0], pos[1], z_grasp]), g, OPEN, 0.8),
        Waypoint(np.array([pos[0], pos[1], z_grasp]), g, CLOSED, 0.4),
        Waypoint(np.array([pos[0], pos[1], z_carry]), g, CLOSED, 0.8),
        Waypoint(np.array([target[0], target[1], z_carry]), p, CLOSED, 1.2),
        Waypoint(np.array([target[0], target[1], z_place]), p, CLOSED, 0.8),
        Waypoint(np.array([target[0], target[1], z_place]), p, OPEN, 0.4),
        Waypoint(np.array([target[0], target[1], z_place + 0.08]), p, OPEN, 0.6),
    ]


def _blade_tcp_z(bottom: float) -> float:
    """TCP height that puts the spatula blade's underside at `bottom` (gripper pointing down)."""
    return bottom + scene.SPATULA_BLADE_Z + scene.SPATULA_BLADE[2]


def _apply_butter(k: Kitchen) -> list[Waypoint]:
    dish = k.object_pose("butter_dish")[0]
    dish_top = dish[2] + scene.BUTTER_DISH[1]
    bread, bread_quat = k.object_pose("bread_bottom")
    bread_top = bread[2] + scene.BREAD[2]
    yaw = _quarter(yaw_of(bread_quat))
    r = down(yaw)
    across = r[:, 1]  # stroke along the TCP y axis; the blade's long side covers the bread's width
    z_spread = _blade_tcp_z(bread_top + 0.001)
    plan = [
        Waypoint(np.array([dish[0], dish[1], _blade_tcp_z(dish_top + 0.05)]), down(0.0), CLOSED, 1.2),
        Waypoint(np.array([dish[0], dish[1], _blade_tcp_z(dish_top + 0.001)]), down(0.0), CLOSED, 0.7),
        Waypoint(np.array([dish[0] + 0.01, dish[1], _blade_tcp_z(dish_top + 0.001)]), down(0.0), CLOSED, 0.4),
        Waypoint(np.array([dish[0], dish[1], _blade_tcp_z(dish_top + 0.06)]), down(0.0), CLOSED, 0.6),
    ]
    # The blade (wider than the bread along the stroke) is set down on the bread and moved to and fro
    # by a little over its overhang: a blade lowered beside the bread would catch the bread's side
    # whenever the hand is a millimetre low, and push the bread off the plate.
    stroke = scene.BREAD[0] - scene.SPATULA_BLADE[1] + SPREAD_STROKE_MARGIN
    start, end = bread - stroke * across, bread + stroke * across
    plan += [
        Waypoint(np.array([start[0], start[1], z_spread + 0.04]), r, CLOSED, 1.2),
        Waypoint(np.array([start[0], start[1], z_spread]), r, CLOSED, 0.6),
        Waypoint(np.array([end[0], end[1], z_spread]), r, CLOSED, 0.8),
        Waypoint(np.array([start[0], start[1], z_spread]), r, CLOSED, 0.8),
        Waypoint(np.array([start[0], start[1], z_spread + 0.06]), r, CLOSED, 0.6),
    ]
    return plan


def _press_sandwich(k: Kitchen) -> list[Waypoint]:
    top_pos, top_quat = k.object_pose("bread_top")
    top = top_pos[2] + scene.BREAD[2]
    r = down(_quarter(yaw_of(top_quat)))
    x, y = top_pos[:2]
    return [
        Waypoint(np.array([x, y, _blade_tcp_z(top + 0.05)]), r, CLOSED, 1.4),
        Waypoint(np.array([x, y, _blade_tcp_z(top + 0.005)]), r, CLOSED, 0.8),
        Waypoint(np.array([x, y, _blade_tcp_z(top - 0.002)]), r, CLOSED, 0.5),
        Waypoint(np.array([x, y, _blade_tcp_z(top - 0.002)]), r, CLOSED, 1.6),
        Waypoint(np.array([x, y, _blade_tcp_z(top + 0.06)]), r, CLOSED, 0.8),
    ]


def _slice_cheese(k: Kitchen, rng: np.random.Generator) -> list[Waypoint]:
    block, block_quat = k.object_pose("cheese_block")
    block_rot = k.body_rotation("cheese_block")
    hz = scene.CHEESE_BLOCK[2]
    cut = block + block_rot @ np.array([scene.CHEESE_BLOCK[0] - 0.015, 0.0, 0.0])
    r = down(_half(yaw_of(block_quat)))
    along = r[:, 0]  # the blade's length
    blade_drop = scene.KNIFE_BLADE_Z + scene.KNIFE_BLADE[2]
    block_top, block_bottom = block[2] + hz, BOARD_TOP
    plan = [
        Waypoint(np.array([cut[0], cut[1], block_top + 0.04 + blade_drop]), r, CLOSED, 1.4),
        Waypoint(np.array([cut[0], cut[1], block_top + 0.002 + blade_drop]), r, CLOSED, 0.6),
    ]
    strokes = 10
    for i in range(strokes):
        bottom = block_top - (block_top - block_bottom + 0.001) * (i + 1) / strokes
        offset = 0.03 * (1 if i % 2 == 0 else -1)
        p = cut + offset * along
        plan.append(Waypoint(np.array([p[0], p[1], bottom + blade_drop]), r, CLOSED, 0.3))
    plan.append(Waypoint(np.array([cut[0], cut[1], block_top + 0.05 + blade_drop]), r, CLOSED, 0.8))
    return plan


def _pour_pepper(k: Kitchen, rng: np.random.Generator) -> list[Waypoint]:
    centre = k.object_pose("bread_bottom")[0]
    top = k.stack_top()
    mouth_local = np.array([scene.SHAKER_X + scene.SHAKER[1] + 0.01, 0.0, 0.015])
    # Mouth over the sandwich, shaker lying along the world -y -> +y axis, tilted mouth-down by 60 deg.
    upright, tilted = down(0.0), down(0.0) @ rot_y(-math.radians(60))
    mouth = np.array([centre[0], centre[1], top + 0.09])

    def tcp(rotation: np.ndarray, offset=(0.0, 0.0, 0.0)) -> np.ndarray:
        return mouth + np.asarray(offset) - rotation @ mouth_local

    plan = [
        Waypoint(tcp(upright, (0, 0, 0.04)), upright, CLOSED, 1.5),
        Waypoint(tcp(tilted), tilted, CLOSED, 1.0),
    ]
    for i in range(12):
        dz = 0.025 if i % 2 == 0 else -0.025
        plan.append(Waypoint(tcp(tilted, (*rng.uniform(-0.008, 0.008, 2), dz)), tilted, CLOSED, 0.25))
    plan += [
        Waypoint(tcp(tilted, (0, 0, 0.03)), tilted, CLOSED, 0.5),
        Waypoint(tcp(upright, (0, 0, 0.06)), upright, CLOSED, 0.8),
    ]
    return plan


def _push_plate(k: Kitchen) -> list[Waypoint]:
    plate = k.plate_center()
    (sx, sy), _ = scene.SERVING_AREA
    goal = np.array([sx, sy])
    u = (goal - plate[:2]) / np.linalg.norm(goal - plate[:2])
    yaw = math.atan2(u[1], u[0]) + math.pi / 2  # finger pair across the push direction
    r = down(_half(yaw))
    # Push with the fingers open: two contacts either side of the push line cradle the round plate
    # (a single contact lets it slip off sideways).
    lateral = OPEN / 2 + 0.006
    contact = math.sqrt(scene.PLATE[0] ** 2 - lateral**2) + 0.011
    start = plate[:2] - u * (contact + 0.02)
    finish = goal - u * contact
    z = 0.010
    distance = float(np.linalg.norm(finish - start))
    back = finish - u * 0.03
    return [
        Waypoint(np.array([start[0], start[1], 0.07]), r, OPEN, 1.4),
        Waypoint(np.array([start[0], start[1], z]), r, OPEN, 0.8),
        Waypoint(np.array([finish[0], finish[1], z]), r, OPEN, distance / 0.08),
        Waypoint(np.array([back[0], back[1], z]), r, OPEN, 0.5),
        Waypoint(np.array([back[0], back[1], 0.08]), r, OPEN, 0.6),
    ]


PLACE_ITEMS = {"place_bread": "bread_bottom", "place_cheese": "cheese_slice", "place_lettuce": "lettuce",
               "place_tomato": "tomato", "place_top_bread": "bread_top"}


def plan_skill(skill: str, kitchen: Kitchen, rng: np.random.Generator) -> list[Waypoint]:
    """Waypoints for `skill` from the scene as it is now."""
    get_skill(skill)
    if skill in PLACE_ITEMS:
        return _pick_and_place(kitchen, PLACE_ITEMS[skill])
    return {
        "apply_butter": lambda: _apply_butter(kitchen),
        "press_sandwich": lambda: _press_sandwich(kitchen),
        "slice_cheese": lambda: _slice_cheese(kitchen, rng),
        "pour_pepper": lambda: _pour_pepper(kitchen, rng),
        "push_plate": lambda: _push_plate(kitchen),
    }[skill]()


def make_expert(skill: str, kitchen: Kitchen, seed: int = 0, noise: float = 0.0,
                pause_probability: float = 0.0) -> ScriptedExpert:
    """The scripted expert for `skill` in the kitchen's current scene. `noise` (m, std) jitters each
    waypoint and `pause_probability` inserts human-like pauses between waypoints."""
    rng = np.random.default_rng(seed)
    return ScriptedExpert(kitchen, plan_skill(skill, kitchen, rng), rng, noise, pause_probability)
