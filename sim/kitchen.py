"""The sandwich kitchen: physics, seeded layouts, tools, skill progress (butter, pepper, cut, press)
and camera rendering. The Gymnasium env and the scripted experts both drive this one class.

What physics cannot give cheaply is modelled here by hand and shown in the images: butter coverage
(patches revealed under a loaded spatula), pepper (particles released from a tilted, shaken shaker,
then simulated), the cut (a cut plane that deepens while the knife saws) and press time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from sim import scene
from sim.scene import SceneConfig

FPS = 20
FOOD = ("bread_bottom", "bread_top", "cheese_slice", "lettuce", "tomato")
# Half heights of what can lie in the sandwich stack, for stack-top arithmetic.
HALF_HEIGHT = {
    "bread_bottom": scene.BREAD[2], "bread_top": scene.BREAD[2], "cheese_slice": scene.CHEESE_SLICE[2],
    "lettuce": scene.LETTUCE[2], "tomato": scene.TOMATO[1],
}
PLATE_TOP = 2 * scene.PLATE[1]
BOARD_TOP = 2 * scene.BOARD[2]

# Nominal layout (x, y, yaw) and the randomisation half-ranges (dx, dy, dyaw) applied from the seed.
LAYOUT: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "board": ((0.40, 0.24, 0.0), (0.01, 0.01, 0.05)),
    "plate": ((0.40, -0.06, 0.0), (0.02, 0.02, math.pi)),
    "butter_dish": ((0.25, -0.20, 0.0), (0.015, 0.015, math.pi)),
    "cheese_slice": ((0.58, 0.10, 0.0), (0.015, 0.015, 0.3)),
    "lettuce": ((0.58, -0.02, 0.0), (0.015, 0.015, 0.3)),
    "tomato": ((0.56, -0.15, 0.0), (0.015, 0.015, math.pi)),
}
# Objects on the board, relative to the board's centre.
ON_BOARD: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "bread_bottom": ((-0.10, 0.0, 0.0), (0.012, 0.012, 0.3)),
    "bread_top": ((0.0, 0.0, 0.0), (0.012, 0.012, 0.3)),
    "cheese_block": ((0.105, 0.0, 0.0), (0.008, 0.008, 0.2)),
}
CONTACTLESS_TOOLS = ("knife", "shaker")  # no geom of theirs collides (the spatula's blade does)
TOOL_PARK = {"spatula": (0.10, 0.42), "knife": (0.20, 0.42), "shaker": (0.30, 0.42)}

# A placement done as a precondition lands up to this far (m, per axis) off centre, as a policy's or a
# person's does: skills practised only on perfectly centred stacks fail on the stacks a task leaves.
PLACE_SLOP = 0.008
BUTTER_LOAD_DEPTH = 0.004  # blade bottom below dish top + this -> spatula loaded
SPREAD_BAND = (-0.003, 0.004)  # blade bottom relative to bread top while spreading (m)
SAW_SPEED = 0.03  # m/s along the blade: slower motion does not cut
POUR_COS = -0.5  # shaker mouth must point at least 30 deg below horizontal
SHAKE_SPEED = 0.12  # m/s mouth speed to release pepper
PRESS_FORCE = 3.0  # N on the top bread counts as pressing


def quat_from_yaw(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def yaw_of(quat: np.ndarray) -> float:
    w, x, y, z = quat
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


@dataclass
class Progress:
    """Skill progress state that physics does not hold."""

    butter: np.ndarray = field(default_factory=lambda: np.zeros((scene.BUTTER_GRID,) * 2, bool))
    spatula_loaded: bool = False
    cut_depth: float = 0.0  # fraction of the cheese block's height
    cut_x: float | None = None  # cut plane position along the block's x axis
    pepper_released: int = 0
    press_time: float = 0.0  # seconds of pressing the top bread


class InvalidActionError(ValueError):
    """An action of the wrong shape or with non-finite values."""


class Kitchen:
    """One kitchen scene: reset to a seeded layout, step with joint-position actions, render cameras."""

    fps = FPS
    camera_names = scene.CAMERAS
    joint_names = (*scene.ARM_JOINTS, "gripper")
    object_names = scene.OBJECTS

    def __init__(self, config: SceneConfig = SceneConfig()):
        self.config = config
        self.model_xml = scene.kitchen_xml(config)
        self.model = mujoco.MjModel.from_xml_string(self.model_xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.n_substeps = round(1.0 / (FPS * m.opt.timestep))
        self._arm_qadr = np.array([m.joint(j).qposadr[0] for j in scene.ARM_JOINTS])
        self._arm_vadr = np.array([m.joint(j).dofadr[0] for j in scene.ARM_JOINTS])
        self._finger_qadr = np.array([m.joint(j).qposadr[0] for j in scene.FINGER_JOINTS])
        self._obj_qadr = {o: m.joint(f"{o}_joint").qposadr[0] for o in scene.OBJECTS}
        self._obj_vadr = {o: m.joint(f"{o}_joint").dofadr[0] for o in scene.OBJECTS}
        self._body = {o: m.body(o).id for o in scene.OBJECTS}
        self._pepper_body = np.array([m.body(f"pepper_{k}").id for k in range(scene.PEPPER_COUNT)])
        self._pepper_qadr = np.array([m.joint(f"pepper_{k}_joint").qposadr[0] for k in range(scene.PEPPER_COUNT)])
        self._pepper_vadr = np.array([m.joint(f"pepper_{k}_joint").dofadr[0] for k in range(scene.PEPPER_COUNT)])
        self._tcp = m.site("tcp").id
        self._hand = m.body("hand").id
        self._weld = {t: m.equality(f"hold_{t}").id for t in scene.TOOLS}
        self._butter_geoms = np.array(
            [[m.geom(f"butter_{i}_{j}").id for j in range(scene.BUTTER_GRID)] for i in range(scene.BUTTER_GRID)]
        )
        self._geom = {n: m.geom(n).id for n in (
            "spatula_blade", "spatula_butter", "knife_blade", "cheese_cut", "bread_top_geom")}
        self._finger_geoms = {int(g) for g in range(m.ngeom) if m.geom_bodyid[g] in
                              (m.body("finger_left_body").id, m.body("finger_right_body").id)}
        self._model_defaults = {
            "geom_rgba": m.geom_rgba.copy(), "geom_pos": m.geom_pos.copy(), "geom_size": m.geom_size.copy(),
            "body_gravcomp": m.body_gravcomp.copy(),
        }
        self._renderer: mujoco.Renderer | None = None
        self._fk_data: mujoco.MjData | None = None
        self.tool: str | None = None
        self.progress = Progress()
        self.skill: str | None = None
        self.rng = np.random.default_rng(0)
        self._last_mouth: np.ndarray | None = None
        self._last_blade: np.ndarray | None = None

    # ----------------------------------------------------------------------------------- state
    @property
    def time(self) -> float:
        return float(self.data.time)

    def joint_state(self) -> np.ndarray:
        """7 joint angles (rad) and the gripper opening (m), float32."""
        q = self.data.qpos
        return np.concatenate([q[self._arm_qadr], [q[self._finger_qadr].sum()]]).astype(np.float32)

    def object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        adr = self._obj_qadr[name]
        return self.data.qpos[adr:adr + 3].copy(), self.data.qpos[adr + 3:adr + 7].copy()

    def body_rotation(self, name: str) -> np.ndarray:
        return self.data.xmat[self._body[name]].reshape(3, 3).copy()

    def object_speed(self, name: str) -> float:
        adr = self._obj_vadr[name]
        return float(np.linalg.norm(self.data.qvel[adr:adr + 3]))

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The TCP position and orientation quaternion (w, x, y, z) in the world frame."""
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, self.data.site_xmat[self._tcp])
        return self.data.site_xpos[self._tcp].copy(), quat

    def tcp_position_at(self, joints: np.ndarray) -> np.ndarray:
        """Where the TCP would be with the arm at `joints` (its 7 angles, rad; more values are ignored),
        the scene left as it is: forward kinematics on a scratch copy of the state."""
        if self._fk_data is None:
            self._fk_data = mujoco.MjData(self.model)
        fk = self._fk_data
        fk.qpos[:] = self.data.qpos
        fk.qpos[self._arm_qadr] = np.asarray(joints)[:len(self._arm_qadr)]
        mujoco.mj_kinematics(self.model, fk)
        return fk.site_xpos[self._tcp].copy()

    def ee_rotation(self) -> np.ndarray:
        return self.data.site_xmat[self._tcp].reshape(3, 3).copy()

    def environment_state(self) -> np.ndarray:
        """Object poses (position + wxyz quaternion each) and the skill-progress scalars, float32."""
        poses = [np.concatenate(self.object_pose(o)) for o in scene.OBJECTS]
        p = self.progress
        extra = [p.butter.mean(), float(p.spatula_loaded), p.cut_depth, self.pepper_on_sandwich() / scene.PEPPER_COUNT,
                 p.press_time]
        return np.concatenate([*poses, extra]).astype(np.float32)

    @classmethod
    def environment_state_names(cls) -> list[str]:
        names = [f"{o}.{c}" for o in scene.OBJECTS for c in ("x", "y", "z", "qw", "qx", "qy", "qz")]
        return names + ["butter_coverage", "spatula_loaded", "cut_depth", "pepper_fraction", "press_time"]

    # ----------------------------------------------------------------------------------- reset
    def reset(self, seed: int | None, skill: str | None = None, preconditions: tuple[str, ...] = ()) -> None:
        """Lay the table out from `seed`, arm at home, then apply the effects of `preconditions`
        (skills assumed done before `skill`) and hand over the tool `skill` needs."""
        m, d = self.model, self.data
        for name, value in self._model_defaults.items():
            getattr(m, name)[:] = value
        mujoco.mj_resetData(m, d)
        d.eq_active[:] = 0
        self.rng = np.random.default_rng(seed)
        self.progress = Progress()
        self.tool = None
        self.skill = None
        d.qpos[self._arm_qadr] = scene.HOME_Q
        d.qpos[self._finger_qadr] = 0.04
        d.ctrl[:7] = scene.HOME_Q
        d.ctrl[7:9] = 0.04
        board = self._jitter(*LAYOUT["board"])
        self._put("board", board[:2], scene.BOARD[2], board[2])
        for name, spec in LAYOUT.items():
            if name == "board":
                continue
            x, y, yaw = self._jitter(*spec)
            self._put(name, (x, y), self._rest_height(name), yaw)
        c, s = math.cos(board[2]), math.sin(board[2])
        for name, (nominal, spread) in ON_BOARD.items():
            dx, dy, yaw = self._jitter(nominal, spread)
            self._put(name, (board[0] + c * dx - s * dy, board[1] + s * dx + c * dy),
                      BOARD_TOP + self._rest_height(name), board[2] + yaw)
        for tool in scene.TOOLS:
            self._park_tool(tool)
        self._park_pepper()
        mujoco.mj_forward(m, d)
        for pre in preconditions:
            self.apply_effect(pre)
        self.settle()
        if skill is not None:
            self.begin_skill(skill)

    def _jitter(self, nominal, spread) -> np.ndarray:
        return np.asarray(nominal) + self.rng.uniform(-1, 1, 3) * np.asarray(spread)

    @staticmethod
    def _rest_height(name: str) -> float:
        return {"plate": scene.PLATE[1], "butter_dish": scene.BUTTER_DISH[1],
                "cheese_block": scene.CHEESE_BLOCK[2]}.get(name, HALF_HEIGHT.get(name, 0.0))

    def _put(self, name: str, xy, z: float, yaw: float, quat: np.ndarray | None = None) -> None:
        adr, vadr = self._obj_qadr[name], self._obj_vadr[name]
        self.data.qpos[adr:adr + 3] = (xy[0], xy[1], z)
        self.data.qpos[adr + 3:adr + 7] = quat_from_yaw(yaw) if quat is None else quat
        self.data.qvel[vadr:vadr + 6] = 0

    def _park_tool(self, tool: str) -> None:
        x, y = TOOL_PARK[tool]
        # Lying on the table, handle along y: rotate the tool's z axis onto the world's y axis.
        self._put(tool, (x, y), 0.012, 0.0, quat=np.array([math.cos(-math.pi / 4), math.sin(-math.pi / 4), 0, 0]))
        # Weightless while parked, as in the hand, if contactless: they would fall through the table for
        # ever, and their falling height, part of the environment state, would be a clock. The others
        # rest under gravity again (in the hand they were weightless too).
        body = self._body[tool]
        resting = self._model_defaults["body_gravcomp"][body]
        self.model.body_gravcomp[body] = 1.0 if tool in CONTACTLESS_TOOLS else resting
        if tool == "spatula":
            # A put-back spatula is clean, as every scene's is: butter left on it would be a state no
            # later skill's demonstrations started from.
            self.progress.spatula_loaded = False
            self.model.geom_rgba[self._geom["spatula_butter"], 3] = 0.0

    def _park_pepper(self) -> None:
        """Unreleased pepper waits under the table, weightless and apart (no contacts, no cost)."""
        m, d = self.model, self.data
        m.body_gravcomp[self._pepper_body] = 1.0
        for k, adr in enumerate(self._pepper_qadr):
            d.qpos[adr:adr + 7] = (-0.3 + 0.03 * (k % 10), -0.2 + 0.03 * (k // 10), -0.4, 1, 0, 0, 0)
        for vadr in self._pepper_vadr:
            d.qvel[vadr:vadr + 6] = 0

    def settle(self, steps: int = 10) -> None:
        """Let objects come to rest with the arm holding its pose."""
        for _ in range(steps * self.n_substeps):
            mujoco.mj_step(self.model, self.data)

    # ----------------------------------------------------------------------------------- stack
    def plate_center(self) -> np.ndarray:
        return self.object_pose("plate")[0]

    def on_plate(self, name: str, margin: float = 0.0) -> bool:
        pos = self.object_pose(name)[0]
        plate = self.plate_center()
        return bool(np.linalg.norm(pos[:2] - plate[:2]) < scene.PLATE[0] - margin and pos[2] > plate[2])

    def stack_top(self, exclude: str | None = None) -> float:
        """Height of the top of whatever lies on the plate (the plate's top if nothing)."""
        top = self.plate_center()[2] + scene.PLATE[1]
        for name in FOOD:
            if name != exclude and self.on_plate(name):
                top = max(top, self.object_pose(name)[0][2] + HALF_HEIGHT[name])
        return float(top)

    def place_on_stack(self, name: str) -> None:
        """Effect of a place skill: `name` lies on top of the stack (on the plate if empty), up to
        `PLACE_SLOP` off its centre as a real placement leaves it."""
        base = self.object_pose("bread_bottom") if name != "bread_bottom" else self.object_pose("plate")
        top = self.stack_top(exclude=name)
        yaw = yaw_of(base[1]) if name != "bread_bottom" else self.rng.uniform(-0.3, 0.3)
        xy = base[0][:2] + self.rng.uniform(-PLACE_SLOP, PLACE_SLOP, 2)
        self._put(name, xy, top + HALF_HEIGHT[name] + 0.0005, yaw)
        mujoco.mj_forward(self.model, self.data)

    def apply_effect(self, skill: str) -> None:
        """Put the scene in the state a successful `skill` leaves it in (for skill preconditions)."""
        if skill.startswith("place_"):
            self.place_on_stack({"place_bread": "bread_bottom", "place_top_bread": "bread_top",
                                 "place_cheese": "cheese_slice", "place_lettuce": "lettuce",
                                 "place_tomato": "tomato"}[skill])
        elif skill == "apply_butter":
            self.progress.butter[:] = True
            self._show_butter()
        elif skill == "slice_cheese":
            self.progress.cut_depth, self.progress.cut_x = 1.0, scene.CHEESE_BLOCK[0] - 0.015
            self._show_cut()
        elif skill == "pour_pepper":
            centre, top = self.object_pose("bread_bottom")[0], self.stack_top()
            for k in range(20):
                self._release_pepper(centre + (*self.rng.uniform(-0.02, 0.02, 2), top - centre[2] + 0.01),
                                     np.zeros(3))
        elif skill == "push_plate":
            (sx, sy), _ = scene.SERVING_AREA
            offset = np.array([sx, sy, 0.0]) - self.plate_center() * (1, 1, 0)
            for name in ["plate", *(f for f in FOOD if self.on_plate(f))]:
                pos, quat = self.object_pose(name)
                self._put(name, (pos + offset)[:2], pos[2], 0.0, quat=quat)
            mujoco.mj_forward(self.model, self.data)
        elif skill == "press_sandwich":
            self.progress.press_time = 1.0

    # ----------------------------------------------------------------------------------- tools
    def begin_skill(self, skill: str) -> None:
        """Start `skill` in the current scene: put back the tool in hand and hand over the one it needs
        (the paper places tools by waypoints; tool grasping is not the research problem)."""
        from sim.skills import SKILLS  # skills import the kitchen's constants; import here avoids a cycle

        self.skill = skill
        needed = SKILLS[skill].tool
        self.return_home()
        put_back = bool(self.tool and self.tool != needed)
        if put_back:
            self.data.eq_active[self._weld[self.tool]] = 0
            self._park_tool(self.tool)
            self.tool = None
        if needed and self.tool != needed:
            self._attach_tool(needed)
        self.data.ctrl[7:9] = 0.0 if needed else 0.04
        if put_back or np.max(np.abs(self.data.qpos[self._finger_qadr] - self.data.ctrl[7:9])) > 1e-3:
            # As a reset settles its scene: the put-back tool comes to rest and the fingers open (they
            # take 7 steps from shut), so the skill starts as its demonstrations did. A reset itself
            # has nothing to settle here, and its scenes stay as they were recorded.
            self.settle()
        mujoco.mj_forward(self.model, self.data)
        self._last_mouth = self._last_blade = None

    def return_home(self, lift: float = 0.08, seconds: float = 2.0) -> None:
        """Scripted move between skills: lift the hand straight up, then go to the home pose in joint
        space (every skill, demonstrated or learned, starts from home)."""
        from sim.ik import ArmIK

        q = self.data.qpos[self._arm_qadr].copy()
        if np.max(np.abs(q - scene.HOME_Q)) < 0.01:
            return
        ik = ArmIK(iterations=20)
        ik.reset(q)
        pos, _ = self.ee_pose()
        q_lift = ik.solve(pos + (0.0, 0.0, lift), self.ee_rotation())
        gripper = self.data.ctrl[7:9].copy()
        for q_from, q_to, duration in ((q, q_lift, 0.25 * seconds), (q_lift, np.array(scene.HOME_Q), 0.75 * seconds)):
            n = max(1, round(duration * FPS))
            for i in range(1, n + 1):
                s = i / n
                self.data.ctrl[:7] = q_from + (3 * s**2 - 2 * s**3) * (q_to - q_from)
                self.data.ctrl[7:9] = gripper
                for _ in range(self.n_substeps):
                    mujoco.mj_step(self.model, self.data)
        self.settle(5)

    def _attach_tool(self, tool: str) -> None:
        m, d = self.model, self.data
        mujoco.mj_forward(m, d)
        pos, quat = self.ee_pose()
        self._put(tool, pos[:2], pos[2], 0.0, quat=quat)
        # Weld relpose: the tool's pose in the hand frame (tool frame = TCP frame).
        hand_pos, hand_quat = d.xpos[self._hand], d.xquat[self._hand]
        inv = np.empty(4)
        mujoco.mju_negQuat(inv, hand_quat)
        rel_pos, rel_quat = np.empty(3), np.empty(4)
        mujoco.mju_rotVecQuat(rel_pos, pos - hand_pos, inv)
        mujoco.mju_mulQuat(rel_quat, inv, quat)
        eq = self._weld[tool]
        m.eq_data[eq, 0:3] = 0
        m.eq_data[eq, 3:6] = rel_pos
        m.eq_data[eq, 6:10] = rel_quat
        m.eq_data[eq, 10] = 1.0
        d.eq_active[eq] = 1
        m.body_gravcomp[self._body[tool]] = 1.0
        d.qpos[self._finger_qadr] = 0.0
        self.tool = tool

    # ----------------------------------------------------------------------------------- step
    def step(self, action: np.ndarray) -> None:
        """Apply one 20 Hz control step: 7 absolute joint targets (rad) and the gripper opening (m)."""
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (8,):
            raise InvalidActionError(f"action must have shape (8,) (7 joint targets + gripper), got {action.shape}")
        if not np.all(np.isfinite(action)):
            raise InvalidActionError(f"action has non-finite values: {action.tolist()}")
        d = self.data
        d.ctrl[:7] = np.clip(action[:7], scene.Q_MIN, scene.Q_MAX)
        d.ctrl[7:9] = np.clip(action[7], 0.0, scene.GRIPPER_MAX) / 2
        for _ in range(self.n_substeps):
            mujoco.mj_step(self.model, d)
        self._track_progress()

    def _track_progress(self) -> None:
        dt = 1.0 / FPS
        if self.tool == "spatula":
            self._track_butter()
            self._track_press(dt)
        elif self.tool == "knife":
            self._track_cut(dt)
        elif self.tool == "shaker":
            self._track_pepper(dt)

    def _blade_frame(self, geom: str) -> tuple[np.ndarray, np.ndarray]:
        g = self._geom[geom]
        return self.data.geom_xpos[g].copy(), self.data.geom_xmat[g].reshape(3, 3).copy()

    def _track_butter(self) -> None:
        centre, rot = self._blade_frame("spatula_blade")
        half = scene.SPATULA_BLADE
        bottom = centre[2] - half[2]
        dish_pos = self.object_pose("butter_dish")[0]
        dish_top = dish_pos[2] + scene.BUTTER_DISH[1]
        if np.linalg.norm(centre[:2] - dish_pos[:2]) < scene.BUTTER_DISH[0] and bottom < dish_top + BUTTER_LOAD_DEPTH:
            if not self.progress.spatula_loaded:
                self.progress.spatula_loaded = True
                self.model.geom_rgba[self._geom["spatula_butter"], 3] = 1.0
        if not self.progress.spatula_loaded:
            return
        bread_pos = self.object_pose("bread_bottom")[0]
        bread_rot = self.body_rotation("bread_bottom")
        bread_top = bread_pos[2] + scene.BREAD[2]
        if not SPREAD_BAND[0] <= bottom - bread_top <= SPREAD_BAND[1]:
            return
        n, hx = scene.BUTTER_GRID, scene.BREAD[0]
        cell = 2 * hx / n
        local = -hx + cell * (np.arange(n) + 0.5)
        gx, gy = np.meshgrid(local, local, indexing="ij")
        world = bread_pos + np.stack([gx, gy, np.full_like(gx, scene.BREAD[2])], -1) @ bread_rot.T
        in_blade = (world - centre) @ rot
        covered = (np.abs(in_blade[..., 0]) < half[0]) & (np.abs(in_blade[..., 1]) < half[1])
        if covered.any():
            self.progress.butter |= covered
            self._show_butter()

    def _show_butter(self) -> None:
        self.model.geom_rgba[self._butter_geoms[self.progress.butter], 3] = 1.0

    def _track_press(self, dt: float) -> None:
        force = self.contact_force("spatula_blade", "bread_top_geom")
        if force >= PRESS_FORCE:
            self.progress.press_time += dt

    def contact_force(self, geom_a: str, geom_b: str) -> float:
        """Total normal force (N) between two named geoms."""
        a, b = self.model.geom(geom_a).id, self.model.geom(geom_b).id
        total, wrench = 0.0, np.zeros(6)
        for i in range(self.data.ncon):
            con = self.data.contact[i]
            if {con.geom1, con.geom2} == {a, b}:
                mujoco.mj_contactForce(self.model, self.data, i, wrench)
                total += abs(wrench[0])
        return total

    def holding(self, name: str) -> bool:
        """Whether a finger touches object `name`."""
        body = self._body[name]
        for i in range(self.data.ncon):
            con = self.data.contact[i]
            g1, g2 = int(con.geom1), int(con.geom2)
            if (g1 in self._finger_geoms and self.model.geom_bodyid[g2] == body) or (
                g2 in self._finger_geoms and self.model.geom_bodyid[g1] == body):
                return True
        return False

    def _track_cut(self, dt: float) -> None:
        centre, rot = self._blade_frame("knife_blade")
        velocity = np.zeros(3) if self._last_blade is None else (centre - self._last_blade) / dt
        self._last_blade = centre
        block_pos = self.object_pose("cheese_block")[0]
        block_rot = self.body_rotation("cheese_block")
        local = (centre - block_pos) @ block_rot
        hx, hy, hz = scene.CHEESE_BLOCK
        bottom = local[2] - scene.KNIFE_BLADE[2]
        inside = abs(local[0]) < hx - 0.003 and abs(local[1]) < hy + scene.KNIFE_BLADE[0] and bottom < hz
        sawing = abs(velocity @ rot[:, 0]) > SAW_SPEED
        if inside and sawing:
            depth = float(np.clip((hz - bottom) / (2 * hz), 0.0, 1.0))
            if self.progress.cut_x is None:
                self.progress.cut_x = float(local[0])
            if depth > self.progress.cut_depth:
                self.progress.cut_depth = depth
                self._show_cut()

    def _show_cut(self) -> None:
        g, hz = self._geom["cheese_cut"], scene.CHEESE_BLOCK[2]
        depth = self.progress.cut_depth * 2 * hz
        m = self.model
        m.geom_size[g, 2] = max(depth / 2, 1e-4)
        m.geom_pos[g] = (self.progress.cut_x or 0.0, 0.0, hz - depth / 2 + 0.0003)
        m.geom_rgba[g, 3] = 1.0

    def shaker_mouth(self) -> tuple[np.ndarray, np.ndarray]:
        """World position and pointing direction of the shaker's mouth."""
        pos, quat = self.object_pose("shaker")
        rot = self.body_rotation("shaker")
        mouth_local = np.array([scene.SHAKER_X + scene.SHAKER[1] + 0.01, 0.0, 0.015])
        return pos + rot @ mouth_local, rot[:, 0]

    def _track_pepper(self, dt: float) -> None:
        mouth, direction = self.shaker_mouth()
        velocity = np.zeros(3) if self._last_mouth is None else (mouth - self._last_mouth) / dt
        self._last_mouth = mouth
        if direction[2] < POUR_COS and np.linalg.norm(velocity) > SHAKE_SPEED:
            for _ in range(2):
                jitter = np.r_[self.rng.normal(0, 0.15, 2), 0.0]
                self._release_pepper(mouth + direction * 0.006, velocity * 0.3 + direction * 0.2 + jitter)

    def _release_pepper(self, pos: np.ndarray, vel: np.ndarray) -> None:
        k = self.progress.pepper_released
        if k >= scene.PEPPER_COUNT:
            return
        self.model.body_gravcomp[self._pepper_body[k]] = 0.0
        adr, vadr = self._pepper_qadr[k], self._pepper_vadr[k]
        self.data.qpos[adr:adr + 7] = (*pos, 1, 0, 0, 0)
        self.data.qvel[vadr:vadr + 6] = (*vel, 0, 0, 0)
        self.progress.pepper_released += 1

    def pepper_on_sandwich(self) -> int:
        """Released particles lying on the sandwich (over the bottom bread, above the plate)."""
        k = self.progress.pepper_released
        if k == 0:
            return 0
        bread = self.object_pose("bread_bottom")[0]
        plate_top = self.plate_center()[2] + scene.PLATE[1]
        pos = np.array([self.data.qpos[a:a + 3] for a in self._pepper_qadr[:k]])
        vel = np.array([self.data.qvel[a:a + 3] for a in self._pepper_vadr[:k]])
        near = np.all(np.abs(pos[:, :2] - bread[:2]) < scene.BREAD[0] + 0.005, axis=1)
        resting = (pos[:, 2] > plate_top) & (pos[:, 2] < plate_top + 0.08) & (np.linalg.norm(vel, axis=1) < 0.05)
        return int(np.sum(near & resting))

    # ----------------------------------------------------------------------------------- render
    def render(self, camera: str) -> np.ndarray:
        """One camera image, uint8 (H, W, 3)."""
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self.config.image_height, self.config.image_width)
        self._renderer.update_scene(self.data, camera=camera)
        return self._renderer.render()

    def render_all(self) -> dict[str, np.ndarray]:
        return {cam: self.render(cam) for cam in self.camera_names}

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
